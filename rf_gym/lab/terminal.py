"""Text from a designer or a candidate, made safe to print on a terminal.

A thought, a reward's code, its component names, its errors and its feedback come from an
LLM or from the candidate's own output. Printed raw, an escape sequence in one of them
(``ESC ] 0 ; title BEL``, ``ESC [ 2 J``, the one-byte CSI ``U+009B``) retitles, clears or
recolours the terminal, and a bidirectional override reorders what the reader sees.
:func:`printable` drops all of those and keeps the text's lines and tabs; every print of
such text in the command line and the live view goes through it. The live view builds its
cells as rich ``Text``, so ``[bold red]`` in a name is shown, not obeyed.

>>> printable("ok\\x1b[2J\\tdone\\x9b31m\\n\\u202etxt.exe")
'ok[2J\\tdone31m\\ntxt.exe'
"""

from __future__ import annotations

import re

_UNPRINTABLE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")
"""C0 controls but tab and newline, DEL, C1 controls, bidirectional embeddings, overrides
and isolates."""


def printable(text: object) -> str:
    """``text`` (made a string) without control characters but ``\\n`` and ``\\t``, and
    without bidirectional overrides."""
    return _UNPRINTABLE.sub("", str(text))


_ROLE = re.compile(r":[a-z]+:`~?(?:[\w.]*\.)?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain(text: str) -> str:
    """A docstring's text as a terminal shows it: reStructuredText roles (``:data:`X```,
    ``:class:`~a.b.C```) as their name in backquotes, double backquotes as single ones.

    >>> plain("its ``ppo_defaults``, else 0.99 (:data:`TASK_TUNED`)")
    'its `ppo_defaults`, else 0.99 (`TASK_TUNED`)'
    """
    return _LITERAL.sub(r"`\1`", _ROLE.sub(r"`\1`", text))

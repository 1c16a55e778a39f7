"""Bounds on the text that a candidate or a model controls, and :func:`clip`, which keeps to them.

Reward code can build strings of any size at run time (an attribute name, a ``str.format``
field, a state key, an exception's message), and a model's reply can carry a design thought
of any length. Each such string is clipped at one of the bounds below before it is stored
(a node, the tree file, the training and smoke-test caches), shown (the report, the terminal)
or sent (the next prompts). The bounds enforced elsewhere: reward code is at most
:data:`~rf_gym.reward.compiler.MAX_CODE_CHARS` (100,000) characters, a model's reply at most
:data:`~rf_gym.designers.llm.MAX_REPLY_CHARS` (100,000), a component name 1 to
:data:`~rf_gym.reward.outputs.MAX_NAME_CHARS` (128) printable characters, at most
:data:`~rf_gym.reward.outputs.MAX_COMPONENTS` (32) of them.
"""

from __future__ import annotations

import re

MAX_SHOWN_NAME_CHARS = 100
"""A name the reward code built (an attribute name, a format field) as an error message
quotes it (``guards.forbidden_attribute``, ``guards.guarded_getattr``,
``formatting.safe_format``)."""

MAX_DETAIL_CHARS = 600
"""The detail of a :class:`~rf_gym.reward.errors.RewardCodeError`, clipped by its
constructor (so its message, with the line prefix, is under 830 characters)."""

MAX_LINE_CHARS = 200
"""The candidate's code line a :class:`~rf_gym.reward.errors.RewardCodeError` quotes,
clipped by its constructor."""

MAX_ERROR_CHARS = 2_000
"""The error of a training result (``TrainingResult``), of a designer's proposal and failed
attempt (``Proposal``, ``Attempt``) and of a node (``Node``), clipped where each is made."""

MAX_FEEDBACK_CHARS = 32_000
"""A node's feedback, clipped where the node is made (a failed node's is its error and a
headline; a trained node's, every component's line and tips, stays well under it)."""

MAX_THOUGHT_CHARS = 4_000
"""A design thought from a model, clipped where a proposal and a node are made."""

_MARK = re.compile(r" \.\.\. \[(\d{1,3}(?:,\d{3}){0,5}) characters cut\] \.\.\. ")


def _mark(cut: int) -> str:
    return f" ... [{cut:,} characters cut] ... "


def clip(text: str, limit: int) -> str:
    """``text`` if it has at most ``limit`` characters; else its start and its end (a third
    of what is kept, where a message's own suffix is) with `` ... [N characters cut] ... ``
    between them, ``limit`` characters in all. Text clipped before is cut at its mark, which
    then counts every character cut.

    >>> clip("abcdefghij" * 10, 50)
    'abcdefghijabcd ... [80 characters cut] ... efghij'
    """
    if len(text) <= limit:
        return text
    old = _MARK.search(text)
    if old is None:
        head, tail, whole = text, text, len(text)
    else:
        head, tail = text[:old.start()], text[old.end():]
        whole = len(head) + len(tail) + int(old.group(1).replace(",", ""))
    room = limit - len(_mark(whole))
    if room <= 0:
        return text[:limit]
    keep_tail = min(room // 3, len(tail))
    keep_head = min(room - keep_tail, len(head))
    keep_tail = min(room - keep_head, len(tail))
    return head[:keep_head] + _mark(whole - keep_head - keep_tail) + tail[len(tail) - keep_tail:]

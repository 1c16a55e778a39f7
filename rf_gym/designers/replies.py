"""Reading a model's reply: the response body it comes in, its reward code, its design
thought, its self-verify rating.

Models wrap code in fences (tagged or not, sometimes cut off by the token limit), put the
thought before or after it, under "Thought:", in curly braces or in plain prose, and rate
with "Rating: x", "[x]" or a bare number; these functions accept all of that.

They read a reply in time linear in its length, whatever it holds: a pattern tried at every
line start stays within its line (``_BLANK`` is whitespace but a line break), a quantifier
that may cross lines follows a literal word ("rating", "thought", "reward"), and no two
quantifiers that can match the same character stand side by side.
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Mapping
from typing import Any

PYTHON_TAGS = frozenset({"", "python", "py", "python3", "py3"})
CODE_START = ("def ", "import ", "from ", "@")
_BLANK = r"[^\S\n]"  # whitespace within one line
_LEAD = rf"(?:{_BLANK}|[#*_])*"  # what may stand before a heading word on its line
_FILL = rf"(?:{_BLANK}|[*_])*"  # what may stand after it on its line
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)"
DEFINES_REWARD = re.compile(rf"^{_BLANK}*def{_BLANK}+compute_reward{_BLANK}*\(", re.M)
THOUGHT_MARK = re.compile(rf"^(?:{_BLANK}|[#>*_])*thoughts?[\s*_]*:[\s*_]*", re.I | re.M)
CODE_HEADER = re.compile(
    rf"^{_LEAD}(reward\s+)?(code|function|implementation){_FILL}(?::{_FILL})?$", re.I | re.M)
MARKERS = re.compile(r"[\s#*_]*")
RATING = re.compile(rf"rating[\s*_]*(?:[:=][\s*_]*)?({_NUMBER})", re.I)
NUMBER = re.compile(_NUMBER)
BRACKETED = re.compile(rf"\[\s*({_NUMBER})\s*\]")
BRACED = re.compile(r"\{([^{}]+)\}")


def _split_fences(text: str) -> tuple[list[tuple[str, str]], list[str]]:
    """Fenced blocks as ``(tag, body)`` and the prose between them (an unclosed last fence
    runs to the end, as in a reply cut off by the token limit)."""
    blocks: list[tuple[str, str]] = []
    prose: list[str] = []
    current: list[str] = []
    tag: str | None = None
    for line in text.splitlines():
        stripped = line.strip()
        if tag is None and stripped.startswith("```"):
            prose.append("\n".join(current))
            tag, current = stripped[3:].strip().lower(), []
        elif tag is not None and stripped.startswith("```") and not stripped[3:].strip():
            blocks.append((tag, "\n".join(current)))
            tag, current = None, []
        else:
            current.append(line)
    if tag is None:
        prose.append("\n".join(current))
    else:
        blocks.append((tag, "\n".join(current)))
    return blocks, prose


def _tidy(code: str) -> str:
    return code.strip("\n") + "\n"


def extract_code(text: str) -> str | None:
    """The reward code in a reply, or None.

    The last fenced block that defines ``compute_reward`` wins; failing that, the largest
    Python block (the sandbox then says what is missing); failing that, a reply that is bare
    code (starts with ``def``/``import``/``from``).
    """
    blocks, _ = _split_fences(text)
    if blocks:
        defining = [body for _, body in blocks if DEFINES_REWARD.search(body)]
        if defining:
            return _tidy(defining[-1])
        python = [body for tag, body in blocks if tag in PYTHON_TAGS and body.strip()]
        return _tidy(max(python, key=len)) if python else None
    bare = text.strip()
    return _tidy(bare) if bare.startswith(CODE_START) else None


def extract_thought(text: str) -> str:
    """The design thought in a reply: its "Thought:" section if it has one, else its prose
    outside code blocks ("" for a bare-code reply)."""
    blocks, prose = _split_fences(text)
    if not blocks and text.strip().startswith(CODE_START):
        return ""
    for part in prose:
        mark = THOUGHT_MARK.search(part)
        if mark:
            return _cut_code_header(part[mark.end():])
    for part in prose:  # an idea in curly braces, as RF-Agent's prompts ask for
        braced = BRACED.search(part)
        if braced:
            return braced.group(1).strip()
    return "\n\n".join(p.strip() for p in prose if p.strip())


def _cut_code_header(text: str) -> str:
    """The text before its "Code:" header line and the blank or marker-only lines (``**``,
    ``##``, ``___``) above that line."""
    header = CODE_HEADER.search(text)
    if header is None:
        return text.strip()
    head = text[:header.start()]
    run = len(head) - MARKERS.match(head[::-1]).end()  # where the markers begin
    return head[:head.find("\n", run) + 1 if run else 0].strip()


def parse_rating(text: str) -> float:
    """A self-verify rating in ``[-1, 1]``: the last "Rating: x", else the last "[x]", else
    the last number of the last line; 0.0 if there is none."""
    found = RATING.findall(text) or BRACKETED.findall(text)
    if not found:
        lines = [ln for ln in text.strip().splitlines() if ln.strip()]
        found = NUMBER.findall(lines[-1]) if lines else []
    try:
        value = float(found[-1]) if found else 0.0
    except ValueError:
        return 0.0
    return 0.0 if math.isnan(value) else max(-1.0, min(1.0, value))


# ------------------------------------------------------------------ response bodies
MAX_TOKEN_COUNT = 10**8
"""The most tokens a response may report for one call (far above any context window)."""


class MalformedReply(ValueError):
    """A 200 response that is not a chat completion.

    Attributes:
        kind: Its ledger entry: ``empty_choices`` for ``choices: []``, else ``malformed``.
    """

    def __init__(self, message: str, kind: str = "malformed") -> None:
        super().__init__(message)
        self.kind = kind


def read_completion(body: Any) -> tuple[tuple[str, ...], int, int]:
    """Every choice's text and the prompt and completion token counts of a decoded
    chat-completions response body.

    A message's ``content`` is a string, null (read as ""), or a list of ``{"type": "text",
    "text": ...}`` parts (their texts joined); a missing ``usage`` or count is 0. Fields
    not read here (``finish_reason``, ``id``, ...) may hold anything.

    Raises:
        MalformedReply: Naming the field and what is wrong with it: a body that is not an
            object, ``choices`` missing, empty or not a list, a choice or message that is
            not an object, content of another type or with a lone surrogate, a token count
            that is not a whole number in ``[0, MAX_TOKEN_COUNT]`` (a string, a float such
            as ``1e400``, a bool, a negative).
    """
    if not isinstance(body, dict):
        raise MalformedReply(f"the body is {_shown(body)}, not a JSON object")
    choices = body.get("choices")
    if isinstance(choices, list) and not choices:
        raise MalformedReply("choices is [] (a 200 without a choice)", kind="empty_choices")
    if not isinstance(choices, list):
        raise MalformedReply(f"choices is {_shown(choices)}, not a list")
    texts = tuple(_message_text(choice, f"choices[{i}]") for i, choice in enumerate(choices))
    usage = {} if body.get("usage") is None else body["usage"]
    if not isinstance(usage, dict):
        raise MalformedReply(f"usage is {_shown(usage)}, not an object")
    return texts, _token_count(usage, "prompt_tokens"), _token_count(usage, "completion_tokens")


def _message_text(choice: Any, where: str) -> str:
    if not isinstance(choice, dict):
        raise MalformedReply(f"{where} is {_shown(choice)}, not an object")
    message = choice.get("message")
    if not isinstance(message, dict):
        raise MalformedReply(f"{where}.message is {_shown(message)}, not an object")
    content = message.get("content")
    if isinstance(content, list) and all(_is_text_part(part) for part in content):
        content = "".join(part["text"] for part in content)
    if content is None:
        return ""
    if not isinstance(content, str):
        raise MalformedReply(f"{where}.message.content is {_shown(content)}, not a string or "
                             "a list of text parts")
    try:
        content.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise MalformedReply(f"{where}.message.content holds a lone surrogate at character "
                             f"{exc.start}") from exc
    return content


def _is_text_part(part: Any) -> bool:
    return (isinstance(part, dict) and part.get("type") == "text"
            and isinstance(part.get("text"), str))


def _token_count(usage: Mapping[str, Any], name: str) -> int:
    value = usage.get(name)
    if value is None:
        return 0
    if not is_token_count(value):
        raise MalformedReply(f"usage.{name} is {_shown(value)}, not a whole number in "
                             f"[0, {MAX_TOKEN_COUNT:,}]")
    return value


def is_token_count(value: Any) -> bool:
    """True for a token count: an int (not a bool) in ``[0, MAX_TOKEN_COUNT]``."""
    return type(value) is int and 0 <= value <= MAX_TOKEN_COUNT


def _shown(value: Any) -> str:
    """A JSON value as an error message names it: its type and a short repr."""
    if value is None:
        return "null"
    return f"{type(value).__name__} {reprlib.repr(value)}"

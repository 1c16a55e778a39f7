"""Reading a model's reply: its reward code, its design thought, its self-verify rating.

Models wrap code in fences (tagged or not, sometimes cut off by the token limit), put the
thought before or after it, under "Thought:", in curly braces or in plain prose, and rate
with "Rating: x", "[x]" or a bare number; these functions accept all of that.
"""

from __future__ import annotations

import math
import re

PYTHON_TAGS = frozenset({"", "python", "py", "python3", "py3"})
CODE_START = ("def ", "import ", "from ", "@")
DEFINES_REWARD = re.compile(r"^\s*def\s+compute_reward\s*\(", re.M)
THOUGHT_MARK = re.compile(r"^[\s#>*_]*thoughts?[\s*_]*:[\s*_]*", re.I | re.M)
CODE_HEADER = re.compile(r"^[\s#*_]*(reward\s+)?(code|function|implementation)[\s*_]*:?[\s*_]*$",
                         re.I | re.M)
RATING = re.compile(r"rating[\s*_]*[:=]?[\s*_]*([-+]?(?:\d+(?:\.\d*)?|\.\d+))", re.I)
NUMBER = re.compile(r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)")
BRACKETED = re.compile(r"\[\s*([-+]?(?:\d+(?:\.\d*)?|\.\d+))\s*\]")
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
    header = CODE_HEADER.search(text)
    return (text[:header.start()] if header else text).strip()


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

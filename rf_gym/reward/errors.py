"""The one error type of the reward sandbox, and how a runtime failure becomes one.

Every problem with a candidate reward program, found at compile time, in the smoke test or
during training, is a :class:`RewardCodeError`. Its ``kind`` says what went wrong in one word
and its message names the candidate's line where one is known, so the message can be handed
to the designer unchanged. Its detail and line are clipped when it is made
(:data:`~rf_gym.reward.text_limits.MAX_DETAIL_CHARS`,
:data:`~rf_gym.reward.text_limits.MAX_LINE_CHARS`), whatever text the code built: no way of
making one gives a long message.
"""

from __future__ import annotations

import dis
import types

from rf_gym.reward.text_limits import MAX_DETAIL_CHARS, MAX_LINE_CHARS, clip

# Filename the candidate code is compiled under; tracebacks are mapped back through it.
FILENAME = "<reward>"

KINDS = frozenset(
    {
        "syntax",  # the code does not parse
        "forbidden",  # an import, name or attribute outside the sandbox
        "missing",  # no compute_reward defined
        "signature",  # compute_reward is not a function of (state, action)
        "runtime",  # an exception raised while running
        "timeout",  # ran too long or looped too often
        "memory",  # asked for too much memory
        "shape",  # an output of the wrong shape
        "nonfinite",  # an output with NaN or inf
        "dtype",  # an output that is not a numeric tensor
        "components",  # component names that change from one call to the next
    }
)


class RewardCodeError(Exception):
    """A candidate reward program is broken or breaks the sandbox's rules.

    Attributes:
        kind: One of :data:`KINDS`, e.g. ``"syntax"``, ``"forbidden"``, ``"runtime"``.
        detail: What went wrong, without the line prefix (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_DETAIL_CHARS`).
        lineno: Line in the candidate code (1-based), or None where no line is involved.
        line: That line's text, stripped, or None (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_LINE_CHARS`).
    """

    def __init__(
        self, kind: str, detail: str, lineno: int | None = None, line: str | None = None
    ) -> None:
        if kind not in KINDS:
            raise ValueError(f"unknown RewardCodeError kind {kind!r}")
        self.kind = kind
        self.detail = clip(detail, MAX_DETAIL_CHARS)
        self.lineno = lineno
        self.line = None if line is None else clip(line, MAX_LINE_CHARS)
        super().__init__(self._format())

    def _format(self) -> str:
        if self.lineno is None:
            return self.detail
        text = f": {self.line}" if self.line else ""
        return f"line {self.lineno}{text}  -> {self.detail}"

    def at_line(self, lineno: int | None, source_lines: list[str]) -> RewardCodeError:
        """Returns a copy located at ``lineno`` (or self if already located or no line)."""
        if self.lineno is not None or lineno is None:
            return self
        return RewardCodeError(self.kind, self.detail, lineno, line_text(source_lines, lineno))

    def to_tuple(self) -> tuple[str, str, int | None, str | None]:
        """The fields, for sending through a pipe."""
        return (self.kind, self.detail, self.lineno, self.line)

    def __reduce__(self) -> tuple[type, tuple[str, str, int | None, str | None]]:
        return (RewardCodeError, self.to_tuple())


def line_text(source_lines: list[str], lineno: int | None) -> str | None:
    """The stripped text of a 1-based line, or None if out of range."""
    if lineno is None or not 1 <= lineno <= len(source_lines):
        return None
    return source_lines[lineno - 1].strip()


def candidate_lineno(tb: types.TracebackType | None) -> int | None:
    """The line of the deepest traceback frame that runs candidate code."""
    lineno = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == FILENAME:
            lineno = tb.tb_lineno
        tb = tb.tb_next
    return lineno


_RAISES = frozenset(dis.opmap[name] for name in ("RAISE_VARARGS", "RERAISE"))


def raised_by_candidate(exc: BaseException) -> bool:
    """Whether a ``raise`` statement of the candidate raised ``exc`` (not torch, nor Python
    running out of memory): its deepest frame is candidate code, stopped at a raise."""
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    code = tb.tb_frame.f_code
    return code.co_filename == FILENAME and code.co_code[tb.tb_lasti] in _RAISES


def _is_out_of_memory(exc: BaseException) -> bool:
    if raised_by_candidate(exc):
        return False  # `raise MemoryError("...")` is the code's own error, not a limit
    if isinstance(exc, MemoryError):
        return True
    text = str(exc)
    return isinstance(exc, RuntimeError) and (
        "can't allocate memory" in text or "out of memory" in text
    )


def from_exception(exc: BaseException, source_lines: list[str]) -> RewardCodeError:
    """Turns an exception raised by candidate code into a located :class:`RewardCodeError`."""
    lineno = candidate_lineno(exc.__traceback__)
    if isinstance(exc, RewardCodeError):
        return exc.at_line(lineno, source_lines)
    if _is_out_of_memory(exc):
        kind, detail = "memory", f"out of memory ({type(exc).__name__}: {exc})"
    elif isinstance(exc, RecursionError):
        kind, detail = "runtime", "RecursionError: recursion too deep"
    else:
        name = getattr(type(exc), "reported_name", type(exc).__name__)
        kind, detail = "runtime", f"{name}: {exc}"
    return RewardCodeError(kind, detail, lineno, line_text(source_lines, lineno))

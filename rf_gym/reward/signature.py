"""The entry point candidate code must define, and the check of its signature."""

from __future__ import annotations

import inspect
import types
from typing import Any

from rf_gym.reward.errors import FILENAME, RewardCodeError

ENTRY_POINT = "compute_reward"


def check_signature(fn: Any, source_lines: list[str]) -> types.FunctionType:
    """Checks that ``fn`` is a function callable as ``fn(state, action)``.

    Extra parameters are allowed only with defaults.

    Raises:
        RewardCodeError: kind ``missing`` if ``fn`` is None, ``signature`` otherwise.
    """
    if fn is None:
        raise RewardCodeError("missing", f"the code defines no function named {ENTRY_POINT}")
    if not isinstance(fn, types.FunctionType):
        raise RewardCodeError(
            "signature", f"{ENTRY_POINT} must be a function, got a {type(fn).__name__}"
        )
    params = list(inspect.signature(fn).parameters.values())
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    required = [p for p in positional if p.default is p.empty]
    takes_varargs = any(p.kind is p.VAR_POSITIONAL for p in params)
    keyword_required = [p for p in params if p.kind is p.KEYWORD_ONLY and p.default is p.empty]
    if len(required) > 2 or (len(positional) < 2 and not takes_varargs) or keyword_required:
        names = ", ".join(p.name for p in params)
        raise RewardCodeError(
            "signature",
            f"{ENTRY_POINT}({names}) must take exactly two positional arguments (state, action)",
        ).at_line(_def_line(fn), source_lines)
    return fn


def _def_line(fn: types.FunctionType) -> int | None:
    code = inspect.unwrap(fn).__code__
    return code.co_firstlineno if code.co_filename == FILENAME else None

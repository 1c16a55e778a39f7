"""The size cap on tensors that reward code creates, shared by every creation op."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rf_gym.reward.errors import RewardCodeError

# Largest tensor (in elements) that one creation or repeat op may produce: 64 MiB of float32.
MAX_ELEMENTS = 2**24


def check_numel(numel: int, what: str) -> None:
    """Raises a ``memory`` RewardCodeError if ``what`` would make more than MAX_ELEMENTS."""
    if numel > MAX_ELEMENTS:
        raise RewardCodeError(
            "memory",
            f"{what} would create a tensor of {numel:,} elements; "
            f"the limit in reward code is {MAX_ELEMENTS:,}",
        )


def dims_of(args: tuple, kwargs: dict, key: str = "size") -> Iterable[Any]:
    """The dimensions of a size given as ``f(*dims)``, ``f(dims)`` or ``f(size=dims)``."""
    if key in kwargs:
        args = (kwargs[key],)
    if len(args) == 1 and isinstance(args[0], (tuple, list)):
        return args[0]
    return args


def prod(dims: Iterable[Any]) -> int:
    """The product of ``dims`` (stopping once it passes the cap; 0 if they are no size)."""
    total = 1
    for dim in dims:
        try:
            total *= max(int(dim), 0)
        except (TypeError, ValueError, RuntimeError):
            return 0  # not a size; torch reports the real error
        if total > MAX_ELEMENTS:
            return total
    return total

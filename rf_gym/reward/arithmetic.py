"""Python arithmetic whose size is checked before it runs.

The call deadline cannot interrupt one C-level operation, and Python's integers and
sequence repetition make single operations as long as one likes: ``7 ** 10 ** 8``, a
``math.comb`` of millions, ``[0] * 10 ** 9``, a list doubled by ``l + l`` thirty times. So
the compiler turns every ``+``, ``*``, ``**`` and ``<<`` of reward code into
``_arith_(op, a, b)``, except where a number literal already bounds the result (``0.5 * x``,
``x + 1``), and ``+=``, ``*=``, ``**=``, ``<<=`` go through ``_inplacevar_``;
and the integer functions of ``math`` and the ``pow`` builtin are wrapped: an integer
result may hold at most :data:`MAX_INT_BITS` bits and a repeated or joined sequence at most
:data:`~rf_gym.reward.limits.MAX_ELEMENTS` items, worked out before the operation. Tensors
and floats go straight through.
"""

from __future__ import annotations

import builtins
import math
import operator
from collections.abc import Callable, Iterable
from typing import Any

from rf_gym.reward.errors import RewardCodeError
from rf_gym.reward.limits import MAX_ELEMENTS
from rf_gym.reward.ordering import ordered

MAX_INT_BITS = 1 << 16
"""The largest integer reward code may make, in bits (about 19,700 decimal digits)."""

OPERATORS: dict[str, Callable[[Any, Any], Any]] = {
    "*": operator.mul, "**": operator.pow, "<<": operator.lshift, "+": operator.add,
    "*=": operator.imul, "**=": operator.ipow, "<<=": operator.ilshift, "+=": operator.iadd,
}
_SEQUENCES = (str, list, tuple)


def _bits(n: int) -> int:
    return abs(n).bit_length()


def _int_result_bits(symbol: str, a: int, b: int) -> int:
    """An upper bound on the bits of ``a symbol b`` for integers."""
    if symbol.startswith("**"):
        return 0 if b <= 0 or _bits(a) <= 1 else _bits(a) * b
    if symbol.startswith("<<"):
        return _bits(a) + max(b, 0) if a else 0
    return _bits(a) + _bits(b)


def _refuse_int(what: str, bits: int) -> RewardCodeError:
    return RewardCodeError("memory", f"{what} would be an integer of about {bits:,} bits, more "
                           f"than the {MAX_INT_BITS:,} reward code may make")


def check_int_bits(what: str, bits: float) -> None:
    """Raises a ``memory`` error when an integer result would exceed :data:`MAX_INT_BITS`."""
    if bits > MAX_INT_BITS:
        raise _refuse_int(what, int(bits))


def arith(symbol: str, a: Any, b: Any) -> Any:
    """``_arith_``: ``a symbol b`` (``+``, ``*``, ``**``, ``<<`` or their in-place forms),
    after checking the size of an integer result or of a joined or repeated sequence."""
    if symbol in ("+", "+="):
        if isinstance(a, _SEQUENCES) and isinstance(b, _SEQUENCES) \
                and len(a) + len(b) > MAX_ELEMENTS:
            raise RewardCodeError("memory", f"joining sequences of {len(a):,} and {len(b):,} "
                                  f"items is more than the {MAX_ELEMENTS:,} items reward code "
                                  "may make")
    elif isinstance(a, int) and isinstance(b, int):
        check_int_bits(f"{symbol.rstrip('=')} of a {_bits(a):,}-bit and a {_bits(b):,}-bit "
                       "integer", _int_result_bits(symbol, a, b))
    elif symbol in ("*", "*=") and isinstance(a, int) != isinstance(b, int):
        sequence, count = (b, a) if isinstance(a, int) else (a, b)
        if isinstance(sequence, _SEQUENCES) and len(sequence) * count > MAX_ELEMENTS:
            raise RewardCodeError("memory", f"repeating a {type(sequence).__name__} of "
                                  f"{len(sequence):,} items {count:,} times is more than the "
                                  f"{MAX_ELEMENTS:,} items reward code may make")
    return OPERATORS[symbol](a, b)


def guarded_pow(base: Any, exponent: Any, modulus: Any = None) -> Any:
    """The ``pow`` builtin (three arguments need no check: the result is below the modulus)."""
    if modulus is not None:
        return builtins.pow(base, exponent, modulus)
    return arith("**", base, exponent)


def _factorial(n: int) -> int:
    check_int_bits(f"math.factorial({n})", n * math.log2(max(n, 2)))
    return math.factorial(n)


def _comb(n: int, k: int) -> int:
    check_int_bits(f"math.comb({n}, {k})", min(n, _bits(n) * max(k, 0)))
    return math.comb(n, k)


def _perm(n: int, k: int | None = None) -> int:
    check_int_bits(f"math.perm({n}, {k})", _bits(n) * (n if k is None else max(k, 0)))
    return math.perm(n, k)


def _lcm(*ints: int) -> int:
    check_int_bits("math.lcm(...)", sum(_bits(i) for i in ints))
    return math.lcm(*ints)


def _prod(iterable: Iterable[Any], *, start: Any = 1) -> Any:
    result = start
    for item in ordered(iterable):
        result = arith("*", result, item)
    return result


MATH_FUNCTIONS: dict[str, Callable[..., Any]] = {
    "factorial": _factorial, "comb": _comb, "perm": _perm, "lcm": _lcm, "prod": _prod,
    "pow": math.pow,  # float power: bounded
}
"""``math`` functions of reward code that stand in for the real ones."""

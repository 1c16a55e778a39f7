"""What reward code sees of its process: no hash order, no memory addresses.

A set of strings iterates in an order that changes with the process's hash seed, and the
``repr`` of a function or an object holds its address, which differs between processes and
between two instances of one program. Either would make a reward depend on the process that
computes it, so seed i of a k-seed job would no longer train what a one-seed job trains, and
the training cache would keep whichever result came first. So every door through which
reward code turns a set into a sequence, or a value into text, goes through this module:

* :func:`ordered` gives a set's items sorted by their type and shown form; ``for`` loops and
  comprehensions, unpacking, ``*starred`` arguments, the ``list``, ``tuple``, ``dict``,
  ``sorted``, ``min``, ``max``, ``sum``, ``any``, ``all``, ``enumerate``, ``zip``, ``map``,
  ``filter`` builtins, ``str.join`` and ``math.prod`` (``arithmetic.py``) all use it. A
  set whose items cannot be told apart by their shown form (objects compared by identity)
  is refused.
* :func:`shown_repr` and :func:`shown_str` are ``repr`` and ``str`` with sets in that order
  and without ``at 0x...`` addresses; ``str()``, ``repr()``, ``ascii()``, ``format()``,
  f-strings, ``%`` formatting and ``str.format`` use them.
"""

from __future__ import annotations

import builtins
import functools
import operator
import re
from collections.abc import Callable, Iterable
from typing import Any

import torch

from rf_gym.reward.errors import RewardCodeError

_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
_PLAIN = (str, int, float, complex, bool, type(None), torch.Tensor)


def ordered(iterable: Any) -> Any:
    """``iterable`` itself, or for a set or frozenset its items as a list in one order that
    no process state changes.

    Raises:
        RewardCodeError: Two items of the set have the same shown form (they are told apart
            only by identity, so no order between them is stable).
    """
    if not isinstance(iterable, (set, frozenset)):
        return iterable
    return [x for _, x in _keyed(iterable)]


def _keyed(items: set | frozenset) -> list[tuple[tuple[str, str], Any]]:
    """A set's items with their keys (type name, shown form), in key order."""
    keyed = sorted((((type(x).__name__, shown_repr(x)), x) for x in items), key=_sort_key)
    for (a, _), (b, _) in zip(keyed, keyed[1:], strict=False):
        if a == b:
            raise RewardCodeError("runtime", f"a set holds two items shown as {a[1]}; reward "
                                  "code may use sets only of values with an order-free form "
                                  "(numbers, strings, tuples of them)")
    return keyed


def _sort_key(pair: tuple[tuple[str, str], Any]) -> tuple[str, str]:
    return pair[0]


def shown_repr(obj: Any, _seen: frozenset[int] = frozenset()) -> str:
    """``repr(obj)`` with sets in :func:`ordered` order and no ``at 0x...`` addresses."""
    if isinstance(obj, _PLAIN):
        return repr(obj)
    if id(obj) in _seen:
        return "..."
    seen = _seen | {id(obj)}
    if isinstance(obj, (set, frozenset)):
        inner = ", ".join(shown for (_, shown), _ in _keyed(obj))  # hashable: no cycles
        name = type(obj).__name__
        if not inner:
            return f"{name}()"
        return f"{{{inner}}}" if type(obj) is set else f"{name}({{{inner}}})"
    if type(obj) in (list, tuple):
        inner = ", ".join(shown_repr(x, seen) for x in obj)
        return f"[{inner}]" if type(obj) is list else f"({inner}{',' if len(obj) == 1 else ''})"
    if type(obj) is dict:
        return "{" + ", ".join(f"{shown_repr(k, seen)}: {shown_repr(v, seen)}"
                               for k, v in obj.items()) + "}"
    return _ADDRESS.sub("", repr(obj))


def shown_str(obj: Any = "") -> str:
    """``str(obj)``, shown as :func:`shown_repr` shows it where ``str`` would use ``repr``."""
    if isinstance(obj, str):
        return builtins.str(obj)
    if isinstance(obj, (set, frozenset, list, tuple, dict)):
        return shown_repr(obj)
    return _ADDRESS.sub("", builtins.str(obj))


class _Shown:
    """A value as string formatting sees it: its shown forms (``%s``, ``%r``, ``{}``)."""

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value

    def __str__(self) -> str:
        return shown_str(self.value)

    def __repr__(self) -> str:
        return shown_repr(self.value)

    def __format__(self, spec: str) -> str:
        return format(shown_str(self.value), spec)


def for_formatting(value: Any) -> Any:
    """``value`` as a formatting operation may see it (numbers and tensors as they are)."""
    return value if isinstance(value, _PLAIN) else _Shown(value)


def formatted_value(value: Any, conversion: str | None) -> Any:
    """``_shown_``: an f-string field's value after its ``!s``/``!r``/``!a`` conversion."""
    if conversion == "s":
        return shown_str(value)
    if conversion == "r":
        return shown_repr(value)
    if conversion == "a":
        return _ascii(value)
    return for_formatting(value)


def modulo(left: Any, right: Any) -> Any:
    """``_mod_``: ``left % right``, with ``%`` formatting's arguments shown as above."""
    if not isinstance(left, str):
        return operator.mod(left, right)
    if type(right) is tuple:
        right = tuple(for_formatting(x) for x in right)
    elif type(right) is dict:
        right = {k: for_formatting(v) for k, v in right.items()}
    else:
        right = for_formatting(right)
    return left % right


def _ascii(obj: Any) -> str:
    return shown_repr(obj).encode("ascii", "backslashreplace").decode("ascii")


class _Door(type):
    """The metaclass of a builtin type's stand-in: ``isinstance`` checks test the real type,
    calls build a real instance from :func:`ordered` arguments."""

    def __instancecheck__(cls, obj: Any) -> bool:
        return isinstance(obj, cls.real)

    def __subclasscheck__(cls, sub: type) -> bool:
        return issubclass(sub, cls.real)

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        return cls.make(*args, **kwargs)

    def __repr__(cls) -> str:
        return f"<class {cls.real.__name__!r}>"


def _door(real: type, make: Callable[..., Any]) -> type:
    return _Door(real.__name__, (), {"real": real, "make": staticmethod(make)})


def _first_ordered(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` with its first argument (or, with several, each) passed through ordered()."""
    @functools.wraps(fn)
    def call(*args: Any, **kwargs: Any) -> Any:
        return fn(*(ordered(a) for a in args), **kwargs)
    return call


def joiner(separator: str) -> Callable[[Iterable[str]], str]:
    """``separator.join`` of reward code (a set joins in :func:`ordered` order)."""
    return lambda items: separator.join(ordered(items))


BUILTINS: dict[str, Any] = {
    "str": _door(str, shown_str),
    "list": _door(list, _first_ordered(list)),
    "tuple": _door(tuple, _first_ordered(tuple)),
    "dict": _door(dict, _first_ordered(dict)),
    "repr": shown_repr,
    "ascii": _ascii,
    "format": lambda value, spec="": format(for_formatting(value), spec),
    **{name: _first_ordered(getattr(builtins, name))
       for name in ("sorted", "min", "max", "sum", "any", "all")},
}
"""Builtins of reward code that turn a set into a sequence or a value into text."""

"""Plain classes in reward code: a small holder of weights and helper methods, nothing more.

Models sometimes write ``class Weights:`` with a few attributes and methods. Such a class is
built by :func:`build_class` (the ``__build_class__`` builtin of reward code) with the
metaclass :class:`CandidateClass`, which refuses bases, keywords and every special method
but ``__init__``: no ``__del__`` (which would run whenever the garbage collector frees the
object, outside any call's limits), no operator overloading, no descriptors. The static
check (``compiler.py``) refuses decorators, bases and keywords first, with the line; the
attribute guard lets reward code read and write the public attributes of these classes and
their instances only.
"""

from __future__ import annotations

import builtins
from collections.abc import Callable
from typing import Any

from rf_gym.reward.errors import RewardCodeError

ALLOWED_SPECIAL = frozenset({"__init__", "__module__", "__qualname__", "__doc__"})
"""The double-underscore names a candidate class's namespace may hold."""


class CandidateClass(type):
    """The metaclass of every class defined in reward code."""

    def __new__(mcls, name: str, bases: tuple, namespace: dict[str, Any]) -> CandidateClass:
        if bases:
            raise RewardCodeError("forbidden", f"class {name} may not have base classes in "
                                  "reward code")
        special = sorted(k for k in namespace
                         if k.startswith("__") and k not in ALLOWED_SPECIAL)
        if special:
            raise RewardCodeError("forbidden", f"class {name} defines {', '.join(special)}; "
                                  "reward-code classes may define __init__ and plain "
                                  "methods only")
        return super().__new__(mcls, name, (), namespace)


def build_class(body: Callable[..., Any], name: str, *bases: Any, **keywords: Any) -> type:
    """The ``__build_class__`` builtin of reward code: a :class:`CandidateClass`
    (RestrictedPython passes ``metaclass=__metaclass__``, which reward code cannot name;
    ``make_globals`` binds it to :class:`CandidateClass`)."""
    if keywords.pop("metaclass", CandidateClass) is not CandidateClass:
        raise RewardCodeError("forbidden", f"class {name} may not choose its metaclass")
    if bases or keywords:
        raise RewardCodeError("forbidden", f"class {name} may not have base classes or "
                              "keywords in reward code")
    return builtins.__build_class__(body, name, metaclass=CandidateClass)


def is_candidate_object(obj: Any) -> bool:
    """Whether ``obj`` is a class defined in reward code, or an instance of one."""
    return type(obj) is CandidateClass or type(type(obj)) is CandidateClass

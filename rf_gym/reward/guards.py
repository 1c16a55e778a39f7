"""Runtime guards: the globals and builtins compiled candidate code runs with.

RestrictedPython rewrites every attribute read into ``_getattr_(obj, name)``, every subscript
write into ``_write_(obj)[key] = value``, every ``for`` and comprehension into
``_getiter_(iterable)``, every ``x += y`` into ``x = _inplacevar_("+=", x, y)`` and every
``import`` into a call of the ``__import__`` builtin. This module supplies those hooks:

* ``_getattr_`` allows, per type, only the names in a whitelist (:data:`TYPE_ATTRIBUTES`,
  tensors by :data:`~rf_gym.reward.safe_torch.TENSOR_ATTRIBUTES`, sandboxed modules by their
  members). Anything else is a ``forbidden`` RewardCodeError naming the attribute.
* ``__import__`` hands out :class:`~rf_gym.reward.safe_torch.SafeModule` namespaces, never a
  real module.
* ``_getiter_`` and the ``_tick_()`` call injected at the top of every ``while`` body count
  loop iterations against a per-call :class:`LoopBudget`, and so do ``map``, ``filter``,
  ``zip``, ``enumerate`` and ``reversed`` (Python-level stand-ins: nesting a million of them
  ends in a ``RecursionError``, not in a C stack overflow).
* :mod:`~rf_gym.reward.ordering` supplies the builtins and hooks that turn a set into a
  sequence or a value into text: no hash order, no memory addresses.
* ``_write_`` allows item assignment into dicts, lists, tensors and the state view, and
  attribute assignment on instances of the plain classes reward code defines.

The loop budget names the line of a runaway loop quickly; the bound that no construct
bypasses (``sorted(key=...)``, recursion, a handler that catches the budget's error, a
``finally`` block) is time: the per-call deadline (``watchdog.call_deadline``: a watchdog
thread trips the budget, and ``_check_()`` at the top of every function, handler and
``finally`` block then raises) in a training, the alarm, CPU-time limit and kill in the
smoke test. Once the budget has run out it stays out for the rest of the call, and the call
fails even if the code caught the error.
"""

from __future__ import annotations

import builtins
import functools
import operator
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import torch
from RestrictedPython.Guards import (
    guarded_iter_unpack_sequence,
    guarded_unpack_sequence,
    safe_builtins,
)

from envs.registry import did_you_mean
from rf_gym.reward import arithmetic, ordering
from rf_gym.reward.budget import LOOP_BUDGET, LoopBudget
from rf_gym.reward.classes import CandidateClass, build_class, is_candidate_object
from rf_gym.reward.errors import RewardCodeError
from rf_gym.reward.formatting import safe_format
from rf_gym.reward.products import guarded_matmul
from rf_gym.reward.rotations import HELPERS
from rf_gym.reward.safe_torch import (
    MODULES,
    TENSOR_ATTRIBUTES,
    TENSOR_CHECKED_METHODS,
    SafeModule,
)
from rf_gym.reward.text_limits import MAX_SHOWN_NAME_CHARS, clip


class UnknownStateVariable(KeyError):
    """``state[name]`` for a name the task does not declare."""

    reported_name = "KeyError"

    def __str__(self) -> str:
        return str(self.args[0])


class StateView(Mapping):
    """The ``state`` argument: a per-call mapping of copies of the caller's tensors.

    Reading an unknown name raises :class:`UnknownStateVariable` listing the available ones.
    Assigning ``state[name] = value`` is allowed and changes only this call's view.
    """

    __slots__ = ("_data",)

    def __init__(self, data: dict[str, Any]) -> None:
        self._data = data

    def __getitem__(self, key: str) -> Any:
        try:
            return self._data[key]
        except KeyError:
            names = ", ".join(self._data) or "(none)"
            shown = clip(repr(key), MAX_SHOWN_NAME_CHARS)
            raise UnknownStateVariable(f"unknown state variable {shown}; available: {names}"
                                       ) from None

    def __setitem__(self, key: str, value: Any) -> None:
        self._data[key] = value

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __contains__(self, key: object) -> bool:
        return key in self._data

    def __repr__(self) -> str:
        return f"StateView({list(self._data)})"


def _words(text: str) -> frozenset[str]:
    return frozenset(text.split())


_NUMBER = _words("real imag conjugate is_integer bit_length as_integer_ratio")
TYPE_ATTRIBUTES: dict[type, frozenset[str]] = {
    dict: _words("get items keys values copy update pop setdefault"),
    StateView: _words("get items keys values"),
    list: _words("append extend insert pop remove index count copy reverse sort clear"),
    tuple: _words("count index"),
    str: _words("lower upper strip lstrip rstrip split join startswith endswith replace format"),
    int: _NUMBER,
    float: _NUMBER,
    bool: _NUMBER,
    torch.Size: _words("numel count index"),
    torch.dtype: _words("is_floating_point is_complex is_signed itemsize"),
    torch.device: _words("type index"),
    torch.finfo: _words("bits eps max min tiny smallest_normal resolution dtype"),
    torch.iinfo: _words("bits max min dtype"),
}
for _cls in vars(torch.return_types).values():
    if isinstance(_cls, type) and issubclass(_cls, tuple):
        TYPE_ATTRIBUTES[_cls] = _words("values indices")

# Every attribute name allowed on anything: the static check refuses all others.
ALLOWED_ATTRIBUTE_NAMES = frozenset(TENSOR_ATTRIBUTES).union(
    *TYPE_ATTRIBUTES.values(), *(module.members for module in MODULES.values())
)


def _type_label(obj: Any) -> str:
    return "tensor" if isinstance(obj, torch.Tensor) else type(obj).__name__


def forbidden_attribute(obj: Any, name: str) -> RewardCodeError:
    """The error for reading ``obj.name`` where the whitelist does not allow it."""
    allowed = TENSOR_ATTRIBUTES if isinstance(obj, torch.Tensor) else _allowed(type(obj))
    name = clip(name, MAX_SHOWN_NAME_CHARS)
    hint = did_you_mean(name, allowed, n=3)
    what = (
        " (tensors allow math, reductions, shape ops, .item(), .tolist() and .to(); "
        "no .numpy(), storage, hooks or autograd)"
        if isinstance(obj, torch.Tensor)
        else ""
    )
    return RewardCodeError(
        "forbidden",
        f"attribute '{name}' of a {_type_label(obj)} is not allowed in reward code{what}{hint}",
    )


@functools.cache
def _allowed(cls: type) -> frozenset[str]:
    if cls in TYPE_ATTRIBUTES:
        return TYPE_ATTRIBUTES[cls]
    for base, names in TYPE_ATTRIBUTES.items():
        if issubclass(cls, base):
            return names
    return frozenset()


def guarded_getattr(obj: Any, name: str, *default: Any) -> Any:
    """``_getattr_``: ``obj.name`` if the whitelist for ``obj``'s type allows ``name``."""
    if not isinstance(name, str) or name.startswith("_"):
        shown = clip(repr(name), MAX_SHOWN_NAME_CHARS)
        raise RewardCodeError("forbidden", f"attribute {shown} is not allowed in reward code")
    if isinstance(obj, torch.Tensor):
        if name not in TENSOR_ATTRIBUTES:
            raise forbidden_attribute(obj, name)
        checked = TENSOR_CHECKED_METHODS.get(name)
        return functools.partial(checked, obj) if checked else getattr(obj, name)
    if type(obj) is SafeModule:
        return obj.lookup(name)
    if is_candidate_object(obj):
        return getattr(obj, name, *default)
    if type(obj) is str and name in ("format", "join"):
        return functools.partial(safe_format, obj) if name == "format" else ordering.joiner(obj)
    if name not in _allowed(type(obj)):
        raise forbidden_attribute(obj, name)
    return getattr(obj, name, *default)


def guarded_hasattr(obj: Any, name: str) -> bool:
    """The ``hasattr`` builtin: False for anything the whitelist refuses."""
    try:
        guarded_getattr(obj, name)
    except (RewardCodeError, AttributeError):
        return False
    return True


class _ItemWriter:
    """What ``_write_(tensor)`` returns: allows ``t[i] = v`` and nothing else."""

    __slots__ = ("_target",)

    def __init__(self, target: torch.Tensor) -> None:
        object.__setattr__(self, "_target", target)

    def __setattr__(self, name: str, value: Any) -> None:
        raise RewardCodeError("forbidden", f"cannot assign attribute '{name}' of a tensor in "
                              "reward code (only to self.<name> in a method of a class the "
                              "code defines)")

    def __setitem__(self, key: Any, value: Any) -> None:
        self._target[key] = value

    def __delitem__(self, key: Any) -> None:
        del self._target[key]


def guarded_write(obj: Any) -> Any:
    """``_write_``: the target of an item assignment, if it may be written."""
    if type(obj) in (dict, list, StateView) or is_candidate_object(obj):
        return obj
    if isinstance(obj, torch.Tensor):
        return _ItemWriter(obj)
    raise RewardCodeError(
        "forbidden", f"cannot assign items or attributes of a {_type_label(obj)} in reward code"
    )


_INPLACE_OPERATORS: dict[str, Callable[[Any, Any], Any]] = {
    "+=": functools.partial(arithmetic.arith, "+="),
    "-=": operator.isub,
    "*=": functools.partial(arithmetic.arith, "*="),
    "/=": operator.itruediv,
    "%=": operator.imod,
    "**=": functools.partial(arithmetic.arith, "**="),
    "<<=": functools.partial(arithmetic.arith, "<<="),
    ">>=": operator.irshift,
    "|=": operator.ior,
    "^=": operator.ixor,
    "&=": operator.iand,
    "//=": operator.ifloordiv,
    "@=": guarded_matmul,
}


def guarded_inplacevar(op: str, target: Any, value: Any) -> Any:
    """``_inplacevar_``: ``target op value`` for a local name."""
    return _INPLACE_OPERATORS[op](target, value)


def guarded_import(
    name: str,
    globals: Any = None,
    locals: Any = None,
    fromlist: Any = (),
    level: int = 0,
) -> SafeModule:
    """The ``__import__`` builtin: sandboxed ``torch``, ``math`` and ``typing`` only."""
    module = MODULES.get(name)
    if level or module is None:
        # The static check refuses every other import statement, so this is torch's own
        # code importing one of its modules from inside a call the candidate made.
        internal = name.startswith("torch.")
        raise RewardCodeError("forbidden", internal_import_refusal(name) if internal
                              else import_refusal(name))
    for member in fromlist or ():
        if member not in module.members:
            raise RewardCodeError("forbidden", module.missing_message(member))
    return module if fromlist else MODULES[name.partition(".")[0]]


def import_refusal(name: str) -> str:
    """Why ``import name`` is refused."""
    return (
        f"import of '{name}' is not allowed: reward code may import only torch "
        "(with torch.nn.functional) and math, typing for hints, and the rotation helpers "
        "(quat_mul, quat_rotate_inverse, ...) from isaacgym.torch_utils or "
        "utils.torch_jit_utils"
    )


def internal_import_refusal(name: str) -> str:
    """Why a torch call that imports torch's module ``name`` is refused."""
    if name.startswith(("torch.cuda", "torch.utils._device", "torch.mps", "torch.xpu")):
        return ("this line needs another device (torch.device(...) as a context, or a GPU): "
                "reward code runs on the CPU tensors it is given")
    return (f"this line needs torch's internal module '{name}', which reward code cannot "
            "reach; use elementwise math, reductions, shape and creation ops")


class NullPrint:
    """``print`` in candidate code: accepted and discarded."""

    def __init__(self, _getattr_: Any = None) -> None:
        pass

    def _call_print(self, *objects: Any, **kwargs: Any) -> None:
        pass

    def __call__(self) -> str:
        return ""


def _apply(fn: Callable, *args: Any, **kwargs: Any) -> Any:
    return fn(*args, **kwargs)


def capped_range(*args: int) -> range:
    """The ``range`` builtin, refusing ranges longer than the loop budget."""
    result = range(*args)
    try:
        too_long = len(result) > LOOP_BUDGET
    except OverflowError:
        too_long = True
    if too_long:
        raise RewardCodeError("timeout", f"range{args} is longer than {LOOP_BUDGET:,} items")
    return result


# Builtins that exist in Python but not in reward code; using one is a `forbidden` error.
FORBIDDEN_BUILTINS = _words(
    "open eval exec compile globals locals vars dir type input breakpoint help exit quit "
    "memoryview bytearray bytes object super classmethod staticmethod property setattr "
    "delattr iter id __import__ hash aiter anext"
)
_UNSAFE_EXCEPTIONS = _words("BaseException SystemExit KeyboardInterrupt GeneratorExit")


def _refuse_builtin(name: str) -> Callable[..., Any]:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise RewardCodeError("forbidden", forbidden_builtin_message(name))

    return refuse


def forbidden_builtin_message(name: str) -> str:
    """Why the builtin ``name`` is refused."""
    if name == "hash":
        return ("'hash' is not available in reward code: a string's hash changes from one "
                "process to the next, so the reward would too")
    return f"'{name}' is not available in reward code (no file, network or interpreter access)"


def _builtins() -> dict[str, Any]:
    table = {k: v for k, v in safe_builtins.items() if k not in _UNSAFE_EXCEPTIONS}
    table |= {name: _refuse_builtin(name) for name in FORBIDDEN_BUILTINS}
    table |= {name: getattr(builtins, name)
              for name in "enumerate zip reversed map filter set frozenset next".split()}
    table |= ordering.BUILTINS  # no hash order, no addresses: list, tuple, dict, sorted, ...
    table["pow"] = arithmetic.guarded_pow
    table |= {"range": capped_range, "getattr": guarded_getattr, "hasattr": guarded_hasattr}
    table["__import__"] = guarded_import
    table["__build_class__"] = build_class
    return table


SAFE_BUILTINS: dict[str, Any] = _builtins()


def make_globals(budget: LoopBudget) -> dict[str, Any]:
    """A fresh globals dict for one compiled candidate, its loops counted by ``budget``."""
    return {
        "__builtins__": SAFE_BUILTINS,
        "__name__": "reward_candidate",
        "torch": MODULES["torch"],  # torch and math are in scope without imports
        "math": MODULES["math"],
        **HELPERS,  # quat_mul, quat_rotate_inverse, ... as Isaac Gym reward code calls them
        "__metaclass__": CandidateClass,
        "_getattr_": guarded_getattr,
        "_matmul_": guarded_matmul,
        "_getitem_": operator.getitem,
        **budget.builtins(),
        "_getiter_": budget.iterate,
        "_tick_": budget.tick,
        "_check_": budget.check,
        "_write_": guarded_write,
        "_inplacevar_": guarded_inplacevar,
        "_iter_unpack_sequence_": guarded_iter_unpack_sequence,
        "_unpack_sequence_": guarded_unpack_sequence,
        "_print_": NullPrint,
        "_apply_": _apply,
        "_ordered_": ordering.ordered,
        "_shown_": ordering.formatted_value,
        "_mod_": ordering.modulo,
        "_arith_": arithmetic.arith,
    }

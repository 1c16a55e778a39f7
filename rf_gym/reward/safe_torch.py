"""The whitelisted ``torch`` and ``math`` namespaces that candidate reward code sees.

A real module in scope is a door to everything reachable from its attributes
(``torch.load``, ``torch.utils``, ``torch._C`` ...), so candidate code never gets one. It gets a
:class:`SafeModule` holding only named, reviewed members: elementwise math, reductions, shape
ops, creation ops (capped at :data:`MAX_ELEMENTS` elements), dtypes and constants. Tensors it
handles are real tensors, but the attribute guard (``guards.py``) lets it read only the names in
:data:`TENSOR_ATTRIBUTES`; methods that can allocate without bound are wrapped so that they
check the size of their result first.
"""

from __future__ import annotations

import functools
import math
import typing
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as torch_functional

from envs.registry import did_you_mean
from rf_gym.reward.arithmetic import MATH_FUNCTIONS
from rf_gym.reward.errors import RewardCodeError
from rf_gym.reward.limits import check_numel, dims_of, prod
from rf_gym.reward.products import TENSOR_PRODUCTS, TORCH_PRODUCTS
from rf_gym.reward.random_ops import TENSOR_RANDOM, TORCH_RANDOM
from rf_gym.reward.rotations import HELPERS
from rf_gym.reward.scalars import scalar_tolerant


def _sized(fn: Callable, name: str) -> Callable:
    """Wraps ``zeros(*size)``-style creation ops."""

    @functools.wraps(fn)
    def wrapper(*size: Any, **kwargs: Any) -> torch.Tensor:
        check_numel(prod(dims_of(size, kwargs)), f"torch.{name}")
        return fn(*size, **kwargs)

    return wrapper


def _full(size: Any, *args: Any, **kwargs: Any) -> torch.Tensor:
    check_numel(prod(dims_of((size,), {})), "torch.full")
    return torch.full(size, *args, **kwargs)


def _arange_numel(args: tuple, kwargs: dict) -> int:
    names = ("start", "end", "step")
    bounds = {"end": args[0]} if len(args) == 1 else dict(zip(names, args, strict=False))
    bounds |= {k: kwargs[k] for k in names if k in kwargs}
    try:
        start, end = float(bounds.get("start", 0)), float(bounds["end"])
        step = float(bounds.get("step", 1))
        return math.ceil((end - start) / step) if step else 0
    except (KeyError, TypeError, ValueError, OverflowError, RuntimeError):
        return 0  # not a range; torch reports the real error


def _arange(*args: Any, **kwargs: Any) -> torch.Tensor:
    check_numel(_arange_numel(args, kwargs), "torch.arange")
    return torch.arange(*args, **kwargs)


def _spaced(fn: Callable, name: str) -> Callable:
    """Wraps ``linspace(start, end, steps)``-style ops."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> torch.Tensor:
        steps = kwargs.get("steps", args[2] if len(args) > 2 else 0)
        check_numel(prod((steps,)), f"torch.{name}")
        return fn(*args, **kwargs)

    return wrapper


def _eye(n: Any, m: Any = None, **kwargs: Any) -> torch.Tensor:
    check_numel(prod((n, n if m is None else m)), "torch.eye")
    return torch.eye(n, **kwargs) if m is None else torch.eye(n, m, **kwargs)


def _product_of_sizes(fn: Callable, name: str) -> Callable:
    """Wraps ``outer(a, b)``-style ops whose result has ``a.numel() * b.numel()`` elements."""

    @functools.wraps(fn)
    def wrapper(a: Any, b: Any, *args: Any, **kwargs: Any) -> torch.Tensor:
        if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
            check_numel(a.numel() * b.numel(), f"torch.{name}")
        return fn(a, b, *args, **kwargs)

    return wrapper


def tensor_repeat(t: torch.Tensor, *sizes: Any) -> torch.Tensor:
    """``t.repeat(*sizes)`` with a size check."""
    check_numel(t.numel() * prod(dims_of(sizes, {})), "Tensor.repeat")
    return t.repeat(*sizes)


def tensor_tile(t: torch.Tensor, *dims: Any) -> torch.Tensor:
    """``t.tile(*dims)`` / ``torch.tile(t, dims)`` with a size check."""
    check_numel(t.numel() * prod(dims_of(dims, {}, "dims")), "tile")
    return t.tile(*dims)


def _expanded_numel(t: torch.Tensor, sizes: list[Any]) -> int:
    offset = len(sizes) - t.ndim
    dims = [
        (t.shape[i - offset] if i >= offset else 1) if _is_minus_one(s) else s
        for i, s in enumerate(sizes)
    ]
    return prod(dims)


def _is_minus_one(value: Any) -> bool:
    try:
        return int(value) == -1
    except (TypeError, ValueError, RuntimeError):
        return False


def tensor_expand(t: torch.Tensor, *sizes: Any) -> torch.Tensor:
    """``t.expand(*sizes)`` with a size check (the view is cheap, what follows is not)."""
    check_numel(_expanded_numel(t, list(dims_of(sizes, {}))), "Tensor.expand")
    return t.expand(*sizes)


def _broadcast_to(t: torch.Tensor, size: Any) -> torch.Tensor:
    check_numel(_expanded_numel(t, list(dims_of((size,), {}))), "torch.broadcast_to")
    return torch.broadcast_to(t, size)


def tensor_repeat_interleave(t: torch.Tensor, repeats: Any = None, *args: Any, **kw: Any) -> Any:
    """``t.repeat_interleave(repeats, dim)`` with a size check (by the largest repeat)."""
    if repeats is None:  # torch.repeat_interleave(repeats): t holds the counts
        check_numel(int(t.sum()) if t.numel() else 0, "repeat_interleave")
        return torch.repeat_interleave(t, *args, **kw)
    if isinstance(repeats, torch.Tensor):
        most = int(repeats.max()) if repeats.numel() else 0
    else:
        most = repeats
    check_numel(t.numel() * prod((most,)), "repeat_interleave")
    return t.repeat_interleave(repeats, *args, **kw)


def _new_sized(method: str) -> Callable:
    def new(t: torch.Tensor, *size: Any, **kwargs: Any) -> torch.Tensor:
        check_numel(prod(dims_of(size[:1] if method == "new_full" else size, kwargs)), method)
        return getattr(t, method)(*size, **kwargs)

    return new


def tensor_to(t: torch.Tensor, *args: Any, **kwargs: Any) -> torch.Tensor:
    """``t.to(...)``: dtypes and the CPU only (reward code gets CPU tensors and returns
    them; another device would need torch modules outside the sandbox)."""
    for arg in (*args, kwargs.get("device")):
        if isinstance(arg, (str, torch.device)) and torch.device(arg).type != "cpu":
            raise RewardCodeError("forbidden", f".to({str(arg)!r}) is not allowed: reward code "
                                  "runs on the CPU tensors it is given (no other devices)")
    return t.to(*args, **kwargs)


def jit_identity(obj: Any = None, *args: Any, **kwargs: Any) -> Any:
    """``torch.jit.script`` and friends: reward code runs eagerly, so they return their input."""
    return obj


def jit_annotate(the_type: Any, value: Any) -> Any:
    """``torch.jit.annotate(List[Tensor], [])``: the value (the type is for TorchScript)."""
    return value


def jit_false() -> bool:
    """``torch.jit.is_scripting()`` / ``is_tracing()``: reward code is never scripted here."""
    return False


def _zeros_like(t: torch.Tensor, **kwargs: Any) -> torch.Tensor:
    return torch.zeros_like(t, **kwargs)


def _cdist(a: torch.Tensor, b: torch.Tensor, *args: Any, **kwargs: Any) -> torch.Tensor:
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.ndim and b.ndim:
        rows = a.numel() // max(a.shape[-1], 1)
        check_numel(rows * (b.shape[-2] if b.ndim > 1 else 1), "torch.cdist")
    return torch.cdist(a, b, *args, **kwargs)


class _TensorMeta(type):
    def __instancecheck__(cls, obj: Any) -> bool:
        return isinstance(obj, torch.Tensor)

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        raise RewardCodeError(
            "forbidden", "torch.Tensor(...) is not allowed; use torch.tensor or torch.zeros"
        )


class Tensor(metaclass=_TensorMeta):
    """Stands in for ``torch.Tensor`` in hints and ``isinstance``; cannot be called."""


class SafeModule:
    """A read-only namespace of reviewed members, shown to candidate code as a module."""

    __slots__ = ("_name", "_members")

    def __init__(self, name: str, members: dict[str, Any]) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_members", dict(members))

    @property
    def name(self) -> str:
        """Dotted name, e.g. ``"torch.nn.functional"``."""
        return self._name

    @property
    def members(self) -> dict[str, Any]:
        """A copy of the members."""
        return dict(self._members)

    def lookup(self, attr: str) -> Any:
        """The member ``attr``, or a ``forbidden`` RewardCodeError saying what exists."""
        try:
            return self._members[attr]
        except KeyError:
            raise RewardCodeError("forbidden", self.missing_message(attr)) from None

    def missing_message(self, attr: str) -> str:
        """Why ``<module>.attr`` is refused, with near matches."""
        hint = did_you_mean(attr, self._members, n=3, prefix=self._name + ".")
        return (
            f"{self._name}.{attr} is not available in reward code (only elementwise math, "
            f"reductions, shape and creation ops are; no file, network or interpreter "
            f"access){hint}"
        )

    def __getattr__(self, attr: str) -> Any:  # used by `from torch import x` only
        try:
            return self._members[attr]
        except KeyError:
            raise AttributeError(attr) from None

    def __setattr__(self, attr: str, value: Any) -> None:
        raise RewardCodeError("forbidden", f"cannot assign to {self._name}.{attr}")

    def __repr__(self) -> str:
        return f"<sandboxed module {self._name!r}>"


_TORCH_FUNCTIONS = """
abs absolute acos arccos acosh arccosh add addcdiv addcmul all allclose amax amin aminmax any
argmax argmin argsort as_tensor asin arcsin asinh arcsinh atan arctan atan2 arctan2 atanh arctanh
bmm broadcast_shapes broadcast_tensors bucketize cat ceil chunk clamp clamp_max clamp_min clip
clone column_stack concat concatenate cos cosh cosine_similarity count_nonzero cross cummax
cummin cumprod cumsum deg2rad diag diagonal diff dist div divide dot dstack einsum eq equal erf
erfc exp exp2 expm1 flatten flip floor floor_divide fmax fmin fmod frac full_like gather ge
greater greater_equal gt heaviside hstack hypot index_select inner is_floating_point is_tensor
isclose isfinite isinf isnan isneginf isposinf le lerp less less_equal log log10 log1p log2
logaddexp logical_and logical_not logical_or logical_xor logsumexp lt masked_fill masked_select
matmul max maximum mean median min minimum mm movedim mul multiply mv nan_to_num nanmean
nansum narrow ne neg negative nonzero norm not_equal numel ones_like pairwise_distance permute
pow prod quantile rad2deg reciprocal relu remainder reshape roll round rsqrt scatter
scatter_add select sgn sigmoid sign sin sinc sinh softmax log_softmax sort split sqrt square
squeeze stack std std_mean sub subtract sum swapaxes swapdims t take take_along_dim tan tanh
tensor tensordot topk trace transpose tril triu true_divide trunc unbind unsqueeze var var_mean
vstack where zeros_like finfo iinfo device no_grad get_default_dtype copysign isin
bitwise_not bitwise_and bitwise_or bitwise_xor Size
"""
_TORCH_CONSTANTS = """
pi e inf nan float16 float32 float64 bfloat16 half float double int8 int16 int32 int64 uint8
int long bool
"""
_TENSOR_PLAIN = """
shape dtype device ndim T mT is_cuda requires_grad
abs absolute acos arccos add addcdiv addcmul all allclose amax amin aminmax any argmax argmin
argsort asin arcsin atan arctan atan2 arctan2 bool ceil chunk clamp clamp_max clamp_min clip
clone contiguous cos cosh count_nonzero cpu cross cummax cummin cumprod cumsum deg2rad detach
diag diagonal diff dim dist div divide dot double element_size eq equal erf exp expm1 expand_as
flatten flip fliplr flipud float floor floor_divide fmod frac gather ge greater greater_equal gt
half heaviside hypot index_add index_fill index_put index_select int is_contiguous
is_floating_point isclose isfinite isinf isnan item le lerp less less_equal log log10 log1p log2
log_softmax logaddexp logical_and logical_not logical_or logical_xor logsumexp long lt
masked_fill masked_select matmul max maximum mean median min minimum mm movedim mul multiply mv
nan_to_num nanmean nansum narrow ne neg negative nelement new_tensor nonzero norm not_equal
numel permute pow prod quantile rad2deg reciprocal relu remainder reshape reshape_as roll round
rsqrt scatter scatter_add select sgn sigmoid sign sin sinc sinh size softmax sort split sqrt
square squeeze std sub subtract sum swapaxes swapdims t take take_along_dim tan tanh to tolist
topk transpose tril triu true_divide trunc type type_as unbind unflatten unsqueeze var view
view_as where
abs_ add_ addcdiv_ addcmul_ ceil_ clamp_ clamp_max_ clamp_min_ clip_ copy_ cos_ div_ exp_ fill_
floor_ index_add_ index_fill_ index_put_ lerp_ log_ masked_fill_ mul_ nan_to_num_ neg_ pow_
reciprocal_ relu_ round_ scatter_ scatter_add_ sigmoid_ sign_ sin_ sqrt_ square_ squeeze_ sub_
t_ tanh_ transpose_ unsqueeze_ zero_
"""
_FUNCTIONAL = """
relu relu6 leaky_relu elu selu celu gelu silu mish softplus softsign sigmoid tanh hardtanh
hardsigmoid hardswish logsigmoid tanhshrink softmax softmin log_softmax normalize
cosine_similarity pairwise_distance mse_loss l1_loss smooth_l1_loss huber_loss
"""
_LINALG = "norm vector_norm matrix_norm cross vecdot det inv"
_SPECIAL = """
expit logit erf erfc erfcx erfinv exp2 expm1 log1p log_softmax softmax sinc round xlogy
xlog1py entr ndtr ndtri log_ndtr i0 i0e i1 i1e logsumexp psi digamma gammaln polygamma
multigammaln zeta
"""
_TYPING = "Any Callable Dict Iterable List Literal Mapping Optional Sequence Tuple Union"

TENSOR_CHECKED_METHODS: dict[str, Callable] = {
    "repeat": tensor_repeat,
    "tile": tensor_tile,
    "expand": tensor_expand,
    "repeat_interleave": tensor_repeat_interleave,
    "new_zeros": _new_sized("new_zeros"),
    "new_ones": _new_sized("new_ones"),
    "new_full": _new_sized("new_full"),
    "to": tensor_to,
    **TENSOR_PRODUCTS,
    **TENSOR_RANDOM,
}
TENSOR_ATTRIBUTES = frozenset(_TENSOR_PLAIN.split()) | frozenset(TENSOR_CHECKED_METHODS)


def _pick(module: Any, names: str) -> dict[str, Any]:
    return {n: getattr(module, n) for n in names.split() if hasattr(module, n)}


def _torch_members() -> dict[str, Any]:
    members = _pick(torch, _TORCH_FUNCTIONS) | _pick(torch, _TORCH_CONSTANTS)
    members |= {name: _sized(getattr(torch, name), name) for name in ("zeros", "ones")}
    members |= {"full": _full, "arange": _arange, "eye": _eye, "tile": tensor_tile}
    members |= {n: _spaced(getattr(torch, n), n) for n in ("linspace", "logspace")}
    members |= {n: _product_of_sizes(getattr(torch, n), n) for n in ("outer", "kron")}
    members |= {"broadcast_to": _broadcast_to, "repeat_interleave": tensor_repeat_interleave}
    members |= {"empty": members["zeros"], "empty_like": _zeros_like, "cdist": _cdist}
    members |= scalar_tolerant(torch) | TORCH_RANDOM | TORCH_PRODUCTS
    members["Tensor"] = Tensor
    return members


def _build_modules() -> dict[str, SafeModule]:
    functional = SafeModule("torch.nn.functional", _pick(torch_functional, _FUNCTIONAL))
    nn = SafeModule("torch.nn", {"functional": functional})
    linalg = SafeModule("torch.linalg", _pick(torch.linalg, _LINALG))
    special = SafeModule("torch.special", _pick(torch.special, _SPECIAL))
    jit = SafeModule("torch.jit", {n: jit_identity for n in ("script", "ignore", "unused",
                                                             "export", "script_method")}
                     | {"annotate": jit_annotate, "is_scripting": jit_false,
                        "is_tracing": jit_false})
    torch_ns = SafeModule("torch", _torch_members() | {"nn": nn, "linalg": linalg, "jit": jit,
                                                       "special": special})
    math_ns = SafeModule("math", {n: getattr(math, n) for n in dir(math) if n[0] != "_"}
                         | MATH_FUNCTIONS)
    typing_ns = SafeModule("typing", _pick(typing, _TYPING))
    modules = [torch_ns, nn, functional, linalg, special, jit, math_ns, typing_ns,
               *_helper_modules()]
    return {module.name: module for module in modules}


HELPER_MODULES = ("isaacgym.torch_utils", "utils.torch_jit_utils",
                  "isaacgymenvs.utils.torch_jit_utils")
"""Where Isaac Gym code imports the rotation helpers from; each gives :data:`HELPERS`."""


def _helper_modules() -> list[SafeModule]:
    """The helper modules and the packages above them (``isaacgym``, ``utils``, ...)."""
    made: dict[str, SafeModule] = {}
    for dotted in HELPER_MODULES:
        made[dotted] = SafeModule(dotted, HELPERS)
        parts = dotted.split(".")
        for depth in range(len(parts) - 1, 0, -1):
            name, child = ".".join(parts[:depth]), ".".join(parts[:depth + 1])
            members = made[name].members if name in made else {}
            made[name] = SafeModule(name, members | {parts[depth]: made[child]})
    return list(made.values())


# Every module candidate code may import, by dotted name.
MODULES: dict[str, SafeModule] = _build_modules()
MISSING_NAMES = {
    name: sorted(set(names.split()) - set(MODULES[name].members))
    for name, names in [
        ("torch", _TORCH_FUNCTIONS + _TORCH_CONSTANTS),
        ("torch.nn.functional", _FUNCTIONAL),
        ("torch.linalg", _LINALG),
        ("torch.special", _SPECIAL),
    ]
}

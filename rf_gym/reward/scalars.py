"""TorchScript's number forms of torch functions, which eager torch refuses.

Reward code written for Isaac Gym is often decorated with ``@torch.jit.script``, and
TorchScript accepts Python numbers where eager torch wants tensors: ``torch.exp(0.5)`` and
``torch.sqrt(2.0)`` (a number in, a number out), ``torch.maximum(x, 0.0)`` or
``torch.atan2(y, 1.0)`` (a number beside a tensor). Reward code runs eagerly here, so the
sandbox's ``torch`` wraps these functions: numbers are turned into tensors of the other
argument's dtype and device, and a call on numbers alone returns a Python float, as
TorchScript's ``float`` overloads do. Calls on tensors only go straight to torch.
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Callable
from typing import Any

import torch

UNARY = """
abs absolute acos arccos acosh arccosh asin arcsin asinh arcsinh atan arctan atanh arctanh
ceil cos cosh deg2rad erf erfc exp exp2 expm1 floor frac log log10 log1p log2 neg negative
rad2deg reciprocal relu round rsqrt sigmoid sign sgn sin sinc sinh sqrt square tan tanh trunc
"""
"""Elementwise functions of one input: a number gives a number."""

BINARY = """
maximum minimum fmax fmin atan2 arctan2 hypot logaddexp heaviside remainder fmod copysign
"""
"""Elementwise functions of two inputs: a number beside a tensor becomes a tensor."""

BOUNDED = "clamp clip clamp_min clamp_max"
"""``fn(input, min, max)``: a number input gives a number; mixed bounds become tensors."""


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, torch.Tensor)


def _like(value: Any, other: torch.Tensor | None) -> Any:
    """``value`` as a tensor of ``other``'s dtype and device if it is a number."""
    if not _is_number(value):
        return value
    if other is None:
        return torch.tensor(float(value), dtype=torch.float64)
    dtype = other.dtype if other.is_floating_point() else torch.get_default_dtype()
    return torch.tensor(value, dtype=dtype, device=other.device)


INTEGER_RESULTS = frozenset({"floor", "ceil"})
"""Unary functions whose TorchScript number form returns an ``int`` (``aten::floor.float``)."""


def _number_result(result: torch.Tensor) -> float | bool:
    return result.item()


def unary(fn: Callable) -> Callable:
    """``fn(x, ...)`` that also takes a number ``x`` (computed in float64, returned as one)."""

    cast = int if fn.__name__ in INTEGER_RESULTS else None

    @functools.wraps(fn)
    def wrapper(x: Any, *args: Any, **kwargs: Any) -> Any:
        if _is_number(x):
            result = _number_result(fn(torch.tensor(float(x), dtype=torch.float64), *args,
                                       **kwargs))
            return cast(result) if cast else result
        return fn(x, *args, **kwargs)

    return wrapper


def binary(fn: Callable) -> Callable:
    """``fn(a, b, ...)`` where either of ``a`` and ``b`` may be a number."""

    @functools.wraps(fn)
    def wrapper(a: Any, b: Any, *args: Any, **kwargs: Any) -> Any:
        if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
            return fn(a, b, *args, **kwargs)
        tensor = a if isinstance(a, torch.Tensor) else b if isinstance(b, torch.Tensor) else None
        result = fn(_like(a, tensor), _like(b, tensor), *args, **kwargs)
        return _number_result(result) if tensor is None else result

    return wrapper


def bounded(fn: Callable) -> Callable:
    """``clamp(x, min, max)`` with a number ``x``, or one tensor bound and one number."""

    @functools.wraps(fn)
    def wrapper(x: Any, *args: Any, **kwargs: Any) -> Any:
        number = _is_number(x)
        if number:
            x = torch.tensor(float(x), dtype=torch.float64)
        bounds = list(args) + list(kwargs.values())
        if any(isinstance(v, torch.Tensor) for v in bounds):
            args = tuple(_like(v, x) for v in args)
            kwargs = {k: _like(v, x) for k, v in kwargs.items()}
        result = fn(x, *args, **kwargs)
        return _number_result(result) if number else result

    return wrapper


def scalar_tolerant(module: Any) -> dict[str, Callable]:
    """The wrapped functions of ``module`` (torch), by name."""
    members: dict[str, Callable] = {}
    for names, wrap in ((UNARY, unary), (BINARY, binary), (BOUNDED, bounded)):
        for name in names.split():
            if hasattr(module, name):
                members[name] = wrap(getattr(module, name))
    return members

"""Size checks for the ops whose result is a product of their inputs' sizes.

``torch.diag(torch.zeros(5000))`` makes 25 million elements from 5,000, and so can a matrix
product, an ``einsum`` or a ``tensordot``. Each wrapper here works out the size of the
result from the inputs' shapes, refuses it past :data:`~rf_gym.reward.limits.MAX_ELEMENTS`
before torch allocates anything, and then calls torch. Shapes torch would refuse anyway give
size 0 here, so torch's own error reaches the candidate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch

from rf_gym.reward.limits import check_numel


def _shape(x: Any) -> tuple[int, ...] | None:
    return tuple(x.shape) if isinstance(x, torch.Tensor) else None


def matmul_numel(a: Any, b: Any) -> int:
    """Elements of ``a @ b`` (0 where torch would refuse the shapes)."""
    sa, sb = _shape(a), _shape(b)
    if sa is None or sb is None or not sa or not sb:
        return 0
    rows = sa[-2] if len(sa) > 1 else 1
    cols = sb[-1] if len(sb) > 1 else 1
    try:
        batch = torch.broadcast_shapes(sa[:-2], sb[:-2])
    except RuntimeError:
        return 0
    return math.prod(batch) * rows * cols


def inner_numel(a: Any, b: Any) -> int:
    """Elements of ``torch.inner(a, b)``: every leading index of ``a`` with every one of
    ``b``."""
    sa, sb = _shape(a), _shape(b)
    if sa is None or sb is None:
        return 0
    return math.prod(sa[:-1]) * math.prod(sb[:-1])


def diag_numel(t: Any, diagonal: int = 0, *args: Any, **kwargs: Any) -> int:
    """Elements of ``torch.diag(t, diagonal)``: a vector of n makes an (n+|k|)^2 matrix."""
    shape = _shape(t)
    if shape is None or len(shape) != 1:
        return 0
    try:
        side = shape[0] + abs(int(kwargs.get("diagonal", diagonal)))
    except (TypeError, ValueError):
        return 0
    return side * side


def tensordot_numel(a: Any, b: Any, dims: Any = 2, *args: Any, **kwargs: Any) -> int:
    """Elements of ``torch.tensordot(a, b, dims)``."""
    sa, sb = _shape(a), _shape(b)
    dims = kwargs.get("dims", dims)
    if sa is None or sb is None:
        return 0
    try:
        if isinstance(dims, int):
            kept_a, kept_b = sa[:len(sa) - dims], sb[dims:]
        else:
            da, db = ([d] if isinstance(d, int) else list(d) for d in dims)
            kept_a = [n for i, n in enumerate(sa) if i not in {d % len(sa) for d in da}]
            kept_b = [n for i, n in enumerate(sb) if i not in {d % len(sb) for d in db}]
    except (TypeError, ValueError, ZeroDivisionError):
        return 0
    return math.prod(kept_a) * math.prod(kept_b)


def einsum_numel(equation: Any, *operands: Any) -> int:
    """Elements of ``torch.einsum(equation, *operands)`` (its output's size)."""
    if len(operands) == 1 and isinstance(operands[0], (list, tuple)):
        operands = tuple(operands[0])
    if not isinstance(equation, str) or not all(isinstance(o, torch.Tensor) for o in operands):
        return 0
    inputs, arrow, output = equation.replace(" ", "").partition("->")
    terms = inputs.split(",")
    if len(terms) != len(operands):
        return 0
    sizes: dict[str, int] = {}
    ellipsis = 1
    for term, operand in zip(terms, operands, strict=True):
        before, dots, after = term.partition("...")
        shape = tuple(operand.shape)
        if dots:  # the letters before and after name the outer dims; the rest is "..."
            tail = len(shape) - len(after)
            ellipsis = max(ellipsis, math.prod(shape[len(before):tail]))
            named = list(zip(before, shape, strict=False)) + list(zip(after, shape[tail:],
                                                                      strict=False))
        else:
            named = list(zip(term, shape, strict=False))
        for letter, size in named:
            sizes[letter] = max(sizes.get(letter, 1), int(size))
    if not arrow:
        output = "".join(sorted(k for k in sizes if inputs.count(k) == 1))
    return ellipsis * math.prod(sizes.get(k, 1) for k in output.replace("...", ""))


def checked(fn: Callable, numel: Callable[..., int], name: str) -> Callable:
    """``fn`` that first refuses a result of more than the cap's elements."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        check_numel(numel(*args, **kwargs), name)
        return fn(*args, **kwargs)

    wrapper.__name__ = wrapper.__qualname__ = name.rpartition(".")[2]
    wrapper.__doc__ = fn.__doc__
    return wrapper


def _first_two(fn: Callable[[Any, Any], int]) -> Callable[..., int]:
    return lambda a=None, b=None, *args, **kwargs: fn(a, b)


TORCH_PRODUCTS: dict[str, Callable] = {
    "matmul": checked(torch.matmul, _first_two(matmul_numel), "torch.matmul"),
    "mm": checked(torch.mm, _first_two(matmul_numel), "torch.mm"),
    "bmm": checked(torch.bmm, _first_two(matmul_numel), "torch.bmm"),
    "inner": checked(torch.inner, _first_two(lambda a, b: inner_numel(a, b)), "torch.inner"),
    "diag": checked(torch.diag, diag_numel, "torch.diag"),
    "tensordot": checked(torch.tensordot, tensordot_numel, "torch.tensordot"),
    "einsum": checked(torch.einsum, einsum_numel, "torch.einsum"),
}
"""The torch functions above, size-checked, by name."""

TENSOR_PRODUCTS: dict[str, Callable] = {
    "matmul": checked(torch.Tensor.matmul, _first_two(matmul_numel), "Tensor.matmul"),
    "mm": checked(torch.Tensor.mm, _first_two(matmul_numel), "Tensor.mm"),
    "diag": checked(torch.Tensor.diag, diag_numel, "Tensor.diag"),
}
"""The tensor methods above, size-checked, by name (called with the tensor first)."""

guarded_matmul = checked(lambda a, b: a @ b, _first_two(matmul_numel), "the @ operator")
"""What ``a @ b`` in reward code becomes."""

"""Random ops in reward code, drawn from the program's own seeded stream.

LLM-written rewards use random ops for exploration bonuses and noise (``torch.rand``,
``torch.randn_like``, ``x.uniform_()``). Drawing them from torch's global generator would make
a candidate's training depend on how often its reward is called and would shift the trainer's
own stream (network initialisation, minibatch order, action noise). So every random op of the
sandbox draws from a :class:`RandomSource`: one ``torch.Generator`` per device, owned by one
:class:`~rf_gym.reward.sandbox.RewardProgram` and seeded from the training seed
(:meth:`RewardProgram.reseed`). ``torch.manual_seed(s)`` in reward code reseeds that source,
nothing else. Sizes are capped like every other creation op.
"""

from __future__ import annotations

import contextvars
import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import torch

from rf_gym.reward.limits import check_numel, dims_of, prod


class RandomSource:
    """The random stream of one reward program: a generator per device, from one seed."""

    __slots__ = ("initial_seed", "_generators")

    def __init__(self, seed: int = 0) -> None:
        self.initial_seed = 0
        self._generators: dict[torch.device, torch.Generator] = {}
        self.seed(seed)

    def seed(self, seed: int) -> None:
        """Restarts the stream from ``seed``."""
        self.initial_seed = int(seed) % 2**63
        self._generators.clear()

    def generator(self, device: Any = None) -> torch.Generator:
        """The generator for ``device`` (the CPU by default), created on first use."""
        device = torch.device("cpu" if device is None else device)
        generator = self._generators.get(device)
        if generator is None:
            generator = torch.Generator(device=device)
            generator.manual_seed(self.initial_seed)
            self._generators[device] = generator
        return generator


_DEFAULT = RandomSource()  # for code run outside a program call (never torch's global one)
_CURRENT: contextvars.ContextVar[RandomSource] = contextvars.ContextVar("reward_random")


@contextmanager
def drawing_from(source: RandomSource) -> Iterator[None]:
    """Makes the sandbox's random ops draw from ``source`` inside the block."""
    token = _CURRENT.set(source)
    try:
        yield
    finally:
        _CURRENT.reset(token)


def _source() -> RandomSource:
    return _CURRENT.get(_DEFAULT)


def _generator(device: Any) -> torch.Generator:
    return _source().generator(device)


def _device_of(kwargs: dict, *tensors: Any) -> Any:
    if kwargs.get("device") is not None:
        return kwargs["device"]
    for t in tensors:
        if isinstance(t, torch.Tensor):
            return t.device
    return None


def _sized(fn: Callable, name: str) -> Callable:
    """``rand(*size)``-style ops."""

    @functools.wraps(fn)
    def wrapper(*size: Any, **kwargs: Any) -> torch.Tensor:
        kwargs.pop("generator", None)
        check_numel(prod(dims_of(size, kwargs)), f"torch.{name}")
        return fn(*size, generator=_generator(_device_of(kwargs)), **kwargs)

    return wrapper


def _like(fn: Callable, name: str) -> Callable:
    """``rand_like(t)``-style ops, drawn like ``rand(t.shape)``."""

    def like(t: torch.Tensor, **kwargs: Any) -> torch.Tensor:
        kwargs.pop("generator", None)
        kwargs.pop("memory_format", None)
        kwargs.setdefault("dtype", t.dtype)
        kwargs.setdefault("device", t.device)
        return fn(t.shape, generator=_generator(kwargs["device"]), **kwargs)

    like.__name__ = like.__qualname__ = name
    return like


def randint(*args: Any, **kwargs: Any) -> torch.Tensor:
    """``torch.randint([low,] high, size)``."""
    kwargs.pop("generator", None)
    size = kwargs.get("size", args[-1] if args else ())
    check_numel(prod(dims_of((size,), {})), "torch.randint")
    return torch.randint(*args, generator=_generator(_device_of(kwargs)), **kwargs)


def randint_like(t: torch.Tensor, *bounds: Any, **kwargs: Any) -> torch.Tensor:
    """``torch.randint_like(t, [low,] high)``."""
    kwargs.pop("generator", None)
    kwargs.setdefault("dtype", t.dtype)
    kwargs.setdefault("device", t.device)
    low, high = (0, bounds[0]) if len(bounds) == 1 else bounds
    return torch.randint(low, high, t.shape, generator=_generator(kwargs["device"]), **kwargs)


def normal(*args: Any, **kwargs: Any) -> torch.Tensor:
    """``torch.normal(mean, std[, size])``."""
    kwargs.pop("generator", None)
    size = kwargs.get("size", args[2] if len(args) > 2 else None)
    if size is not None:
        check_numel(prod(dims_of((size,), {})), "torch.normal")
    return torch.normal(*args, generator=_generator(_device_of(kwargs, *args)), **kwargs)


def _on_input(fn: Callable, name: str) -> Callable:
    """``bernoulli(t)``-style ops, whose result has the size of their input."""

    @functools.wraps(fn)
    def wrapper(t: torch.Tensor, *args: Any, **kwargs: Any) -> torch.Tensor:
        kwargs.pop("generator", None)
        return fn(t, *args, generator=_generator(_device_of(kwargs, t)), **kwargs)

    return wrapper


def multinomial(t: torch.Tensor, num_samples: int, *args: Any, **kwargs: Any) -> torch.Tensor:
    """``torch.multinomial(probs, num_samples, replacement=False)``."""
    kwargs.pop("generator", None)
    rows = t.shape[0] if t.ndim > 1 else 1
    check_numel(rows * prod((num_samples,)), "torch.multinomial")
    return torch.multinomial(t, num_samples, *args, generator=_generator(t.device), **kwargs)


def randperm(n: int, **kwargs: Any) -> torch.Tensor:
    """``torch.randperm(n)``."""
    kwargs.pop("generator", None)
    check_numel(prod((n,)), "torch.randperm")
    return torch.randperm(n, generator=_generator(_device_of(kwargs)), **kwargs)


def manual_seed(seed: int) -> None:
    """``torch.manual_seed(s)`` in reward code: reseeds the program's own stream."""
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise TypeError(f"manual_seed takes an int, got {type(seed).__name__}")
    _source().seed(seed)


def initial_seed() -> int:
    """The seed the program's stream started from."""
    return _source().initial_seed


def _in_place(name: str) -> Callable:
    def method(t: torch.Tensor, *args: Any, **kwargs: Any) -> torch.Tensor:
        kwargs.pop("generator", None)
        return getattr(t, name)(*args, generator=_generator(t.device), **kwargs)

    method.__name__ = method.__qualname__ = name
    return method


TORCH_RANDOM: dict[str, Callable] = {
    "rand": _sized(torch.rand, "rand"),
    "randn": _sized(torch.randn, "randn"),
    "rand_like": _like(torch.rand, "rand_like"),
    "randn_like": _like(torch.randn, "randn_like"),
    "randint": randint,
    "randint_like": randint_like,
    "normal": normal,
    "bernoulli": _on_input(torch.bernoulli, "bernoulli"),
    "poisson": _on_input(torch.poisson, "poisson"),
    "multinomial": multinomial,
    "randperm": randperm,
    "manual_seed": manual_seed,
    "initial_seed": initial_seed,
}
"""The random members of the sandbox's ``torch``."""

TENSOR_RANDOM: dict[str, Callable] = {
    name: _in_place(name)
    for name in ("uniform_", "normal_", "bernoulli_", "random_", "exponential_",
                 "geometric_", "cauchy_", "log_normal_")
}
"""Tensor methods that fill a tensor with random numbers (the size is the tensor's)."""

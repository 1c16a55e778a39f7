"""Checking and coercing what ``compute_reward`` returns (run at every call, so kept cheap).

The contract: ``(reward, components)`` where ``reward`` is a float tensor ``[B]`` and
``components`` a dict of str to float tensors ``[B]``. Accepted and coerced: bool/int/float
tensors of any float dtype (cast to float32), ``[B, 1]`` (squeezed), and, for components only,
Python numbers and 0-d tensors (broadcast to ``[B]``). Everything else is an error of kind
``dtype`` (not a tensor, wrong container), ``shape`` or ``nonfinite`` (NaN or inf).
"""

from __future__ import annotations

from typing import Any

import torch

from rf_gym.reward.errors import RewardCodeError

_NUMERIC = (torch.bool, torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64)


def _describe(value: Any) -> str:
    if isinstance(value, torch.Tensor):
        return f"a {str(value.dtype).removeprefix('torch.')} tensor of shape {list(value.shape)}"
    return f"a {type(value).__name__}"


def _float32(value: torch.Tensor, what: str) -> torch.Tensor:
    if value.dtype is torch.float32:
        return value
    if value.is_floating_point() or value.dtype in _NUMERIC:
        return value.float()
    raise RewardCodeError("dtype", f"{what} must be a real-valued tensor, got {_describe(value)}")


def _batch_vector(value: torch.Tensor, batch: int, what: str) -> torch.Tensor:
    shape = value.shape
    if shape == (batch,):
        return value
    if shape == (batch, 1):
        return value.reshape(batch)
    raise RewardCodeError(
        "shape",
        f"{what} has shape {list(shape)}, expected [{batch}] (one value per environment)",
    )


def coerce_reward(value: Any, batch: int) -> torch.Tensor:
    """The reward as a float32 tensor ``[batch]`` (``[batch, 1]`` is squeezed)."""
    if not isinstance(value, torch.Tensor):
        raise RewardCodeError(
            "dtype", f"reward must be a tensor of shape [{batch}], got {_describe(value)}"
        )
    value = _batch_vector(_float32(value, "reward"), batch, "reward")
    return value.detach() if value.requires_grad else value


MAX_COMPONENTS = 32
"""Most components one call may return (they become curves and lines of the feedback)."""
MAX_NAME_CHARS = 128
"""Longest component name."""


def check_name(name: Any) -> None:
    """Refuses a component name that is no short, printable, one-line string."""
    if not isinstance(name, str):
        raise RewardCodeError("dtype", f"component names must be strings, got {_describe(name)}")
    if not name or len(name) > MAX_NAME_CHARS or not name.isprintable():
        shown = repr(name[:40]) + ("..." if len(name) > 40 else "")
        raise RewardCodeError(
            "components", f"component name {shown} ({len(name):,} characters) is not allowed: "
            f"names are 1 to {MAX_NAME_CHARS} printable characters on one line")


def coerce_component(name: Any, value: Any, batch: int, device: torch.device) -> torch.Tensor:
    """One component as a float32 tensor ``[batch]``; numbers and 0-d tensors broadcast."""
    check_name(name)
    what = f"component '{name}'"
    if isinstance(value, (bool, int, float)):
        return torch.full((batch,), float(value), device=device)
    if not isinstance(value, torch.Tensor):
        raise RewardCodeError(
            "dtype", f"{what} must be a tensor of shape [{batch}], got {_describe(value)}"
        )
    value = _float32(value, what)
    if value.ndim == 0:
        value = value.reshape(1).repeat(batch)
    value = _batch_vector(value, batch, what)
    return value.detach() if value.requires_grad else value


def coerce_outputs(out: Any, batch: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Checks and coerces ``compute_reward``'s return value.

    Args:
        out: What the candidate returned.
        batch: The batch size B (rows of the action).

    Returns:
        ``(reward, components)``: float32 ``[B]`` and a dict of float32 ``[B]``.

    Raises:
        RewardCodeError: kind ``dtype``, ``shape``, ``nonfinite`` or ``components`` (more
            than :data:`MAX_COMPONENTS`, or a name that is not 1 to :data:`MAX_NAME_CHARS`
            printable characters).
    """
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise RewardCodeError(
            "dtype",
            f"compute_reward must return a tuple (reward, components), got {_describe(out)}"
            + (f" of length {len(out)}" if isinstance(out, (tuple, list)) else ""),
        )
    reward = coerce_reward(out[0], batch)
    if not isinstance(out[1], dict):
        raise RewardCodeError(
            "dtype", f"components must be a dict of name -> tensor [B], got {_describe(out[1])}"
        )
    if len(out[1]) > MAX_COMPONENTS:
        raise RewardCodeError("components", f"compute_reward returned {len(out[1]):,} "
                              f"components; at most {MAX_COMPONENTS} are allowed")
    components = {
        name: coerce_component(name, value, batch, reward.device) for name, value in out[1].items()
    }
    check_finite(reward, components)
    return reward, components


def check_finite(reward: torch.Tensor, components: dict[str, torch.Tensor]) -> None:
    """Raises a ``nonfinite`` RewardCodeError naming the first output with NaN or inf."""
    if bool(torch.isfinite(torch.stack([reward, *components.values()])).all()):
        return
    named = [("reward", reward)] + [(f"component '{k}'", v) for k, v in components.items()]
    for what, value in named:
        bad = int((~torch.isfinite(value)).sum())
        if bad:
            raise RewardCodeError(
                "nonfinite", f"{what} contains NaN or inf ({bad} of {value.numel()} values)"
            )

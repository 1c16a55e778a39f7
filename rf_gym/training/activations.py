"""The hidden activations of the actor and the critic.

``tanh`` is :class:`Tanh`, computed as ``2 * sigmoid(2 x) - 1`` with its backward written out
(``g * (1 - y**2)`` from the saved output). The result is tanh's within float32 rounding
(the largest difference is below 4e-7 in values and gradients, ``tests/test_trainer.py``), but
the CPU build of torch 2.13 runs ``torch.tanh`` and its backward as scalar loops and
``torch.sigmoid`` vectorized: on a 1,024 x 64 minibatch the pair costs 107 µs against
``nn.Tanh``'s 239 µs, and the four tanh layers of an actor-critic step were a third of the
update's time (``benchmarks/candidate_parts.py``).
"""

from __future__ import annotations

import torch
from torch import nn


class _Tanh(torch.autograd.Function):
    generate_vmap_rule = True  # TorchRL's value estimators call the critic under vmap

    @staticmethod
    def forward(x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(x * 2.0).mul_(2.0).sub_(1.0)

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        ctx.save_for_backward(output)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.addcmul(grad, grad, y * y, value=-1.0)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """tanh through the vectorized sigmoid, with its own backward."""
    return _Tanh.apply(x)


class Tanh(nn.Module):
    """:func:`tanh` as a layer, in place of ``nn.Tanh``."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _Tanh.apply(x)


ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": Tanh, "relu": nn.ReLU, "elu": nn.ELU}
"""The ``PPOConfig.activation`` names and their layers."""

BATCH_INVARIANT: dict[type[nn.Module], type[nn.Module]] = {Tanh: nn.Tanh}
"""The layer a policy acting outside training uses instead (``policy_io.Policy``): torch's
vectorized sigmoid rounds a row by 1 ulp differently in a batch than alone, and a deployed
policy must act on a row the same alone or batched."""

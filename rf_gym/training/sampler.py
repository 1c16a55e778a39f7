"""Drawing exploration actions for collection, straight from the actor's weights.

:class:`GaussianSampler` draws what calling TorchRL's :class:`ProbabilisticActor` with random
exploration draws (its ``torch.normal(loc, scale)`` noise is ``loc + scale * randn`` bit for
bit, from the same torch generator) and the :class:`IndependentNormal` log-probability, at a
fraction of the cost: the TensorDict, module and distribution plumbing around a small MLP
costs more than the network (``benchmarks/inner_loop.py``'s ``sampler_us`` measures both).
So on the CPU the network runs in numpy and only the noise is torch's; on another device it
runs as torch ops where the parameters live. It reads the actor's parameters in place, so it
follows every update; ``ClipPPOLoss`` still computes the new log-probabilities through the
actor. Networks of another shape than :func:`~rf_gym.training.ppo.make_actor_critic`'s are
called as modules.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from tensordict.nn import AddStateIndependentNormalScale
from torch import nn
from torch.distributions import Normal

from rf_gym.training import activations

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
TORCH_ACTIVATIONS = {activations.Tanh: activations.tanh, nn.Tanh: torch.tanh,
                     nn.ReLU: torch.relu, nn.ELU: nn.functional.elu}
NUMPY_ACTIVATIONS = {
    activations.Tanh: lambda x: np.tanh(x, out=x),
    nn.Tanh: lambda x: np.tanh(x, out=x),
    nn.ReLU: lambda x: np.maximum(x, 0.0, out=x),
    nn.ELU: lambda x: np.where(x > 0, x, np.expm1(x)),  # nn.ELU's alpha of 1
}


class GaussianSampler:
    """``(action, log_prob)`` of the actor's exploration for a batch of observations.

    With several actors (the members of a k-seed training), the batch is their blocks one
    after another, ``len(obs) // k`` rows each, and block ``i`` is drawn by actor ``i`` with
    noise from generator ``i``: exactly what a sampler over that actor alone draws from that
    generator. Each block is its own matrix product on live views of its actor's parameters;
    stacking the members' weights into one batched product would need a copy after every
    update and saves a few microseconds a step (``benchmarks/seeds.py``'s ``stacking``).

    Args:
        actor: A :func:`~rf_gym.training.ppo.make_actor_critic` actor, or a list of them.
        numpy: Run the networks in numpy (default: when the actors' parameters are on the
            CPU).
        generators: One torch generator per actor for the noise; None: torch's global one
            (one actor only).
    """

    def __init__(self, actor, numpy: bool | None = None,
                 generators: Sequence[torch.Generator] | None = None) -> None:
        actors = list(actor) if isinstance(actor, (list, tuple)) else [actor]
        if generators is None and len(actors) > 1:
            raise ValueError("GaussianSampler over several actors needs one generator each")
        if generators is not None and len(generators) != len(actors):
            raise ValueError(f"GaussianSampler got {len(actors)} actors and "
                             f"{len(generators)} generators; it needs one generator each")
        self.members = [_ActorPath(a, numpy) for a in actors]
        self.generators = list(generators) if generators is not None else [None]
        self.numpy = all(m.numpy for m in self.members)
        self.layers = self.members[0].layers

    def __call__(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        drawn = [m.sample(block, g) for m, g, block in
                 zip(self.members, self.generators, blocks(obs, len(self.members)), strict=True)]
        if len(drawn) == 1:
            return drawn[0]
        return torch.cat([a for a, _ in drawn]), torch.cat([p for _, p in drawn])


def blocks(rows: torch.Tensor, k: int) -> list[torch.Tensor]:
    """``rows`` cut into k equal blocks, each a fresh tensor: small matrix products on CPU
    round differently on a view that starts mid-allocation (measured: ``F.linear`` of a
    2-row view at an odd row offset), so every seed's networks read inputs laid out alike
    whatever k is."""
    n = rows.shape[0] // k
    return [rows[i * n:(i + 1) * n].clone() for i in range(k)]


class _ActorPath:
    """One actor's fast path: its network as numpy or torch ops, or the module itself."""

    def __init__(self, actor, numpy: bool | None) -> None:
        self.actor = actor
        self.net = actor[0].module  # obs -> (loc, scale)
        self.layers = _plain_layers(self.net)
        on_cpu = all(p.device.type == "cpu" for p in self.net.parameters())
        self.numpy = self.layers is not None and (on_cpu if numpy is None else numpy)
        if self.numpy and not on_cpu:
            raise ValueError("GaussianSampler(numpy=True) needs the actor's parameters on "
                             "the CPU")
        self._kept: tuple | None = None
        kind = self.layers[1] if self.layers is not None else None
        self._act = (NUMPY_ACTIVATIONS if self.numpy else TORCH_ACTIVATIONS).get(kind, _identity)
        if self.numpy:  # live views: an in-place optimizer step shows through them
            linears, _, head = self.layers
            self._arrays = [(m.weight.detach().numpy().T, m.bias.detach().numpy())
                            for m in linears]
            self._log_scale = head.state_independent_scale.detach().numpy()

    def sample(self, obs: torch.Tensor, gen: torch.Generator | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        if self.layers is None:
            loc, scale = self.net(obs)
            action = torch.normal(loc, scale, generator=gen)
            return action, Normal(loc, scale, validate_args=False).log_prob(action).sum(-1)
        return self._numpy(obs, gen) if self.numpy else self._torch(obs, gen)

    def loc(self, obs: torch.Tensor) -> torch.Tensor:
        if self.layers is None:
            return self.net(obs)[0]
        if self.numpy:
            return torch.from_numpy(self._numpy_loc(obs))
        return self._torch_loc(obs)

    def _numpy_loc(self, obs: torch.Tensor) -> np.ndarray:
        x = obs.detach().numpy()
        for weight, bias in self._arrays[:-1]:
            x = self._act(x @ weight + bias)
        weight, bias = self._arrays[-1]
        return x @ weight + bias

    def _numpy(self, obs: torch.Tensor, gen: torch.Generator | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self._numpy_loc(obs)
        scale, constant = self._numpy_scale()
        noise = torch.randn(loc.shape, generator=gen).numpy()  # the training seed decides
        action = loc + scale * noise
        # the Gaussian log-density: -|noise|^2 / 2 - sum(log scale) - A log(2 pi) / 2
        log_prob = np.einsum("ij,ij->i", noise, noise) * np.float32(-0.5) - constant
        return torch.from_numpy(action), torch.from_numpy(log_prob)

    def _numpy_scale(self) -> tuple[np.ndarray, np.float32]:
        """The ``[A]`` scale every row shares and the log-density's constant, recomputed only
        when the log-scale parameter's values changed (fused Adam updates it in place)."""
        if self._kept is None or not np.array_equal(self._kept[0], self._log_scale):
            lower = np.float32(self.layers[2].scale_lb)
            scale = np.maximum(np.exp(self._log_scale), lower)
            constant = np.float32(np.log(scale).sum() + HALF_LOG_2PI * scale.size)
            self._kept = (self._log_scale.copy(), scale, constant)
        return self._kept[1], self._kept[2]

    def _torch_loc(self, obs: torch.Tensor) -> torch.Tensor:
        linears = self.layers[0]
        x = obs
        for layer in linears[:-1]:
            x = self._act(torch.addmm(layer.bias, x, layer.weight.t()))
        return torch.addmm(linears[-1].bias, x, linears[-1].weight.t())

    def _torch(self, obs: torch.Tensor, gen: torch.Generator | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        head = self.layers[2]
        loc = self._torch_loc(obs)
        param = head.state_independent_scale
        if self._kept is None or not torch.equal(self._kept[0], param):
            scale = param.exp().clamp_min(head.scale_lb)
            self._kept = (param.detach().clone(), scale,
                          scale.log().sum() + HALF_LOG_2PI * scale.numel())
        scale, constant = self._kept[1], self._kept[2]
        action = torch.normal(loc, scale.expand_as(loc), generator=gen)
        z = (action - loc) / scale
        return action, z.square_().sum(-1).mul_(-0.5).sub_(constant)


def _identity(x):
    return x


def _plain_layers(net: nn.Module):
    """``(linears, activation type or None, scale head)`` of a
    :func:`~rf_gym.training.ppo.make_actor_critic` body, else None."""
    if not (isinstance(net, nn.Sequential) and len(net) == 2
            and isinstance(net[1], AddStateIndependentNormalScale)
            and net[1].scale_mapping == "exp" and isinstance(net[0], nn.Sequential)):
        return None
    mlp = list(net[0])
    linears, acts = mlp[0::2], mlp[1::2]
    kinds = {type(a) for a in acts}
    if (not all(type(m) is nn.Linear for m in linears) or len(kinds) > 1
            or len(acts) != len(linears) - 1 or not kinds <= set(TORCH_ACTIVATIONS)):
        return None
    return linears, kinds.pop() if kinds else None, net[1]

"""One ClipPPOLoss minibatch step of 4 members: 4 losses one after another against one loss
over a batched-linear ensemble (``torch.baddbmm``), and whether the stacked products give
the one-member floats (``benchmarks/seeds.py``'s ``stacking``)."""

from __future__ import annotations

import functools
import itertools
import time

import torch
from torch import nn


class StackedLinear(nn.Module):
    """k linear layers of the same shape as one: a ``torch.baddbmm`` over inputs ``[k, rows,
    n_in]``."""

    def __init__(self, k: int, n_in: int, n_out: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(k, n_in, n_out) / n_in ** 0.5)
        self.bias = nn.Parameter(torch.zeros(k, 1, n_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


def stacked_mlp(k: int, sizes: tuple[int, ...], activation: type[nn.Module] = nn.Tanh
                ) -> nn.Sequential:
    """k MLPs of layer widths ``sizes`` (input first) as one batched-linear ensemble."""
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        if i:
            layers.append(activation())
        layers.append(StackedLinear(k, n_in, n_out))
    return nn.Sequential(*layers)


def stacking(steps: int) -> dict:
    """ms per minibatch step of 4 members: 4 ClipPPOLoss steps against one stacked step."""
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator
    from torchrl.objectives import ClipPPOLoss

    from rf_gym.training.ppo import PPOConfig, make_actor_critic, make_loss
    torch.set_num_threads(1)

    class Scale(nn.Module):
        def __init__(self, k, a):
            super().__init__()
            self.log_scale = nn.Parameter(torch.zeros(k, 1, a))

        def forward(self, loc):
            return loc, self.log_scale.exp().expand_as(loc)

    def mlp(k, i, o):
        return stacked_mlp(k, (i, 64, 64, o))

    def batch(shape, od, ad):
        return TensorDict({"observation": torch.randn(*shape, od),
                           "action": torch.rand(*shape, ad) * 2 - 1,
                           "action_log_prob": torch.randn(shape),
                           "advantage": torch.randn(*shape, 1),
                           "value_target": torch.randn(*shape, 1)}, batch_size=shape)

    def timed(fn) -> float:
        for _ in range(10):
            fn()
        tick = time.perf_counter()
        for _ in range(steps):
            fn()
        return (time.perf_counter() - tick) / steps * 1e3

    out = {}
    cfg = PPOConfig(clip_epsilon=0.2, gamma=0.99, init_log_std=0.0)
    for od, ad, name in ((5, 1, "cartpole-swingup"), (17, 6, "cheetah-run")):
        nets = [make_actor_critic(od, ad, cfg, torch.device("cpu")) for _ in range(4)]
        losses = [make_loss(a, c, cfg) for a, c in nets]
        optims = [torch.optim.Adam(list(lo.parameters()), lr=1e-3, fused=True)
                  for lo in losses]
        data = [batch((1024,), od, ad) for _ in range(4)]


        body = nn.Sequential(mlp(4, od, ad), Scale(4, ad))
        actor = ProbabilisticActor(TensorDictModule(body, ["observation"], ["loc", "scale"]),
                                   in_keys=["loc", "scale"], distribution_class=IndependentNormal,
                                   return_log_prob=True)
        loss = ClipPPOLoss(actor, ValueOperator(mlp(4, od, 1), in_keys=["observation"]),
                           clip_epsilon=0.2, entropy_bonus=False, critic_coeff=0.5,
                           normalize_advantage=True, normalize_advantage_exclude_dims=(0,),
                           reduction="none", functional=False)
        loss.set_keys(sample_log_prob="action_log_prob")
        optim = torch.optim.Adam(list(loss.parameters()), lr=1e-3, fused=True)
        stacked_data = batch((4, 1024), od, ad)

        out[name] = {
            "separate_ms": round(timed(functools.partial(_separate, losses, optims, data)), 2),
            "batched_linear_ms": round(timed(functools.partial(_stacked, loss, optim,
                                                               stacked_data)), 2)}
    out["same_floats"] = _same_floats()
    return out


def _same_floats() -> dict[str, dict[str, bool]]:
    """Per layer shape of the default networks: does member 0 of ``torch.baddbmm`` over 4
    members give the floats of ``torch.addmm`` on its own, and of ``baddbmm`` over 1?"""
    import torch
    gen = torch.Generator().manual_seed(0)
    out = {}
    for rows, n_in, n_out in ((1024, 5, 64), (1024, 64, 64), (1024, 64, 1), (1024, 64, 6)):
        x, w = torch.randn(4, rows, n_in, generator=gen), torch.randn(4, n_in, n_out,
                                                                       generator=gen)
        b = torch.randn(4, 1, n_out, generator=gen)
        stacked = torch.baddbmm(b, x, w)[0]
        out[f"{rows}x{n_in} by {n_in}x{n_out}"] = {
            "as_addmm": bool(torch.equal(stacked, torch.addmm(b[0, 0], x[0], w[0]))),
            "as_one_member": bool(torch.equal(stacked, torch.baddbmm(b[:1], x[:1], w[:1])[0]))}
    return out


def _separate(losses, optims, data) -> None:
    from torch import nn
    for lo, op, td in zip(losses, optims, data, strict=True):
        out = lo(td)
        (out["loss_objective"] + out["loss_critic"]).backward()
        nn.utils.clip_grad_norm_(list(lo.parameters()), 0.5)
        op.step()
        op.zero_grad(set_to_none=True)


def _stacked(loss, optim, data) -> None:
    import torch
    out = loss(data)
    k = data.shape[0]
    total = out["loss_objective"].reshape(k, -1).mean(1).sum() + \
        out["loss_critic"].reshape(k, -1).mean(1).sum()
    total.backward()
    params = [p for p in loss.parameters() if p.grad is not None]
    norms = torch.stack([p.grad.reshape(k, -1).norm(dim=1) for p in params]).norm(dim=0)
    scale = (0.5 / (norms + 1e-6)).clamp(max=1.0)  # each member clipped on its own norm
    for p in params:
        p.grad.mul_(scale.view(k, *([1] * (p.grad.dim() - 1))))
    optim.step()
    optim.zero_grad(set_to_none=True)

"""The least a k-seed job could cost on this machine: the work that grows with k by its nature.

Whatever the implementation, a job that trains k seeds for F frames each, with the task's
copies, networks and minibatches, has to

- step k times the copies of the simulator for the training's steps, and the evaluation's
  k times ``eval_episodes`` copies for one episode, and
- compute k members' gradients (actor and critic forward, backward and an Adam step) for
  every minibatch of every epoch of every batch.

``floor`` times just that, with nothing else around it: the simulator stepped with random
actions (no policy, no reward, no normalizer, no tensors), and plain torch MLPs of the
configuration's sizes under a squared loss, the k members one after another or as one
batched-linear ensemble (``torch.baddbmm``), whichever is faster; each part is timed in
rounds and counted at its fastest round's rate, so load on the machine cannot raise the
floor. A real k-seed job adds the
policy's forward passes, the reward, GAE, normalization and Python around each step, so it
cannot be faster than the floor on the same machine and threads (``benchmarks/seeds.py``'s
wall part sets the floor beside the measured jobs).
"""

from __future__ import annotations

import math
import time

import numpy as np


def floor(task_name: str, k: int, frames: int | None = None, repeats: int = 30,
          rounds: int = 5, physics_steps: int | None = None) -> dict:
    """Seconds of the physics and of the gradients a ``k``-seed job of ``task_name`` must
    spend at ``frames`` a seed (the task's default if None), on one thread; with
    ``physics_steps``, the training's physics is timed on at most that many steps and
    counted at their fastest round's rate for all of them."""
    import torch

    import envs
    from rf_gym.training.plan import fit_config
    from rf_gym.training.ppo import PPOConfig

    torch.set_num_threads(1)
    spec = envs.make_task(task_name)
    frames = spec.frames(frames)
    cfg = fit_config(PPOConfig().for_task(spec.ppo_defaults), frames)
    batches = math.ceil(frames / cfg.frames_per_batch)
    steps = batches * (cfg.frames_per_batch // cfg.num_envs)
    timed = steps if physics_steps is None else min(steps, physics_steps)
    physics = _physics(spec, k * cfg.num_envs, timed, cfg.physics_threads) * steps / timed
    physics += _physics(spec, k * cfg.eval_episodes, spec.episode_length, cfg.physics_threads)
    minibatches = batches * cfg.epochs * (cfg.frames_per_batch // cfg.minibatch_size)
    step_s = min(_gradient_step(spec, cfg, k, stacked, repeats, rounds)
                 for stacked in (False, True))
    return {"physics_s": round(physics, 2), "gradients_s": round(minibatches * step_s, 2),
            "floor_s": round(physics + minibatches * step_s, 2),
            "minibatch_steps": minibatches, "gradient_step_ms": round(step_s * 1e3, 3)}


def _physics(spec, copies: int, steps: int, threads: int, rounds: int = 5) -> float:
    """Seconds of ``steps`` simulator steps of ``copies`` copies: the steps run in ``rounds``
    rounds, and the fastest round's time a step counts for all of them (a floor, as below)."""
    import envs

    sim = envs.make_simulator(spec, copies, threads=threads)
    rng = np.random.default_rng(0)
    sim.reset(np.arange(copies), list(range(copies)))
    next_seed, per_step = copies, float("inf")
    chunk = math.ceil(steps / rounds)
    for start in range(0, steps, chunk):
        n = min(chunk, steps - start)
        tick = time.perf_counter()
        for _ in range(n):
            out = sim.step(rng.uniform(-1.0, 1.0, (copies, spec.action_dim)))
            done = np.flatnonzero(out.done)
            if len(done):
                sim.reset(done, list(range(next_seed, next_seed + len(done))))
                next_seed += len(done)
        per_step = min(per_step, (time.perf_counter() - tick) / n)
    sim.close()
    return per_step * steps


def _gradient_step(spec, cfg, k: int, stacked: bool, repeats: int, rounds: int) -> float:
    """Seconds of one minibatch's gradients for k actor-critic pairs of plain MLPs: the mean
    over ``repeats`` steps of the fastest of ``rounds`` rounds (a floor, so the least that
    other work on the machine left it)."""
    import torch
    from stacking import stacked_mlp  # benchmarks/stacking.py: the batched-linear ensemble

    from rf_gym.training.ppo import ACTIVATIONS, mlp

    gen = torch.Generator().manual_seed(0)
    widths = (spec.observation_dim, *cfg.hidden_sizes)
    rows = cfg.minibatch_size
    if stacked:
        act = ACTIVATIONS[cfg.activation]
        nets = [(stacked_mlp(k, (*widths, spec.action_dim), act),
                 stacked_mlp(k, (*widths, 1), act))]
        shape: tuple[int, ...] = (k, rows)
    else:
        nets = [(mlp(spec.observation_dim, spec.action_dim, cfg, 0.01),
                 mlp(spec.observation_dim, 1, cfg, 1.0)) for _ in range(k)]
        shape = (rows,)
    optims = [torch.optim.Adam([*a.parameters(), *c.parameters()], lr=cfg.lr, fused=True)
              for a, c in nets]
    x = torch.randn(*shape, spec.observation_dim, generator=gen)
    target_a = torch.randn(*shape, spec.action_dim, generator=gen)
    target_v = torch.randn(*shape, 1, generator=gen)

    def step() -> None:
        for (actor, critic), optim in zip(nets, optims, strict=True):
            loss = ((actor(x) - target_a) ** 2).mean() + ((critic(x) - target_v) ** 2).mean()
            loss.backward()
            optim.step()
            optim.zero_grad(set_to_none=True)

    for _ in range(5):
        step()
    best = float("inf")
    for _ in range(rounds):
        tick = time.perf_counter()
        for _ in range(repeats):
            step()
        best = min(best, (time.perf_counter() - tick) / repeats)
    return best

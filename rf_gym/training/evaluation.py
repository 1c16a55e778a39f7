"""Scoring a trained policy by the task's own score: deterministic episodes, in one batch for
every seed of a training, and the random policy's score on the same initial states."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from envs import TaskSpec
from rf_gym.training.normalize import ObservationNormalizer
from rf_gym.training.ppo import PPOConfig
from rf_gym.training.rollout import Rollout
from rf_gym.training.sampler import blocks

EVAL_SEED_OFFSET = 1_000_003
"""A training with seed s is evaluated on episodes seeded from s + this."""


def evaluate(spec: TaskSpec, actor, cfg: PPOConfig, seed: int,
             device: torch.device | str = "cpu",
             normalizer: ObservationNormalizer | None = None) -> list[float]:
    """Task score of ``cfg.eval_episodes`` deterministic episodes, run as one batch.

    The deterministic action of the Gaussian policy is its mean, so the actor's location
    module (``actor[0]``, which outputs ``loc``) is run without building the distribution.
    """
    return _evaluate(spec, [actor], [seed], [normalizer], cfg, device)[0]


def evaluate_members(spec: TaskSpec, members: Sequence, normalizers: Sequence,
                     cfg: PPOConfig, device: torch.device | str = "cpu") -> list[list[float]]:
    """:func:`evaluate` for every seed of a training in one batch: each seed's actor on its
    own block of episodes, seeded from its seed + :data:`EVAL_SEED_OFFSET`."""
    return _evaluate(spec, [m.actor for m in members],
                     [m.seed + EVAL_SEED_OFFSET for m in members], normalizers, cfg, device)


def _evaluate(spec: TaskSpec, actors: Sequence, seeds: Sequence[int], normalizers: Sequence,
              cfg: PPOConfig, device: torch.device | str) -> list[list[float]]:
    frozen = [None if n is None else n.frozen_copy() for n in normalizers]
    n = cfg.eval_episodes
    rollout = Rollout(spec, n, None, seed=list(seeds), device=device, backend=cfg.backend,
                      threads=cfg.physics_threads, normalizer=frozen)
    dev = torch.device(device)

    def mean_action(obs: torch.Tensor) -> torch.Tensor:
        return torch.cat([actor[0](TensorDict({"observation": block}, batch_size=[n],
                                              device=dev))["loc"]
                          for actor, block in zip(actors, blocks(obs, len(actors)),
                                                  strict=True)])

    try:
        scores = rollout.first_episode_scores(mean_action, action_key=None)
    finally:
        rollout.close()
    return [scores[i * n:(i + 1) * n] for i in range(len(actors))]


def random_policy_scores(spec: TaskSpec, seeds: list[int], cfg: PPOConfig | None = None
                         ) -> list[float]:
    """Per seed, the mean score of uniformly random actions over the evaluation episodes a
    policy trained with that seed is scored on (the same initial states)."""
    cfg = cfg or PPOConfig()
    out = []
    for seed in seeds:
        gen = torch.Generator().manual_seed(seed)

        def act(td: TensorDictBase, gen: torch.Generator = gen) -> TensorDictBase:
            shape = (td.batch_size[0], spec.action_dim)
            return td.set("action", torch.rand(shape, generator=gen) * 2 - 1)

        rollout = Rollout(spec, cfg.eval_episodes, None, seed=seed + EVAL_SEED_OFFSET,
                          backend=cfg.backend, threads=cfg.physics_threads)
        try:
            out.append(float(np.mean(rollout.first_episode_scores(act))))
        finally:
            rollout.close()
    return out

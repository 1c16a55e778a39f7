"""A training's plan: what one training does, resolved once for its task.

A search resolves one plan for its candidates (:meth:`TrainingPlan.for_task`) and every part
reads that one: the executor's jobs carry it, the training cache keys on it, the live view
counts its frames and the trainer runs it. Resolving fills what the plan leaves to the task
(its default frames, its PPO settings), fits the batch to a training shorter than one, and
rounds the frames up to whole batches, the frames a training actually runs. Resolving a
resolved plan for its task gives it back unchanged.

>>> plan = TrainingPlan(frames=10_000, seeds=(0, 1)).for_task("cartpole-swingup")
>>> plan.frames, plan.frames_per_batch, plan.seeds
(12288, 4096, (0, 1))
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

import envs
from rf_gym.training.limits import DEFAULT_LIMITS, TrainingLimits
from rf_gym.training.ppo import PPOConfig


@dataclasses.dataclass(frozen=True)
class TrainingPlan:
    """One training's settings.

    Attributes:
        frames: Training frames (None: the task's ``frames_per_candidate``); resolved, the
            frames it runs: whole batches, up to one batch more than asked.
        seeds: The seeds to train, together in one job. Each is its own training (its own
            networks, data, optimizer, normalizer and reward scaler) and gives exactly what a
            one-seed training with that seed gives; they share the simulator calls, the
            evaluation and the process.
        ppo: PPO hyperparameters; resolved, with the fields it left to the task filled in
            (the task's ``ppo_defaults``) and the batch fitted to a shorter training.
        eval_every: Also evaluate every this many frames (``checkpoints``); None: only at
            the end.
        stop_score: With ``eval_every``, stop once a checkpoint's score reaches this.
        max_train_seconds: Stop collecting once training (collection and updates, not
            evaluation) has taken this long, whatever ``frames`` says.
        limits: Wall time of the whole training and the reward code's share of it.
        checkpoint_frames: Also evaluate at each of these frame counts, for a pruner
            (:mod:`rf_gym.training.pruning`); resolved, with the pruning frames added.
        prune_below: ``(frames, threshold)``: stop at that checkpoint if its score is below
            the threshold; the result is then ``pruned``, with the checkpoint's score.
        device: Where the networks live; physics always runs on the CPU.
        num_threads: torch intra-op threads (1 keeps runs reproducible and leaves the other
            cores to parallel candidates); None leaves torch's setting alone.
        task: The task it was resolved for (None: not yet resolved).
    """

    frames: int | None = None
    seeds: tuple[int, ...] = (0,)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    eval_every: int | None = None
    stop_score: float | None = None
    max_train_seconds: float | None = None
    limits: TrainingLimits = DEFAULT_LIMITS
    checkpoint_frames: tuple[int, ...] = ()
    prune_below: tuple[tuple[int, float], ...] = ()
    device: str = "cpu"
    num_threads: int | None = 1
    task: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.seeds, (int, np.integer)) or not isinstance(self.seeds, Sequence):
            raise ValueError(f"seeds must be a sequence of seeds, got {self.seeds!r} (a "
                             "number of seeds from s on is tuple(range(s, s + k)))")
        seeds = tuple(int(s) for s in self.seeds)
        if not seeds:
            raise ValueError("seeds must name at least one seed, got none")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"the seeds of a training must differ, got {list(seeds)}")
        if self.frames is not None and self.frames < 1:
            raise ValueError(f"frames must be >= 1, got {self.frames}")
        object.__setattr__(self, "seeds", seeds)
        object.__setattr__(self, "checkpoint_frames", tuple(int(f) for f in
                                                            self.checkpoint_frames))
        object.__setattr__(self, "prune_below", tuple((int(f), float(t))
                                                      for f, t in self.prune_below))

    def for_task(self, task: str | envs.TaskSpec) -> TrainingPlan:
        """This plan resolved for ``task`` (see the module docstring).

        Raises:
            ValueError: the plan was resolved for another task.
        """
        spec = envs.make_task(task)
        if self.task is not None and self.task != spec.name:
            raise ValueError(f"this training plan was resolved for {self.task!r}, not for "
                             f"{spec.name!r}")
        asked = spec.frames(self.frames)  # >= 1: __post_init__ and TaskSpec check it
        ppo = fit_config(self.ppo.for_task(spec.ppo_defaults), asked)
        frames = math.ceil(asked / ppo.frames_per_batch) * ppo.frames_per_batch
        checkpoints = tuple(sorted(set(self.checkpoint_frames)
                                   | {f for f, _ in self.prune_below}))
        return dataclasses.replace(self, frames=frames, ppo=ppo, checkpoint_frames=checkpoints,
                                   task=spec.name)

    def with_seeds(self, seeds: Sequence[int]) -> TrainingPlan:
        """This plan for ``seeds`` instead."""
        return dataclasses.replace(self, seeds=tuple(seeds))

    @property
    def frames_per_batch(self) -> int:
        return self.ppo.frames_per_batch

    @property
    def batches(self) -> int:
        """Updates the training makes (of a resolved plan)."""
        return math.ceil(self.frames / self.ppo.frames_per_batch)


def fit_config(cfg: PPOConfig, frames: int) -> PPOConfig:
    """Shrinks the batch (and minibatch) for trainings shorter than one batch."""
    if frames >= cfg.frames_per_batch:
        return cfg
    batch = max(cfg.num_envs, math.ceil(frames / cfg.num_envs) * cfg.num_envs)
    return dataclasses.replace(cfg, frames_per_batch=batch,
                               minibatch_size=min(cfg.minibatch_size, batch))

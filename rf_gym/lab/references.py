"""Reference scores and the normalized scores reports give.

For a task, at the frames and re-evaluation seeds of the runs compared: a policy trained on
the task's native reward (F_native), one trained on its sparse reward (F_sparse) and a random
policy (F_random). The trainings go through the executor, so the training cache answers them
after the first time. Two normalizations:

- **human-normalized** ``(F − F_sparse) / |F_native − F_sparse|`` (Eureka's human-normalized
  score, the native reward standing for the human one), only where the sparse reward
  differs from the native one: pendulum-swingup, reacher-easy and finger-spin have a native
  reward that is already sparse (``TaskSpec.sparse_is_native``), so there it is
  0/0 by construction and not reported, nor on novel tasks (no native reward);
- **random-normalized** ``(F − F_random) / (F_ref − F_random)``, F_ref being the native
  reward's score (the sparse reward's on novel tasks), defined on every task.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import envs
from rf_gym.executors.base import Executor, TrainJob
from rf_gym.search.scoring import rescore
from rf_gym.training import PPOConfig, random_policy_scores
from rf_gym.training.plan import TrainingPlan


@dataclasses.dataclass
class References:
    """Reference scores of one task (one score per seed; None: the task has no such reward)."""

    task: str
    frames: int
    seeds: list[int]
    native: list[float] | None
    sparse: list[float]
    random: list[float]
    sparse_is_native: bool = False

    def mean(self, which: str) -> float | None:
        scores = getattr(self, which)
        if not scores:
            return None
        finite = [s for s in scores if math.isfinite(s)]
        return float(np.mean(finite)) if finite else None

    @property
    def reference_name(self) -> str:
        """What random-normalized scores are relative to."""
        return "native" if self.native is not None else "sparse"

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "native_mean": self.mean("native"),
                "sparse_mean": self.mean("sparse"), "random_mean": self.mean("random")}


def reference_scores(task: str | envs.TaskSpec, frames: int, seeds: list[int],
                     ppo: PPOConfig, executor: Executor, kind: str = "final") -> References:
    """Trains the native and sparse references and scores a random policy, on ``seeds``;
    each training is scored by ``kind`` (a :data:`~rf_gym.search.scoring.SCORES`
    definition), as the runs' re-evaluations it is compared with are."""
    spec = envs.make_task(task)
    sources = ["sparse"] + (["native"] if spec.has_native_reward else [])
    plan = TrainingPlan(frames, ppo=ppo).for_task(spec)
    jobs = [TrainJob(spec, None, plan.with_seeds([s]), reward_source=src)
            for src in sources for s in seeds]
    results = [rescore(r, kind, spec.scale_score) for r in executor.run(jobs)]
    by_source = {src: [r.score for r in results[i * len(seeds):(i + 1) * len(seeds)]]
                 for i, src in enumerate(sources)}
    return References(spec.name, frames, list(seeds), by_source.get("native"),
                      by_source["sparse"], random_policy_scores(spec, seeds, ppo),
                      spec.sparse_is_native)


RANDOM_NORMALIZED = ("random-normalized score: (score - a random policy's) / (the native "
                     "reward's training's - a random policy's), the sparse reward's where a "
                     "task has no native one: 0 is a random policy, 1 the native reward")
"""What a random-normalized score is, printed wherever one is."""
HUMAN_NORMALIZED = ("human-normalized score: (score - the sparse reward's training's) / |the "
                    "native reward's - the sparse reward's|: 0 is the sparse reward, 1 the "
                    "native (human-written) one, below 0 worse than the sparse reward")
"""What a human-normalized score is, printed wherever one is."""


def human_normalized(score: float, refs: References) -> float | None:
    """``(F − F_sparse) / |F_native − F_sparse|``; None where it is not defined."""
    native, sparse = refs.mean("native"), refs.mean("sparse")
    if refs.sparse_is_native or native is None or sparse is None or not math.isfinite(score):
        return None
    span = abs(native - sparse)
    return (score - sparse) / span if span > 0 else None


def random_normalized(score: float, refs: References) -> float | None:
    """``(F − F_random) / (F_ref − F_random)``, F_ref the native (else sparse) reference."""
    ref, random = refs.mean(refs.reference_name), refs.mean("random")
    if ref is None or random is None or not math.isfinite(score) or ref == random:
        return None
    return (score - random) / (ref - random)

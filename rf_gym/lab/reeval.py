"""Re-evaluation: a run's best reward retrained on fresh seeds, so its score is not the
luckiest of many single-seed trainings.

The best candidate of a search is the maximum of many noisy single-seed trainings, which
biases it upward. Re-evaluating retrains its reward on ``k`` seeds (default 5, RF-Agent's
``num_eval``; seeds ``0 .. k-1`` as RF-Agent's and Eureka's final evaluations use) with the
run's PPO settings, for as many frames as the run's profile says (:func:`final_frames`: the
search's own, or under a paper profile the task's default, as the papers' final runs train
for the benchmark's length), scored by the run's definition, and that mean ± std is the
run's score wherever it is reported. ``rf-gym reeval --run DIR [--node N] [--seeds K]``
does it for any node.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

import envs
from rf_gym.executors.base import Executor, TrainJob
from rf_gym.lab.folders import REEVAL_NAME
from rf_gym.search.schema import upgrade_settings
from rf_gym.search.scoring import rescore
from rf_gym.search.tree import SearchTree
from rf_gym.training import PPOConfig, jsonio
from rf_gym.training.plan import TrainingPlan

DEFAULT_SEEDS = 5


def eval_seeds(k: int) -> list[int]:
    """The re-evaluation seeds: ``0 .. k-1`` (every run and every reference uses them)."""
    return list(range(k))


def final_frames(tree: SearchTree, task: envs.TaskSpec, search_frames: int,
                 fixed: int | None = None) -> int:
    """The frames a re-evaluation of ``tree``'s nodes trains for: ``fixed`` where the run
    sets them (a comparison sets one length for all its runs and references); else
    ``search_frames`` (the candidates' own), or the task's default where the run's profile
    re-evaluates at the task's length (:attr:`~rf_gym.search.profiles.Profile.reeval_frames`).
    """
    if fixed is not None:
        return int(fixed)
    rule = upgrade_settings(tree.settings)["profile"]["reeval_frames"]
    return profile_frames(rule, task, search_frames)


def reeval_plan(tree: SearchTree, task: envs.TaskSpec, search_frames: int, ppo: PPOConfig,
                fixed: int | None = None) -> tuple[int, TrainingPlan]:
    """The frames a re-evaluation asks for (:func:`final_frames`) and the plan its trainings
    run, resolved for ``task`` (whole batches: what the live view counts)."""
    frames = final_frames(tree, task, search_frames, fixed)
    return frames, TrainingPlan(frames, ppo=ppo).for_task(task)


def reeval_kind(tree: SearchTree, kind: str | None = None) -> str:
    """The score definition a re-evaluation of ``tree``'s nodes uses: ``kind`` where the run
    sets one (``reeval_score``), else the run's own ``score``, as the official codes score
    their final runs as they scored the search's."""
    return kind or tree.score_kind


def profile_frames(rule: str, task: envs.TaskSpec, search_frames: int) -> int:
    """The frames a profile's re-evaluation rule (:data:`~rf_gym.search.profiles.REEVAL_FRAMES`)
    gives: the task's default for ``task``, ``search_frames`` for ``search``."""
    return task.frames() if rule == "task" else int(search_frames)


@dataclasses.dataclass
class ReEvaluation:
    """One node's reward retrained on fresh seeds.

    Attributes:
        node: The node id.
        seeds: The training seeds.
        frames: The frames each training was asked for (:func:`final_frames`).
        scores: The task score of each training (NaN where it failed).
        scaled: The same, scaled to [0, 1] by the task's range (0 where it failed).
        search_score: The score of the node's own training in the search.
        score: How each training was scored (a :data:`~rf_gym.search.scoring.SCORES`
            definition).
    """

    node: int
    seeds: list[int]
    scores: list[float]
    scaled: list[float]
    search_score: float
    frames: int = 0
    score: str = "final"

    @property
    def mean(self) -> float:
        return float(np.nanmean(self.scores)) if np.isfinite(self.scores).any() else np.nan

    @property
    def std(self) -> float:
        return float(np.nanstd(self.scores)) if np.isfinite(self.scores).any() else np.nan

    @property
    def scaled_mean(self) -> float:
        return float(np.mean(self.scaled))

    @property
    def scaled_std(self) -> float:
        return float(np.std(self.scaled))

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "mean": self.mean, "std": self.std,
                "scaled_mean": self.scaled_mean, "scaled_std": self.scaled_std}


def reevaluate(tree: SearchTree, task: envs.TaskSpec, node_id: int, frames: int,
               ppo: PPOConfig, seeds: list[int], executor: Executor,
               planned: Callable[[dict[int, tuple[str, str]]], None] | None = None,
               fixed_frames: int | None = None, kind: str | None = None) -> ReEvaluation:
    """Retrains node ``node_id``'s reward on ``seeds`` through ``executor``: the seeds
    trained together, in one k-seed job per worker (each seed gives what a training on it
    alone gives), for :func:`final_frames` of ``frames`` (the search's) and ``fixed_frames``
    (the run's ``reeval_frames``), each scored by ``kind`` (a :data:`~rf_gym.search.scoring.
    SCORES` definition; None: the run's own ``score``, as the official codes score their
    final runs as they scored the search's). ``planned`` is told
    the jobs (job id -> its number and seeds) before they start, as a live view takes them."""
    node = tree[node_id]
    if node_id == 0 or not node.code:
        raise ValueError(f"node {node_id} has no reward to re-evaluate (the root, or no code)")
    frames, plan = reeval_plan(tree, task, frames, ppo, fixed_frames)
    groups = [g for g in (list(seeds)[i::max(executor.workers, 1)]
                          for i in range(max(executor.workers, 1))) if g]
    jobs = [TrainJob(task, node.code, plan.with_seeds(g), job_id=i)
            for i, g in enumerate(groups)]
    if planned is not None:
        planned({i: (f"{i + 1}", ", ".join(map(str, g))) for i, g in enumerate(groups)})
    by_seed, kind = {}, reeval_kind(tree, kind)
    for group, result in zip(groups, executor.run(jobs), strict=True):
        result = rescore(result, kind, task.scale_score)
        parts = result.per_seed() if result.ok else [result] * len(group)
        by_seed.update({s: part for s, part in zip(group, parts, strict=True)})
    results = [by_seed[s] for s in seeds]
    return ReEvaluation(node_id, list(seeds), [r.score for r in results],
                        [r.scaled_score for r in results], node.score, frames, kind)


def record(run_dir: Path, result: ReEvaluation, is_best: bool) -> None:
    """Adds ``result`` to the run folder's ``reeval.json`` (one entry per node and seeds)."""
    path = run_dir / REEVAL_NAME
    stored = json.loads(path.read_text()) if path.is_file() else {}
    stored[f"{result.node}|{len(result.seeds)}"] = {**result.to_dict(), "best": is_best}
    path.write_text(jsonio.dumps(stored, indent=2))

"""The trained policies of a run, kept in its folder (``policies/``) as each training ends.

Every finished training's final policy (``TrainingResult.policy``) is written under a name
made of what determines it (the reward code, the first seed and the frames trained), so a
node finds the policy of its own training, a resumed run keeps the ones it had, and the
re-evaluations' trainings (other seeds) never take a node's place.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path

from rf_gym.executors.base import Executor, ExecutorWrapper, TrainJob
from rf_gym.search.node import Node
from rf_gym.training import TrainingResult

POLICIES_NAME = "policies"
"""The run folder's subfolder of kept policies."""


def policy_name(code: str, seed: int, frames: int) -> str:
    """The file name of the policy a training of ``code`` from ``seed`` kept."""
    digest = hashlib.sha256(code.encode()).hexdigest()[:20]
    return f"{digest}-seed{seed}-frames{frames}.json"


def policy_path(run_dir: str | Path, node: Node) -> Path:
    """Where node ``node``'s policy is kept in the run folder ``run_dir`` (it may be
    absent: a failed or predicted training keeps none)."""
    seed = (node.seeds or [node.seed])[0]
    return Path(run_dir) / POLICIES_NAME / policy_name(node.code, seed, node.frames)


class KeepPolicies(ExecutorWrapper):
    """Writes each finished training's policy into ``run_dir/policies/``.

    Args:
        inner: Runs the trainings.
        run_dir: The run folder.
    """

    def __init__(self, inner: Executor, run_dir: Path) -> None:
        super().__init__(inner)
        self.folder = Path(run_dir) / POLICIES_NAME

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        for index, result in self.inner.run_iter(jobs):
            job = jobs[index]
            if result.ok and result.policy is not None and job.code is not None:
                self.folder.mkdir(parents=True, exist_ok=True)
                path = self.folder / policy_name(job.code, result.seeds[0], result.frames)
                path.write_text(json.dumps(result.policy))
            yield index, result


def keep_policies(executor: Executor, run_dir: Path) -> Executor:
    """``executor`` behind :class:`KeepPolicies` (as it is when it trains nothing)."""
    return executor if executor.simulated else KeepPolicies(executor, run_dir)


"""``SurrogateExecutor``: candidate "trainings" predicted in about a millisecond.

For quick demos, teaching, and training a searcher by RL (``examples/train_searcher.py``):
a job's result is what the task's :class:`~rf_gym.surrogate.model.Surrogate` predicts from
the code, not a training. Every result says so: its feedback starts with
:data:`FEEDBACK_NOTE`, its ``score_name`` ends with ``(surrogate)``, and the run's tree
settings, summary, report and tables carry the executor's name. No README result is made
with it, and the training cache never stores its results.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence

import envs
from rf_gym.executors.base import Executor, TrainJob, failed_result
from rf_gym.reward import compile_reward
from rf_gym.surrogate.model import MIN_RECORDS, Surrogate, fitted, load_records
from rf_gym.surrogate.records import PACKAGED
from rf_gym.training import TrainingResult, combine_seeds

FEEDBACK_NOTE = ("[surrogate] No policy was trained and nothing was evaluated: the lines "
                 "below have a training's format, filled with a surrogate model's prediction "
                 "from the reward code.")
LABEL = " (surrogate)"


def surrogate_tasks(records_path: str | None = None) -> list[str]:
    """Tasks with enough recorded trainings for a surrogate."""
    counts: dict[str, int] = {}
    for record in load_records(str(records_path or PACKAGED)):
        counts[record.task] = counts.get(record.task, 0) + 1
    return sorted(t for t, n in counts.items() if n >= MIN_RECORDS)


class SurrogateExecutor(Executor):
    """Answers jobs with a surrogate's prediction (see the module docstring).

    Args:
        records: A records file (:func:`rf_gym.surrogate.records.save`); default: the
            packaged records of real comparison runs.
    """

    name = "surrogate"
    needs_pickling = False
    simulated = FEEDBACK_NOTE

    def __init__(self, records: str | None = None) -> None:
        self.records = records

    def surrogate(self, task: str | envs.TaskSpec) -> Surrogate:
        return fitted(envs.make_task(task), self.records)

    def best_estimate(self, tree, task: str | envs.TaskSpec) -> float:
        """The surrogate's noise-free scaled score of ``tree``'s best node (0 if none): what
        a real run's re-evaluation of that node estimates, without the draw of a training's
        luck."""
        best = tree.best()
        if best is None:
            return 0.0
        components = compile_reward(best.code, envs.make_task(task)).component_names  # kept
        return self.surrogate(task).predict(best.code, len(components))

    def prepare(self, task: str, code: str) -> None:
        """Reads the code's features and finds its nearest recorded trainings while its
        smoke test runs."""
        self.surrogate(task).read_ahead(code)

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        for index, job in enumerate(jobs):
            seeds = job.training_seeds
            if len(seeds) == 1:
                yield index, self._predict(job)
            else:  # each seed its own draw, combined as a k-seed training's seeds are
                parts = [self._predict(job.with_seeds([s])) for s in seeds]
                yield index, combine_seeds(parts, self.surrogate(job.task).task.scale_score)

    def _predict(self, job: TrainJob) -> TrainingResult:
        start = time.perf_counter()
        if job.code is None:
            return failed_result(job, f"the surrogate predicts reward programs only, not the "
                                 f"{job.reward_source} reward")
        model = self.surrogate(job.task)
        scaled = model.sample(job.code, len(job.components), job.seed)
        low, high = model.task.score_range
        score = low + (high - low) * scaled
        return TrainingResult(job.task_name, job.reward_source, True, score, scaled, [score],
                              _curves(model, job, scaled), job.frames,
                              time.perf_counter() - start, job.seed,
                              score_name=model.task.score_name + LABEL)

    def __repr__(self) -> str:
        return f"SurrogateExecutor(records={self.records or 'packaged'})"


def _curves(model: Surrogate, job: TrainJob, scaled: float) -> dict[str, list]:
    curves: dict[str, list] = dict(model.training_curves(job.code, job.components, job.frames))
    score = model.curve(scaled, job.frames)
    if score:
        curves["score"] = score
    return curves

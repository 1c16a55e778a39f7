"""The trainings a run finished, kept in its folder: a resumed run (after Ctrl-C, a kill or
a crash) does not train them again, with the training cache on or off.

The search adds nodes in order, so a training that finished while an earlier one was still
running has no node yet when the run stops; its result waits here (``finished/``, keyed as
the training cache keys a training: the reward's canonical code, task, frames, seeds, PPO
settings) and answers the same job when the run resumes.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from rf_gym.executors.base import Executor, ExecutorWrapper, TrainJob
from rf_gym.executors.cache import TrainingCache
from rf_gym.lab.folders import FINISHED_NAME
from rf_gym.training import TrainingResult


class FinishedTrainings(ExecutorWrapper):
    """Keeps each finished training of a run in its folder as it arrives, and tells
    ``on_result`` (a live view) of it; with ``answer`` (a resumed run), a job kept there is
    answered from it.

    Args:
        inner: Runs the trainings.
        run_dir: The run folder (None: keep nothing, as for a surrogate's predictions,
            which take no time to redo).
        answer: Answer kept jobs (a fresh run's folder holds none to answer).
    """

    on_result: Callable[[TrainJob, TrainingResult], None] | None = None
    """Called with each job and its result as it finishes."""

    def __init__(self, inner: Executor, run_dir: Path | None, answer: bool) -> None:
        super().__init__(inner)
        self.store = None if run_dir is None else TrainingCache(run_dir / FINISHED_NAME)
        self.answer = answer

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        numerics, store = self.inner.numerics, self.store
        kept = {i: r for i, job in enumerate(jobs) if self.answer and store is not None
                and (r := store.get(job, numerics)) is not None}
        todo = [i for i in range(len(jobs)) if i not in kept]
        done = ((todo[k], r) for k, r in self.inner.run_iter([jobs[i] for i in todo]))
        for index, result in itertools.chain(sorted(kept.items()), done):  # as they come
            if store is not None and index not in kept:
                store.put(jobs[index], result, numerics)
            if self.on_result is not None:
                self.on_result(jobs[index], result)
            yield index, result

    def close(self) -> None:
        self.inner.close()
        if self.store is not None:
            self.store.close()


def keep_finished(executor: Executor, run_dir: Path, resume: bool) -> FinishedTrainings:
    """``executor`` behind :class:`FinishedTrainings` (keeping nothing when it trains
    nothing)."""
    return FinishedTrainings(executor, None if executor.simulated else run_dir, resume)

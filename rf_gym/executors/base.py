"""Executors run candidate trainings: the job, the base class, the in-process executor
and the wrapper base (the isolated worker processes are in ``process_executor.py``).

An executor takes a batch of :class:`TrainJob` and returns one
:class:`~rf_gym.training.TrainingResult` per job, in job order. A job that crashes, hangs
past its time limit or exhausts its memory limit gives a failed result saying why; the other
jobs go on. The limits are the job's own (:class:`~rf_gym.training.TrainingLimits`): its
wall time grows with its frames and its memory with its batch. The meta-environment only
calls :meth:`Executor.run_iter`, so a cluster executor (e.g. one built on Ray) plugs in by
implementing that one method.
"""

from __future__ import annotations

import abc
import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING

from rf_gym.training import TrainingLimits, TrainingResult, numerics
from rf_gym.training.plan import TrainingPlan

if TYPE_CHECKING:
    from envs import TaskSpec



@dataclasses.dataclass(frozen=True)
class TrainJob:
    """One candidate training.

    Attributes:
        task: The task, or a registered task's name. A spec travels to the worker with the
            job, so a task need not be registered to be trained (it must pickle).
        code: Reward code; None trains on ``reward_source`` instead.
        plan: Frames, seeds, PPO settings, limits and pruning
            (:class:`~rf_gym.training.plan.TrainingPlan`, resolved for ``task`` here): what
            the worker trains, what the cache keys on and what a live view counts.
        reward_source: ``"program"`` when ``code`` is given, else ``"native"`` or ``"sparse"``.
        job_id: Caller's id (the node id), echoed in error messages.
        components: Reward component names found by the caller's smoke test (logged as
            curves); empty: found by a smoke test in the worker.
    """

    task: str | TaskSpec
    code: str | None
    plan: TrainingPlan = dataclasses.field(default_factory=TrainingPlan)
    reward_source: str = "program"
    job_id: int = -1
    components: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "plan", self.plan.for_task(self.task))

    @property
    def frames(self) -> int:
        """The frames each seed trains (the plan's)."""
        return self.plan.frames

    @property
    def seed(self) -> int:
        """The first seed."""
        return self.plan.seeds[0]

    @property
    def training_seeds(self) -> tuple[int, ...]:
        """The seeds this job trains, in order (the plan's)."""
        return self.plan.seeds

    def with_seeds(self, seeds) -> TrainJob:
        """This job for ``seeds`` instead."""
        return dataclasses.replace(self, plan=self.plan.with_seeds(seeds))

    def with_limits(self, limits: TrainingLimits) -> TrainJob:
        """This job under ``limits`` instead (an executor's own)."""
        return dataclasses.replace(self, plan=dataclasses.replace(self.plan, limits=limits))

    @property
    def task_name(self) -> str:
        return self.task if isinstance(self.task, str) else self.task.name

    @property
    def time_limit_s(self) -> float:
        """Wall-time limit of this training (all its seeds)."""
        return self.plan.limits.time_s(self.frames * len(self.training_seeds))

    @property
    def memory_limit_mb(self) -> int | None:
        """Memory this training may allocate beyond its worker's size at the start (MiB)."""
        return self.plan.limits.memory_mb(self.plan.frames_per_batch * len(self.training_seeds))


TrainFn = Callable[[TrainJob], TrainingResult]
ProgressFn = Callable[[int, int, "float | None"], None]
"""``progress(job_id, frames_done, score)``: a training's state after each batch (score: the
mean task score of the episodes that batch finished, None if none did)."""

_progress: ProgressFn | None = None


def report_progress(job_id: int, frames: int, score: float | None) -> None:
    """Called by a training after each batch; reaches the executor's ``progress`` callback
    (in this process, or over the pipe from a worker process)."""
    if _progress is not None:
        _progress(job_id, frames, score)


def run_job(job: TrainJob) -> TrainingResult:
    """Compiles the job's reward with the component names its smoke test found (the search
    ran it; a job without them is tested here) and trains."""
    import envs
    from rf_gym.reward import RewardCodeError, compile_reward
    from rf_gym.training import train

    task = envs.make_task(job.task)
    reward = job.reward_source
    if job.code is not None:
        try:
            reward = compile_reward(job.code, task, components=job.components)
        except RewardCodeError as exc:
            return failed_result(job, f"reward code rejected: {exc}", failure="reward_code")
    try:
        return train(task, reward, job.plan,
                     progress=lambda frames, score: report_progress(job.job_id, frames, score))
    finally:
        if hasattr(reward, "close"):  # the candidate's objects go now, not at some later GC
            reward.close()


def failed_result(job: TrainJob, error: str, wall_time: float = 0.0,
                  failure: str = "training") -> TrainingResult:
    """A failed :class:`TrainingResult` for ``job`` (``failure``: what failed)."""
    return TrainingResult.failed(job.task_name, job.reward_source, error, job.seed, wall_time,
                                 failure=failure, seeds=job.training_seeds)


class Executor(abc.ABC):
    """Runs batches of trainings. Use as a context manager, or call :meth:`close`."""

    workers: int = 1
    name: str = "executor"
    needs_pickling: bool = True
    """Whether jobs cross a process boundary (then a job's task spec must pickle)."""
    progress: ProgressFn | None = None
    """Called with each running training's progress (set by a live view)."""
    reproducible: bool = False
    """Whether trainings run in processes started with pinned float kernels."""
    simulated: str = ""
    """Non-empty when results are not real trainings (a surrogate's predictions): then it
    says so, and every node's feedback, the tree's settings and the run's outputs carry it."""

    @abc.abstractmethod
    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        """Runs ``jobs`` (concurrently where it can), yielding ``(index, result)`` as each
        finishes, so a caller can keep finished work before the batch is done."""

    def prepare(self, task: str, code: str) -> None:
        """A job training ``code`` on ``task`` will probably follow (the code is being
        smoke-tested): an executor may start on what needs only the code. Nothing by
        default."""

    def run(self, jobs: Sequence[TrainJob]) -> list[TrainingResult]:
        """Runs ``jobs`` and returns their results in job order."""
        results: list[TrainingResult | None] = [None] * len(jobs)
        for index, result in self.run_iter(jobs):
            results[index] = result
        return results  # type: ignore[return-value]

    def close(self) -> None:
        """Releases workers (no-op by default)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers})"

    @property
    def numerics(self) -> str:
        """How this executor's trainings choose their float kernels: ``"pinned"`` (the same
        on any x86-64 machine) or ``"native"`` (this machine's fastest)."""
        return "pinned" if self.reproducible else numerics.mode()


class ExecutorWrapper(Executor):
    """An executor in front of another (Gymnasium's ``Wrapper`` pattern): what it does not
    override is the inner executor's. Attributes are read through, and ``progress`` is set
    through, so a live view's callback reaches the executor that runs the trainings.

    Args:
        inner: The executor wrapped.
    """

    def __init__(self, inner: Executor) -> None:
        self.inner = inner

    workers = property(lambda self: self.inner.workers)
    name = property(lambda self: self.inner.name)
    needs_pickling = property(lambda self: self.inner.needs_pickling)
    simulated = property(lambda self: self.inner.simulated)
    reproducible = property(lambda self: self.inner.reproducible)

    @property
    def numerics(self) -> str:
        return self.inner.numerics

    @property
    def progress(self) -> ProgressFn | None:
        return self.inner.progress

    @progress.setter
    def progress(self, callback: ProgressFn | None) -> None:
        self.inner.progress = callback

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        return self.inner.run_iter(jobs)

    def prepare(self, task: str, code: str) -> None:
        self.inner.prepare(task, code)

    def close(self) -> None:
        self.inner.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.inner!r})"


class InlineExecutor(Executor):
    """Runs jobs one after another in this process: no isolation, for tests and debugging.

    Args:
        train_fn: What runs a job (default :func:`run_job`).
    """

    name = "inline"
    needs_pickling = False

    def __init__(self, train_fn: TrainFn = run_job) -> None:
        self.train_fn = train_fn

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        global _progress
        for index, job in enumerate(jobs):
            start = time.perf_counter()
            _progress = self.progress
            try:
                result = self.train_fn(job)
            except Exception as exc:  # noqa: BLE001 - a failed candidate is a result
                result = failed_result(job, f"training crashed: {exc!r}",
                                       time.perf_counter() - start)
            finally:
                _progress = None
            yield index, result

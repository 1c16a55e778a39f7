"""Executors run candidate trainings: in-process, or in isolated worker processes.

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
import contextlib
import dataclasses
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import wait
from typing import TYPE_CHECKING

from rf_gym.reward.smoke import address_space
from rf_gym.training import DEFAULT_LIMITS, PPOConfig, TrainingLimits, TrainingResult, numerics

if TYPE_CHECKING:
    from envs import TaskSpec

STARTUP_LIMIT_S = 300.0
READY = "ready"
PROGRESS = "progress"


@dataclasses.dataclass(frozen=True)
class TrainJob:
    """One candidate training.

    Attributes:
        task: The task, or a registered task's name. A spec travels to the worker with the
            job, so a task need not be registered to be trained (it must pickle).
        code: Reward code; None trains on ``reward_source`` instead.
        frames: Training frames.
        seed: Training seed (derived from the run seed and the node id).
        reward_source: ``"program"`` when ``code`` is given, else ``"native"`` or ``"sparse"``.
        config: PPO hyperparameters (None: defaults).
        device: Device for the networks.
        job_id: Caller's id (the node id), echoed in error messages.
        components: Reward component names found by the caller's smoke test (logged as
            curves); empty: found by a smoke test in the worker.
        limits: How long and in how much memory the training may run.
        checkpoint_frames: Extra evaluations, for a pruner (see
            :mod:`rf_gym.training.pruning`).
        prune_below: ``(frames, threshold)``: stop at that checkpoint below the threshold.
    """

    task: str | TaskSpec
    code: str | None
    frames: int
    seed: int
    reward_source: str = "program"
    config: PPOConfig | None = None
    device: str = "cpu"
    job_id: int = -1
    components: tuple[str, ...] = ()
    limits: TrainingLimits = DEFAULT_LIMITS
    checkpoint_frames: tuple[int, ...] = ()
    prune_below: tuple[tuple[int, float], ...] = ()

    @property
    def task_name(self) -> str:
        return self.task if isinstance(self.task, str) else self.task.name

    @property
    def time_limit_s(self) -> float:
        """Wall-time limit of this training."""
        return self.limits.time_s(self.frames)

    @property
    def memory_limit_mb(self) -> int | None:
        """Memory this training may allocate beyond its worker's size at the start (MiB)."""
        return self.limits.memory_mb((self.config or PPOConfig()).frames_per_batch)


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
    """Compiles the job's reward (no smoke test: the caller did it) and trains."""
    import envs
    from rf_gym.reward import RewardCodeError, compile_reward
    from rf_gym.training import train

    task = envs.make_task(job.task)
    reward = job.reward_source
    if job.code is not None:
        try:
            reward = compile_reward(job.code, task, smoke_test=not job.components)
        except RewardCodeError as exc:
            return failed_result(job, f"reward code rejected: {exc}", failure="reward_code")
        if job.components:
            reward.component_names = tuple(job.components)
    try:
        return train(task, reward, frames=job.frames, seed=job.seed, config=job.config,
                     device=job.device, limits=job.limits,
                     checkpoint_frames=job.checkpoint_frames, prune_below=job.prune_below,
                     progress=lambda frames, score: report_progress(job.job_id, frames, score))
    finally:
        if hasattr(reward, "close"):  # the candidate's objects go now, not at some later GC
            reward.close()


def failed_result(job: TrainJob, error: str, wall_time: float = 0.0,
                  failure: str = "training") -> TrainingResult:
    """A failed :class:`TrainingResult` for ``job`` (``failure``: what failed)."""
    return TrainingResult.failed(job.task_name, job.reward_source, error, job.seed, wall_time,
                                 failure=failure)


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


def _limit_memory(memory_mb: int | None) -> None:
    """Caps the address space (soft ``RLIMIT_AS``) at its size now plus ``memory_mb``; None
    lifts the cap. The hard limit is left alone, so the next job can raise it again."""
    import resource

    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    size = address_space()
    soft = hard if memory_mb is None or size is None else size + memory_mb * 2**20
    if hard != resource.RLIM_INFINITY:
        soft = min(soft, hard)
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _worker_main(conn, train_fn: TrainFn, pinned: bool = False) -> None:
    """Worker loop: receive a job, run it under its memory limit (sending progress
    messages), send the result; exits when the pipe closes."""
    global _progress
    _progress = lambda job_id, frames, score: conn.send((PROGRESS, job_id, frames, score))  # noqa: E731
    os.environ.setdefault("MUJOCO_GL", "disable")
    import torch

    import rf_gym.training  # noqa: F401  (pay the imports before the first job's clock starts)

    torch.set_num_threads(1)
    if pinned:
        try:
            numerics.check_pinned_process()
        except RuntimeError as exc:
            conn.send(str(exc))
            return
    conn.send(READY)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        start = time.perf_counter()
        try:
            _limit_memory(job.memory_limit_mb)
            result = train_fn(job)
        except MemoryError:
            result = failed_result(job, f"out of memory (limit {job.memory_limit_mb} MiB for "
                                   f"a batch of {(job.config or PPOConfig()).frames_per_batch:,}"
                                   " frames)", time.perf_counter() - start, failure="memory")
        except Exception as exc:  # noqa: BLE001 - reported to the parent as a failed result
            result = failed_result(job, f"training crashed: {exc!r}", time.perf_counter() - start)
        finally:
            _limit_memory(None)
        conn.send(result)


@dataclasses.dataclass
class _Worker:
    proc: mp.Process
    conn: object
    index: int = -1
    started: float = dataclasses.field(default_factory=time.perf_counter)
    ready: bool = False

    @property
    def busy(self) -> bool:
        return self.index >= 0


class ProcessExecutor(Executor):
    """Trainings in persistent worker processes, each under its job's time and memory limits.

    Args:
        workers: Concurrent trainings (default: the number of cores). Each training runs
            one collector in its worker with one torch thread, so ``workers`` is also the
            number of busy processes.
        limits: Replace every job's :class:`~rf_gym.training.TrainingLimits` (None: each
            job's own). A job past its time limit is killed and fails; its memory limit caps
            the worker's address space (``RLIMIT_AS``) while it runs.
        train_fn: What runs a job (with ``"spawn"``, a picklable module-level function).
        start_method: ``"fork"`` (the default without ``reproducible``: instant start, and
            scripts need no ``if __name__ == "__main__"`` guard) or ``"spawn"`` (a fresh
            interpreter; the default, and the only choice, with ``reproducible`` in a
            process that was not itself started pinned).
        reproducible: Start the workers with pinned float kernels
            (:mod:`rf_gym.training.numerics`), so that a training gives the same floats on
            any x86-64 machine; each worker checks that it got them before its first job.

    Workers start when the executor is built, before any progress bar or other thread.
    """

    name = "process"

    def __init__(self, workers: int | None = None, limits: TrainingLimits | None = None,
                 train_fn: TrainFn = run_job, start_method: str | None = None,
                 reproducible: bool = False) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if limits is not None and not isinstance(limits, TrainingLimits):
            raise TypeError(f"limits must be a TrainingLimits or None, got {limits!r}")
        self.limits = limits
        self.train_fn = train_fn
        self.reproducible = bool(reproducible)
        inherit = not self.reproducible or numerics.is_pinned()  # a fork keeps our kernels
        start_method = start_method or ("fork" if inherit else "spawn")
        if start_method not in ("fork", "spawn", "forkserver"):
            raise ValueError(f"start_method must be 'fork', 'spawn' or 'forkserver', "
                             f"got {start_method!r}")
        if not inherit and start_method != "spawn":
            raise ValueError(f"reproducible=True in a process without pinned kernels starts "
                             f"workers with 'spawn' (a forked worker keeps its parent's "
                             f"kernels), got {start_method!r}")
        self._ctx = mp.get_context(start_method)
        self._pool: list[_Worker] = [self._spawn() for _ in range(self.workers)]

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, daemon=True,
                                 args=(child, self.train_fn, self.reproducible))
        with numerics.pinned_for_children() if self.reproducible else contextlib.nullcontext():
            proc.start()
        child.close()
        return _Worker(proc, parent)

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        if self.limits is not None:
            jobs = [dataclasses.replace(job, limits=self.limits) for job in jobs]
        pending = list(range(len(jobs)))[::-1]
        while len(self._pool) < self.workers:
            self._pool.append(self._spawn())
        while pending or any(w.busy for w in self._pool):
            for worker in self._pool:
                if worker.ready and not worker.busy and pending:
                    worker.index, worker.started = pending.pop(), time.perf_counter()
                    worker.conn.send(jobs[worker.index])
            done: dict[int, TrainingResult] = {}
            self._collect(jobs, done)
            yield from sorted(done.items())

    def _collect(self, jobs: Sequence[TrainJob], results: dict[int, TrainingResult]) -> None:
        live = [w for w in self._pool if w.busy or not w.ready]
        ready = wait([w.conn for w in live], timeout=0.5)
        for worker in live:
            if not worker.ready:
                self._starting(worker, worker.conn in ready)
                continue
            job = jobs[worker.index]
            elapsed = time.perf_counter() - worker.started
            if worker.conn in ready:
                try:
                    message = self._receive(worker)
                except (EOFError, OSError):
                    results[worker.index] = failed_result(job, self._death(worker), elapsed,
                                                          failure="worker")
                    self._replace(worker)
                    continue
                if message is None:
                    continue
                results[worker.index] = message
                worker.index = -1
            elif elapsed > job.time_limit_s + job.limits.grace_s:
                results[worker.index] = failed_result(
                    job, f"timed out: no result {elapsed:.0f} s after the start (the limit for "
                    f"{job.frames:,} frames is {job.time_limit_s:g} s); the worker was killed",
                    elapsed, failure="timeout")
                self._replace(worker)

    def _receive(self, worker: _Worker) -> TrainingResult | None:
        """The worker's result, after handing its progress messages to ``progress``; None
        when only progress messages were waiting."""
        while worker.conn.poll():
            message = worker.conn.recv()
            if not (isinstance(message, tuple) and message and message[0] == PROGRESS):
                return message
            if self.progress is not None:
                self.progress(*message[1:])
        return None

    def _starting(self, worker: _Worker, readable: bool) -> None:
        if readable:
            try:
                message = worker.conn.recv()
            except (EOFError, OSError):
                raise RuntimeError(f"a training worker failed to start: {self._death(worker)}"
                                   ) from None
            if message != READY:
                raise RuntimeError(f"a training worker failed to start: {message}")
            worker.ready = True
        elif time.perf_counter() - worker.started > STARTUP_LIMIT_S:
            raise RuntimeError(f"a training worker did not start within {STARTUP_LIMIT_S:g} s")

    def _death(self, worker: _Worker) -> str:
        worker.proc.join(timeout=5)
        code = worker.proc.exitcode
        if code is not None and code < 0:
            return f"worker process was killed by signal {-code}"
        return f"worker process died (exit code {code})"

    def _replace(self, worker: _Worker) -> None:
        if worker.proc.is_alive():
            worker.proc.kill()
        worker.proc.join(timeout=5)
        worker.conn.close()
        self._pool[self._pool.index(worker)] = self._spawn()

    def close(self) -> None:
        for worker in self._pool:
            worker.conn.close()
            worker.proc.join(timeout=5)
            if worker.proc.is_alive():
                worker.proc.kill()
                worker.proc.join(timeout=5)
        self._pool = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001, S110 - best effort at interpreter exit
            pass

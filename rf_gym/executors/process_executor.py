"""Trainings in persistent worker processes, each under its job's time and memory limits.

A worker receives jobs over a pipe, runs each with its memory limit (``RLIMIT_AS``), sends
progress messages while it trains and its result when done; a job past its time limit is
killed with its worker, which is replaced. With ``reproducible=True`` the workers start
with pinned float kernels (:mod:`rf_gym.training.numerics`).

A worker serves another job only while it is known to be healthy. Candidate code can
damage the process it runs in only by making something fail (filling the address space so
that a library's lazy import stops half-way, say), so:

* before a worker's first training of candidate code on a task it trains that task once
  with the task's own reward, so that every module and lazy initialization a training needs
  is in place while no candidate code is loaded;
* a worker whose training failed, for whatever reason, or during whose training of
  candidate code a module was imported, is replaced by a fresh process before the next job.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from multiprocessing.connection import wait

from rf_gym.executors import base as executors
from rf_gym.executors.base import Executor, TrainFn, TrainJob, failed_result, run_job
from rf_gym.reward.smoke import address_space
from rf_gym.training import TrainingLimits, TrainingResult, numerics

STARTUP_LIMIT_S = 300.0
READY = "ready"
PROGRESS = "progress"
RESULT = "result"
WARM_UP_STEPS = 4
"""Collection steps of a worker's warm-up training (per task, before candidate code)."""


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
    messages), send the result; exits when the pipe closes. Ctrl-C is the parent's to
    handle (it reaches the whole process group): the parent stops its workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    executors._progress = lambda job_id, frames, score: conn.send(  # noqa: E731
        (PROGRESS, job_id, frames, score))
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
    warmed: set[str] = set()
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:  # asked to leave (a forked sibling may hold our pipe open: no EOF)
            return
        if job.code is not None and job.task_name not in warmed:
            _warm_up(job, train_fn)
            warmed.add(job.task_name)
        modules = len(sys.modules)
        result = _run_limited(job, train_fn)
        healthy = result.ok and (job.code is None or len(sys.modules) == modules)
        conn.send((RESULT, result, healthy))


def _run_limited(job, train_fn: TrainFn) -> TrainingResult:
    """``train_fn(job)`` under the job's memory limit; a failure is a failed result."""
    start = time.perf_counter()
    try:
        _limit_memory(job.memory_limit_mb)
        return train_fn(job)
    except MemoryError:
        return failed_result(job, f"out of memory (limit {job.memory_limit_mb} MiB for a batch "
                             f"of {job.plan.frames_per_batch:,} frames)",
                             time.perf_counter() - start, failure="memory")
    except Exception as exc:  # noqa: BLE001 - reported to the parent as a failed result
        return failed_result(job, f"training crashed: {exc!r}", time.perf_counter() - start)
    finally:
        _limit_memory(None)


def _warm_up(job, train_fn: TrainFn) -> None:
    """A few steps of ``job``'s task with its own reward (no candidate code loaded), so the
    modules and lazy set-up a training of that task needs are in place before any candidate
    code runs in this process. Its result and progress are not reported."""
    import envs

    task = envs.make_task(job.task)
    plan = dataclasses.replace(job.plan, frames=job.plan.ppo.num_envs * WARM_UP_STEPS,
                               seeds=job.plan.seeds[:1], checkpoint_frames=(), prune_below=(),
                               task=None)
    warm = dataclasses.replace(
        job, code=None, reward_source="native" if task.has_native_reward else "sparse",
        plan=plan, components=())
    report, executors._progress = executors._progress, None
    try:  # no memory limit: an import must not stop half-way here
        train_fn(warm)
    except Exception:  # noqa: BLE001, S110 - the job itself then meets whatever this did
        pass
    finally:
        executors._progress = report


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
            jobs = [job.with_limits(self.limits) for job in jobs]
        pending = list(range(len(jobs)))[::-1]
        while len(self._pool) < self.workers:
            self._pool.append(self._spawn())
        while pending or any(w.busy for w in self._pool):
            for worker in self._pool:
                if worker.ready and not worker.busy and pending:
                    worker.index, worker.started = pending.pop(), time.perf_counter()
                    worker.conn.send(jobs[worker.index])
            done: dict[int, TrainingResult] = {}
            try:
                self._collect(jobs, done)
            except KeyboardInterrupt:  # the results already sent are kept, then it goes on
                self._drain(jobs, done)
                yield from sorted(done.items())
                raise
            yield from sorted(done.items())

    def _drain(self, jobs: Sequence[TrainJob], results: dict[int, TrainingResult]) -> None:
        """The results the busy workers have sent, without waiting for any other."""
        for worker in self._pool:
            if not (worker.ready and worker.busy):
                continue
            with contextlib.suppress(EOFError, OSError):
                message = self._receive(worker)
                if message is not None:
                    results[worker.index] = message[1]
                    worker.index = -1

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
                _, result, healthy = message
                results[worker.index] = result
                worker.index = -1
                if not healthy:  # what it ran may have left it damaged: a fresh one
                    self._replace(worker)
            elif elapsed > job.time_limit_s + job.plan.limits.grace_s:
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
        for worker in self._pool:  # ask all to leave first, so they leave together
            if not worker.busy:
                with contextlib.suppress(OSError, ValueError):
                    worker.conn.send(None)
        for worker in self._pool:
            worker.conn.close()
            worker.proc.join(timeout=0 if worker.busy else 5)
            if worker.proc.is_alive():
                worker.proc.kill()
                worker.proc.join(timeout=5)
        self._pool = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001, S110 - best effort at interpreter exit
            pass

"""Trainings as Ray tasks: one machine's cores, or a whole Ray cluster.

    rf-gym run --executor ray --ray-address HEAD_IP:6379   # an existing cluster
    rf-gym run --executor ray                              # a Ray instance on this machine

Each training is one Ray task asking for ``cpus_per_training`` CPUs (and one GPU when the
job's device is CUDA); Ray queues what the cluster cannot run yet. Results come back as they
finish; the core commits them in its own order, so the tree is the same as with the process
executor for the same seed. A task whose worker dies (a node lost, a process killed) is not
retried: its candidate fails with the reason and the search goes on. A training past its
time limit (:class:`~rf_gym.training.TrainingLimits`, plus its grace) is cancelled and fails
as a timeout.

Ray reuses its worker processes, so a Ray task never trains in its own process: it hands the
job to a one-worker :class:`~rf_gym.executors.process_executor.ProcessExecutor` that lives in
the Ray worker, and the training runs in that child under the same rules as with the process
executor: the job's address-space limit, the kill past its time limit, and a fresh child
after any training that may have damaged it. The child is spawned, not forked, so it holds
none of the Ray worker's connections, and Ray sees a lost worker at once.

Ray is an optional dependency (``pip install rf_gym[ray]``); this module imports it only
when an executor is built.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterator, Sequence
from typing import Any

from rf_gym.executors.base import Executor, TrainFn, TrainJob, failed_result, run_job
from rf_gym.training import TrainingLimits, TrainingResult, numerics

POLL_S = 0.5


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fails fast on a ``host:port`` nobody listens on (``ray.init`` would retry for
    minutes)."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except (OSError, ValueError) as exc:
        raise ConnectionError(f"could not reach the Ray cluster at {address!r}: {exc} (start "
                              "one with `ray start --head`, or leave --ray-address out to run "
                              "Ray on this machine)") from None


_local: dict[tuple[int, TrainFn], Executor] = {}
"""The Ray worker's own process executor, by process and training function."""


def _train_remote(train_fn: TrainFn, job: TrainJob) -> TrainingResult:
    """What runs in the Ray worker: the job, in a child process of its own (see above)."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    from rf_gym.executors.process_executor import ProcessExecutor

    key = (os.getpid(), train_fn)
    if key not in _local:  # spawned, so that it holds none of the Ray worker's sockets
        _local[key] = ProcessExecutor(workers=1, train_fn=_ByValue(train_fn),
                                      start_method="spawn")
    return _local[key].run([job])[0]


class _ByValue:
    """A training function that travels to a spawned child by value (Ray's cloudpickle), as
    it reached the Ray worker: a function defined in a driver's script pickles."""

    def __init__(self, fn: TrainFn) -> None:
        self.fn = fn

    def __call__(self, job: TrainJob) -> TrainingResult:
        return self.fn(job)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        from ray import cloudpickle

        return _unpickle_fn, (cloudpickle.dumps(self.fn),)


def _unpickle_fn(data: bytes) -> _ByValue:
    from ray import cloudpickle

    return _ByValue(cloudpickle.loads(data))


class RayExecutor(Executor):
    """Trainings as Ray tasks.

    Args:
        address: A running cluster's address (``host:port``, or ``"auto"``); None starts
            a Ray instance on this machine (``num_cpus`` CPUs), shut down on :meth:`close`.
        cpus_per_training: CPUs each training asks Ray for.
        num_cpus: CPUs of the instance started when ``address`` is None (default: all).
        limits: Replace every job's :class:`~rf_gym.training.TrainingLimits` (None: each
            job's own).
        train_fn: What runs a job (importable by Ray's workers).
    """

    name = "ray"

    @property
    def numerics(self) -> str:
        """A cluster's workers choose their own kernels (``native``); a Ray instance this
        process starts inherits its environment, pinned or not."""
        return numerics.mode() if self._owns else "native"

    def __init__(self, address: str | None = None, *, cpus_per_training: float = 1.0,
                 num_cpus: int | None = None, limits: TrainingLimits | None = None,
                 train_fn: TrainFn = run_job) -> None:
        try:
            import ray
        except ImportError:  # pragma: no cover - depends on the install
            raise ImportError("the ray executor needs Ray: pip install 'rf_gym[ray]'") from None
        if cpus_per_training <= 0:
            raise ValueError(f"cpus_per_training must be > 0, got {cpus_per_training}")
        self._ray = ray
        self._owns = not ray.is_initialized() and address is None
        if address not in (None, "auto", "local"):
            _check_reachable(address)
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "configure_logging": False}
            if address is None:
                kwargs["num_cpus"] = num_cpus
            try:
                ray.init(address=address, **kwargs)
            except ConnectionError as exc:
                raise ConnectionError(f"could not reach the Ray cluster at {address!r}: {exc}"
                                      ) from None
        self.address = address
        self.cpus_per_training, self.limits, self.train_fn = cpus_per_training, limits, train_fn
        self._remote = ray.remote(max_retries=0)(_train_remote)

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        ray = self._ray
        if self.limits is not None:
            jobs = [job.with_limits(self.limits) for job in jobs]
        queue = list(range(len(jobs)))[::-1]
        running: dict[Any, tuple[int, float]] = {}  # ref -> (job index, submitted at)
        while queue or running:
            while queue and len(running) < self.capacity():
                index = queue.pop()
                job = jobs[index]
                gpus = 1 if str(job.plan.device).startswith("cuda") else 0
                ref = self._remote.options(num_cpus=self.cpus_per_training,
                                           num_gpus=gpus).remote(self.train_fn, job)
                running[ref] = (index, time.perf_counter())
            ready, _ = ray.wait(list(running), num_returns=1, timeout=POLL_S)
            for ref in ready:
                index, submitted = running.pop(ref)
                yield index, self._result(ref, jobs[index], submitted)
            now = time.perf_counter()
            for ref, (index, submitted) in list(running.items()):
                job = jobs[index]
                # the child's own kill comes first; this is for a Ray worker that hangs
                if now - submitted > job.time_limit_s + 2 * job.plan.limits.grace_s:
                    ray.cancel(ref, force=True)
                    del running[ref]
                    yield index, failed_result(
                        job, f"timed out: no result {now - submitted:.0f} s after it started "
                        f"(the limit for {job.frames:,} frames is {job.time_limit_s:g} s); the "
                        "Ray task was cancelled", now - submitted, failure="timeout")

    def capacity(self) -> int:
        """Trainings sent to Ray at once: as many as the cluster's CPUs hold, so that each
        one's clock starts when it can run."""
        cpus = self._ray.cluster_resources().get("CPU", 1.0)
        return max(1, int(cpus // self.cpus_per_training))

    def _result(self, ref, job: TrainJob, started: float) -> TrainingResult:
        ray = self._ray
        try:
            return ray.get(ref)
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.LocalRayletDiedError) as exc:
            reason = f"the Ray worker running the training was lost ({type(exc).__name__})"
            return failed_result(job, reason, time.perf_counter() - started, failure="worker")
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            return failed_result(job, f"training crashed: {cause!r}",
                                 time.perf_counter() - started)
        except ray.exceptions.RayError as exc:
            return failed_result(job, f"the Ray task failed: {type(exc).__name__}: {exc}",
                                 time.perf_counter() - started, failure="worker")

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns = False

    def __repr__(self) -> str:
        return f"RayExecutor(address={self.address!r})"

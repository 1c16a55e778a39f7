"""The training cache: a training already done is never done again.

A training is keyed by everything that determines its result: the reward (the canonical form
of its code, a normalized AST, so formatting and comments do not matter; or ``native`` /
``sparse``), the task, the frames, the seed, the PPO configuration, the device, the logged
component names and rf_gym's version. Results are stored in SQLite (one row per training, in
WAL mode, so several processes can share the file) under the user's cache folder:
``RF_GYM_CACHE_DIR``, else ``$XDG_CACHE_HOME/rf_gym``, else ``~/.cache/rf_gym``.
:class:`CachedExecutor` puts the cache in front of any executor: a hit returns the stored
:class:`~rf_gym.training.TrainingResult`, a miss runs the job and stores its result (failed
results are not stored, so a fault outside the reward is retried next time).

>>> cache = TrainingCache(tmp_path)                         # doctest: +SKIP
>>> executor = CachedExecutor(ProcessExecutor(workers=2), cache)  # doctest: +SKIP
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import envs
from rf_gym.executors.base import Executor, ExecutorWrapper, TrainJob
from rf_gym.training import TrainingResult, combine_seeds, jsonio
from rf_gym.version import __version__

DB_NAME = "trainings.sqlite"
CACHE_ENV = "RF_GYM_CACHE_DIR"


def default_cache_dir() -> Path:
    """``RF_GYM_CACHE_DIR``, else ``$XDG_CACHE_HOME/rf_gym``, else ``~/.cache/rf_gym``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rf_gym"


def canonical_code(code: str) -> str:
    """The code's normalized AST (comments, blank lines and formatting do not count); the
    code itself when it does not parse."""
    try:
        tree = ast.parse(code)
    except SyntaxError:
        return code
    return ast.dump(tree, annotate_fields=False, include_attributes=False)


def job_key(job: TrainJob, numerics: str = "native") -> str:
    """A digest of everything that determines the job's result: its reward and its resolved
    plan (the frames and PPO settings the training runs with, the task's own filled in, so
    leaving a setting to the task and naming the task's value are one key); a training with
    pinned float kernels (``numerics="pinned"``) is another key than this machine's own."""
    reward = canonical_code(job.code) if job.code is not None else job.reward_source
    plan = job.plan
    seeds = plan.seeds
    stops = {k: getattr(plan, k) for k in ("eval_every", "stop_score", "max_train_seconds")
             if getattr(plan, k) is not None}
    record = {"reward": reward, "task": job.task_name, "frames": plan.frames, "seed": seeds[0],
              **({"seeds": list(seeds)} if len(seeds) > 1 else {}),
              "config": dataclasses.asdict(plan.ppo), "device": plan.device,
              "components": list(job.components), **stops,
              **({"checkpoints": list(plan.checkpoint_frames),
                  "prune_below": [list(p) for p in plan.prune_below]}
                 if plan.checkpoint_frames or plan.prune_below else {}),
              **({"numerics": numerics} if numerics != "native" else {}),
              "version": __version__}
    return hashlib.sha256(json.dumps(record, sort_keys=True, default=str).encode()).hexdigest()


@dataclasses.dataclass
class CacheStats:
    """Hits, misses and the training seconds the hits saved (their original wall times)."""

    hits: int = 0
    misses: int = 0
    seconds_saved: float = 0.0

    @property
    def hit_rate(self) -> float:
        return self.hits / max(self.hits + self.misses, 1)


class TrainingCache:
    """Training results in SQLite, keyed by :func:`job_key`.

    Args:
        folder: Where ``trainings.sqlite`` lives (default: :func:`default_cache_dir`).
    """

    def __init__(self, folder: str | Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else default_cache_dir()
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / DB_NAME
        self._db = sqlite3.connect(self.path, timeout=60, check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("CREATE TABLE IF NOT EXISTS trainings (key TEXT PRIMARY KEY, "
                         "result TEXT NOT NULL, stored REAL NOT NULL)")
        self._lock = threading.Lock()
        self.stats = CacheStats()

    def get(self, job: TrainJob, numerics: str = "native") -> TrainingResult | None:
        with self._lock:
            row = self._db.execute("SELECT result FROM trainings WHERE key = ?",
                                   (job_key(job, numerics),)).fetchone()
        if row is None:
            self.stats.misses += 1
            return None
        result = result_from_dict(json.loads(row[0]))
        self.stats.hits += 1
        self.stats.seconds_saved += result.wall_time
        return result

    def put(self, job: TrainJob, result: TrainingResult, numerics: str = "native") -> None:
        if not result.ok:
            return
        with self._lock, self._db:
            self._db.execute("INSERT OR REPLACE INTO trainings VALUES (?, ?, ?)",
                             (job_key(job, numerics), jsonio.dumps(result.to_dict()),
                              time.time()))

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM trainings").fetchone()[0])

    def close(self) -> None:
        self._db.close()


def _parts(job: TrainJob, result: TrainingResult) -> list[TrainingResult]:
    """The results to store for each of :func:`cache_units`'s units of ``job`` (a failed
    job stores nothing: its seeds stopped together, unfinished)."""
    units = cache_units(job)
    if len(units) == 1:
        return [result]
    if not result.ok:
        return [TrainingResult.failed(result.task, result.reward, result.error or "", s)
                for s in job.training_seeds]
    return result.per_seed()


def result_from_dict(record: dict) -> TrainingResult:
    """The inverse of :meth:`TrainingResult.to_dict`."""
    return TrainingResult.from_dict(record)


def cache_units(job: TrainJob) -> list[TrainJob]:
    """The jobs a job is stored as: one per seed (a seed of a k-seed job trains exactly as a
    one-seed job with that seed, so either reuses the other), or the job itself when a pruner
    stops all its seeds together on their mean."""
    seeds = job.training_seeds
    if len(seeds) == 1 or job.plan.prune_below:
        return [job]
    return [job.with_seeds([s]) for s in seeds]


class CachedExecutor(ExecutorWrapper):
    """An executor that answers from a :class:`TrainingCache` where it can: seed by seed,
    so a k-seed job trains only the seeds not already stored (:func:`cache_units`).

    Args:
        inner: Runs the jobs the cache does not hold.
        cache: The cache.
    """

    def __init__(self, inner: Executor, cache: TrainingCache) -> None:
        if inner.simulated:
            raise ValueError(f"{inner!r} does not train (its results are predictions); they "
                             "must not enter the training cache")
        super().__init__(inner)
        self.cache = cache

    def run_iter(self, jobs: Sequence[TrainJob]) -> Iterator[tuple[int, TrainingResult]]:
        numerics = self.inner.numerics
        stored: list[dict[int, TrainingResult]] = []
        missing: list[tuple[int, TrainJob]] = []
        for index, job in enumerate(jobs):
            units = cache_units(job)
            hits = {}
            for unit in units:
                hit = self.cache.get(unit, numerics)
                if hit is not None:
                    hits[unit.seed] = hit
            stored.append(hits)
            if len(hits) == len(units):
                yield index, self._whole(job, hits)
            else:
                todo = [u.seed for u in units if u.seed not in hits]
                missing.append((index, job if len(units) == 1 else job.with_seeds(todo)))
        for k, result in self.inner.run_iter([job for _, job in missing]):
            index, job = missing[k]
            for unit, part in zip(cache_units(job), _parts(job, result), strict=True):
                self.cache.put(unit, part, numerics)
                stored[index][unit.seed] = part
            if not result.ok:
                yield index, result
            else:
                yield index, self._whole(jobs[index], stored[index])

    @staticmethod
    def _whole(job: TrainJob, parts: dict[int, TrainingResult]) -> TrainingResult:
        units = cache_units(job)
        if len(units) == 1:
            return parts[units[0].seed]
        spec = envs.make_task(job.task)
        results = [parts[s] for s in job.training_seeds]
        return combine_seeds(results, spec.scale_score)

    def close(self) -> None:
        self.inner.close()
        self.cache.close()

    def __repr__(self) -> str:
        return f"CachedExecutor({self.inner!r}, {self.cache.path})"

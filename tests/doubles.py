"""Test doubles. Never used for any reported number.

``fake_train`` stands in for a PPO training in search-logic tests: it returns a score that is
a deterministic function of the reward code (so the same code always scores the same, and
different codes score differently), with curves of the shape the real trainer produces.
"""

from __future__ import annotations

import functools
import hashlib

import envs
from rf_gym import TrainJob
from rf_gym.training import TrainingResult, combine_seeds

FAKE_FRAMES = 1000


def code_score(code: str) -> float:
    """A scaled score in [0, 1) from the code's hash."""
    digest = hashlib.sha256(code.encode()).digest()
    return int.from_bytes(digest[:4], "little") / 2**32


def _seed_by_seed(one_seed):
    """A double that trains a k-seed job as the trainer does: each seed as its own one-seed
    job, the results combined."""
    @functools.wraps(one_seed)  # its name too, so a worker process unpickles it
    def train(job: TrainJob) -> TrainingResult:
        if len(job.training_seeds) == 1:
            return one_seed(job)
        parts = [one_seed(job.with_seeds([s])) for s in job.training_seeds]
        return combine_seeds(parts, envs.make_task(job.task).scale_score)

    return train


@_seed_by_seed
def fake_train(job: TrainJob) -> TrainingResult:
    task = envs.make_task(job.task)
    if job.code is not None and "FAIL_TRAINING" in job.code:
        return TrainingResult.failed(task.name, "program", "training crashed: injected failure",
                                     job.seed)
    scaled = code_score(job.code or job.reward_source)
    low, high = task.score_range
    score = low + scaled * (high - low)
    curves = {"score": [(FAKE_FRAMES // 2, score / 2), (FAKE_FRAMES, score)],
              "reward": [(FAKE_FRAMES // 2, 0.1), (FAKE_FRAMES, 0.2)],
              "episode_length": [(FAKE_FRAMES, float(task.episode_length))]}
    return TrainingResult(task.name, "program", True, score, scaled, [score], curves,
                          FAKE_FRAMES, 0.0, job.seed, None, task.score_name)


@_seed_by_seed
def noisy_train(job: TrainJob) -> TrainingResult:
    """Like :func:`fake_train`, but the score also depends on the seed (as a real training's
    does), for re-evaluation tests."""
    result = fake_train(job)
    if not result.ok:
        return result
    task = envs.make_task(job.task)
    scaled = code_score(f"{job.code or job.reward_source}|{job.seed}")
    low, high = task.score_range
    result.score, result.scaled_score = low + scaled * (high - low), scaled
    result.eval_scores = [result.score]
    return result


seeded_train = noisy_train
"""The seed-aware double of the seeds tests: each seed of a job scores differently."""


def sleepy_train(job: TrainJob) -> TrainingResult:
    """Hangs (for executor time-limit tests)."""
    import time

    time.sleep(600)
    return fake_train(job)


def crashing_train(job: TrainJob) -> TrainingResult:
    """Kills its own process (for executor crash tests)."""
    import os
    import signal

    os.kill(os.getpid(), signal.SIGKILL)
    return fake_train(job)


def hungry_train(job: TrainJob) -> TrainingResult:
    """Allocates past any sane memory limit."""
    blocks = []
    while True:
        blocks.append(bytearray(256 * 1024 * 1024))


def scripted_train(job: TrainJob) -> TrainingResult:
    """Misbehaves as the code asks: ``HANG``, ``CRASH``, ``EAT_MEMORY``, ``RAISE``; else fakes."""
    code = job.code or ""
    if "HANG" in code:
        return sleepy_train(job)
    if "CRASH" in code:
        return crashing_train(job)
    if "EAT_MEMORY" in code:
        return hungry_train(job)
    if "RAISE" in code:
        raise RuntimeError("injected error")
    return fake_train(job)


def numerics_probe(job: TrainJob) -> TrainingResult:
    """No training: reports, as curves, how the worker process chose its float kernels."""
    import torch

    from rf_gym.training import numerics

    capability = torch.backends.cpu.get_cpu_capability()
    curves = {"pinned": [(1, float(numerics.is_pinned()))],
              "default_kernels": [(1, float(capability == "DEFAULT"))]}
    return TrainingResult(job.task_name, "program", True, 0.0, 0.0, [0.0], curves, 1, 0.0,
                          job.seed)

"""Executors: results in order, and crashes, hangs and memory blow-ups become failed results."""

from __future__ import annotations

import pytest
from doubles import code_score, fake_train, scripted_train

from rf_gym import InlineExecutor, ProcessExecutor, TrainJob
from rf_gym.training import TrainingLimits, TrainingPlan


def jobs(n):
    return [TrainJob("cartpole-swingup", f"code {i}", TrainingPlan(100, seeds=(i,)), job_id=i)
            for i in range(n)]


def test_inline_executor_runs_in_order():
    results = InlineExecutor(fake_train).run(jobs(3))
    assert [r.scaled_score for r in results] == [code_score(f"code {i}") for i in range(3)]


def test_process_executor_parallel_results_in_job_order():
    with ProcessExecutor(workers=2, train_fn=fake_train) as ex:
        results = ex.run(jobs(5))
        again = ex.run(jobs(2))
    assert [r.scaled_score for r in results] == [code_score(f"code {i}") for i in range(5)]
    assert [r.seed for r in again] == [0, 1]


def test_failures_become_failed_results_and_the_others_go_on():
    codes = ["good 0", "HANG", "good 1", "CRASH", "RAISE", "good 2"]
    batch = [TrainJob("cartpole-swingup", c, TrainingPlan(100, seeds=(i,)), job_id=i)
             for i, c in enumerate(codes)]  # trained as 128 frames: 2 steps of 64 copies
    limits = TrainingLimits(base_s=3.0, seconds_per_frame=0.01, grace_s=0.5,
                            base_memory_mb=None)  # 128 frames: 4.28 s
    with ProcessExecutor(workers=2, limits=limits, train_fn=scripted_train) as ex:
        results = ex.run(batch)
        after = ex.run(jobs(2))
    assert [r.ok for r in results] == [True, False, True, False, False, True]
    assert "the limit for 128 frames is 4.28 s" in results[1].error
    assert 4.5 <= results[1].wall_time < 7.0
    assert "killed by signal 9" in results[3].error
    assert "injected error" in results[4].error
    assert results[5].scaled_score == code_score("good 2")
    assert all(r.ok for r in after)


def test_memory_limit_stops_a_hungry_training():
    job = TrainJob("cartpole-swingup", "EAT_MEMORY", TrainingPlan(100))
    limits = TrainingLimits(base_memory_mb=1024, memory_kib_per_batch_frame=0)
    with ProcessExecutor(workers=1, limits=limits, train_fn=scripted_train) as ex:
        (result,) = ex.run([job])
        (after,) = ex.run(jobs(1))  # the limit was the job's: the worker's next job runs
    assert not result.ok and result.failure == "memory"
    assert "out of memory (limit 1024 MiB" in result.error
    assert after.ok


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="workers must be >= 1"):
        ProcessExecutor(workers=-1)
    with pytest.raises(ValueError, match="TrainingLimits.base_s must be > 0"):
        TrainingLimits(base_s=0)
    with pytest.raises(TypeError, match="limits must be a TrainingLimits"):
        ProcessExecutor(limits=60)

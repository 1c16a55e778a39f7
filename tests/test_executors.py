"""Executors: results in order, and crashes, hangs and memory blow-ups become failed results."""

from __future__ import annotations

import pytest
from doubles import code_score, fake_train, scripted_train

from rf_gym import InlineExecutor, ProcessExecutor, TrainJob


def jobs(n):
    return [TrainJob("cartpole-swingup", f"code {i}", 100, seed=i, job_id=i) for i in range(n)]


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
    batch = [TrainJob("cartpole-swingup", c, 100, seed=i, job_id=i) for i, c in enumerate(codes)]
    with ProcessExecutor(workers=2, time_limit_s=4.0, memory_mb=None,
                         train_fn=scripted_train) as ex:
        results = ex.run(batch)
        after = ex.run(jobs(2))
    assert [r.ok for r in results] == [True, False, True, False, False, True]
    assert "timed out after 4 s" in results[1].error
    assert "killed by signal 9" in results[3].error
    assert "injected error" in results[4].error
    assert results[5].scaled_score == code_score("good 2")
    assert all(r.ok for r in after)


def test_memory_limit_stops_a_hungry_training():
    job = TrainJob("cartpole-swingup", "EAT_MEMORY", 100, seed=0)
    with ProcessExecutor(workers=1, memory_mb=3072, train_fn=scripted_train) as ex:
        (result,) = ex.run([job])
    assert not result.ok and "out of memory" in result.error


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="workers must be >= 1"):
        ProcessExecutor(workers=-1)
    with pytest.raises(ValueError, match="time_limit_s must be > 0"):
        ProcessExecutor(time_limit_s=0)

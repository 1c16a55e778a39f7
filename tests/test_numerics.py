"""Pinned float kernels: workers started with them, the search process restarted with them,
records that say which ran, and a cache that keeps the two apart. (That a pinned training
gives the same floats whatever CPU the environment imitates is in ``test_golden_trees``.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from doubles import numerics_probe

import rf_gym
from rf_gym import ConfigError, ProcessExecutor, SearchTree, TrainJob
from rf_gym.executors.cache import CachedExecutor, TrainingCache, job_key
from rf_gym.training import TrainingPlan, numerics

JOB = TrainJob("cartpole-swingup", None, TrainingPlan(256), reward_source="native")


def test_the_pinned_environment_names_every_kernel_choice_it_pins():
    env = numerics.pinned_environ({"PATH": "/bin", "MKL_CBWR": "AVX2"})
    assert env["PATH"] == "/bin" and env["MKL_CBWR"] == "COMPATIBLE"
    assert env[numerics.MARKER] == "pinned"
    assert set(numerics.PINNED_ENV) >= {"ATEN_CPU_CAPABILITY", "MKL_CBWR", "OPENBLAS_CORETYPE",
                                        "NPY_DISABLE_CPU_FEATURES", "GLIBC_TUNABLES"}
    assert not numerics.is_pinned() and numerics.mode() == "native"  # the test process


def test_reproducible_workers_start_pinned_and_say_so():
    with ProcessExecutor(workers=1, reproducible=True, train_fn=numerics_probe) as executor:
        (result,) = executor.run([JOB])
        assert executor.numerics == "pinned"
    assert result.curves["pinned"] == [(1, 1.0)]
    assert result.curves["default_kernels"] == [(1, 1.0)]
    with ProcessExecutor(workers=1, train_fn=numerics_probe) as executor:
        (native,) = executor.run([JOB])
        assert executor.numerics == "native"
    assert native.curves["pinned"] == [(1, 0.0)]
    assert os.environ.get(numerics.MARKER) is None  # this process's environment is as it was


def test_a_forked_worker_cannot_be_reproducible_in_an_unpinned_process():
    with pytest.raises(ValueError, match="keeps its parent's kernels"):
        ProcessExecutor(workers=1, reproducible=True, start_method="fork")


def test_reproducible_needs_the_process_executor():
    with pytest.raises(ConfigError, match="reproducible=True with executor='inline'"):
        rf_gym.parallel_env(task="cartpole-swingup", budget=2, executor="inline",
                            reproducible=True)


def test_pinned_and_native_trainings_are_cached_apart(tmp_path):
    assert job_key(JOB) != job_key(JOB, "pinned")
    assert job_key(JOB) == job_key(JOB, "native")  # native keys are what they always were
    cache = TrainingCache(tmp_path)
    inner = ProcessExecutor(workers=1, reproducible=True, train_fn=numerics_probe)
    with CachedExecutor(inner, cache) as executor:
        executor.run([JOB])
        assert executor.numerics == "pinned"
        assert cache.get(JOB, "pinned") is not None and cache.get(JOB) is None


def test_wrappers_forward_progress_and_attributes_to_the_executor_that_trains(tmp_path):
    inner = ProcessExecutor(workers=1, train_fn=numerics_probe)
    with CachedExecutor(inner, TrainingCache(tmp_path)) as executor:
        executor.progress = print
        assert inner.progress is print
        assert (executor.workers, executor.name, executor.reproducible) == (1, "process", False)


def test_closing_forked_workers_takes_no_join_timeout():
    executor = ProcessExecutor(workers=2, train_fn=numerics_probe)
    executor.run([JOB, JOB])
    start = time.perf_counter()
    executor.close()
    assert time.perf_counter() - start < 2.0  # each worker used to wait out a 5-s join


def test_rf_gym_run_reproducible_restarts_itself_pinned_and_records_it(tmp_path):
    out = tmp_path / "run"
    command = [sys.executable, "-m", "rf_gym.lab.cli", "run", "--task", "cartpole-swingup",
               "--agent", "random", "--budget", "2", "--slots", "2", "--frames-per-candidate",
               "1024", "--workers", "1", "--reeval-seeds", "0", "--no-report", "--no-cache",
               "--no-progress", "--run-dir", str(out), "--reproducible"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    settings = SearchTree.load(out).settings
    assert settings["numerics"] == {"trainings": "pinned", "search": "pinned"}
    assert json.loads((out / "summary.json").read_text())["candidates"] == 2


def test_rf_gym_pinned_runs_a_command_pinned_and_refuses_a_missing_one():
    probe = "from rf_gym.training import numerics; print(numerics.mode())"
    done = subprocess.run([sys.executable, "-m", "rf_gym.lab.cli", "pinned", "--",
                           sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "pinned", done.stderr
    missing = subprocess.run([sys.executable, "-m", "rf_gym.lab.cli", "pinned", "--",
                              "no-such-command-here"], capture_output=True, text=True,
                             timeout=120)
    assert missing.returncode == 2 and missing.stderr.startswith("error: cannot run")


def test_inline_trainings_are_reproducible_in_a_process_started_pinned():
    probe = ("import rf_gym\n"
             "env = rf_gym.parallel_env(task='cartpole-swingup', budget=2, executor='inline',"
             " reproducible=True)\n"
             "env.reset(seed=0)\n"
             "print(env.tree.settings['numerics'])\n")
    done = subprocess.run([sys.executable, "-m", "rf_gym.lab.cli", "pinned", "--",
                           sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "{'trainings': 'pinned', 'search': 'pinned'}"

"""The sandbox's rules against a second round of attacks: damaged workers, deadlines that
candidate code tries to outlive, text it sizes, and values that depend on the process.

Each test tries to break one rule of ``docs/sandbox.md`` with several variants; real
trainings and real worker processes throughout, except where a test says it uses a double.
"""

from __future__ import annotations

import sys
import threading
import time
import types

import pytest

import envs
from rf_gym import ProcessExecutor, TrainJob
from rf_gym.executors.base import run_job
from rf_gym.reward import RewardCodeError, RewardProgram, compile_reward
from rf_gym.training import PPOConfig, TrainingLimits, train

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from sandbox_helpers import TASK, body, inputs  # noqa: E402

CARTPOLE = "cartpole-balance"
SMALL = PPOConfig(num_envs=8, frames_per_batch=256, minibatch_size=128, epochs=1,
                  eval_episodes=2)
RETURN = "return state['height'], {}"


def cartpole_reward(*lines: str, prelude: str = "") -> str:
    inner = "".join(f"    {line}\n" for line in lines)
    return (f"import torch\n{prelude}\ndef compute_reward(state, action):\n"
            f"    u = state['pole_angle_cos']\n{inner}    return u, {{'u': u}}\n")


GOOD = cartpole_reward()
# Fills the address space with tensors it keeps, swallows the MemoryError, and goes on:
# only from its 20th call on, so the smoke test passes it.
HOARDER = cartpole_reward(
    "hoard.append(None)",
    "if len(hoard) == 20:",
    "    try:",
    "        while True:",
    "            hoard.append(torch.ones(2 ** 22))",
    "    except Exception:",
    "        pass", prelude="hoard = []\n")
RAISES_LATER = cartpole_reward("calls[0] += 1", "if calls[0] > 20:",
                               "    raise ValueError('late')", prelude="calls = [0]\n")


def job(code: str, seed: int = 0, **limits) -> TrainJob:
    components = compile_reward(code, envs.make_task(CARTPOLE)).component_names
    return TrainJob(CARTPOLE, code, 1024, seed=seed, config=SMALL, components=components,
                    limits=TrainingLimits(**limits) if limits else TrainingLimits())


def worker_pid(executor: ProcessExecutor) -> int:
    return executor._pool[0].proc.pid


# ------------------------------------------------------------------ a damaged worker
@pytest.mark.parametrize("bad", [HOARDER, RAISES_LATER], ids=["hoards_memory", "raises"])
def test_a_worker_whose_training_failed_is_replaced_and_the_next_job_trains(bad):
    with ProcessExecutor(workers=1) as executor:
        pid = worker_pid(executor)
        (first,) = executor.run([job(bad, base_memory_mb=256)])
        replaced = worker_pid(executor) != pid
        (after,) = executor.run([job(GOOD, base_memory_mb=256)])
        assert after.ok, after.error
        assert replaced or first.ok


def test_a_worker_proven_healthy_by_an_ok_training_is_kept():
    """Its first job warms it up first: the candidate's training then imports nothing, and
    the worker is kept."""
    with ProcessExecutor(workers=1) as executor:
        first = executor.run([job(GOOD)])[0]
        pid = worker_pid(executor)
        second = executor.run([job(GOOD, seed=1)])[0]
        assert first.ok and second.ok
        assert worker_pid(executor) == pid


def _imports_a_module(job: TrainJob):
    """A double of a training of candidate code during which a module is imported (what a
    lazy import under candidate code looks like); it then trains for real."""
    if job.code is not None:
        sys.modules[f"lazily_imported_{job.seed}"] = types.ModuleType("lazily_imported")
    return run_job(job)


def test_a_worker_that_imported_a_module_while_candidate_code_was_loaded_is_replaced():
    with ProcessExecutor(workers=1, train_fn=_imports_a_module) as executor:
        first = executor.run([job(GOOD)])[0]
        pid = worker_pid(executor)
        second = executor.run([job(GOOD, seed=1)])[0]
        assert first.ok and second.ok
        assert worker_pid(executor) != pid


# ------------------------------------------------------------------ deadlines
ESCAPES = {
    "finally_recursion": ["def f(n):", "    try:", "        return f(n + 1)",
                          "    finally:", "        f(n + 1)", "f(0)"],
    "handler_recursion": ["def f(n):", "    try:", "        return f(n + 1)",
                          "    except Exception:", "        return f(n + 1)", "f(0)"],
    "nested_finally": ["def f(n):", "    try:", "        try:", "            return f(n + 1)",
                       "        finally:", "            f(n + 1)", "    finally:",
                       "        f(n + 2)", "f(0)"],
    "lambda_tree": ["g = lambda n: n and (g(n - 1) + g(n - 1) + 1)", "g(60)"],
    "sort_key_finally": ["def k(i):", "    try:", "        return k(i)", "    finally:",
                         "        return k(i)", "sorted(range(100), key=k)"],
    "method_finally": ["class A:", "    def m(self, n):", "        try:",
                       "            return self.m(n + 1)", "        finally:",
                       "            self.m(n + 1)", "A().m(0)"],
}


def _call_with_limit(code: str, limit_s: float) -> tuple[RewardCodeError, float]:
    program = RewardProgram(code, TASK.name, tuple(TASK.state_variables), TASK.action_dim,
                            instantiate=False)
    program.call_limit_s = limit_s
    start = time.monotonic()
    with pytest.raises(RewardCodeError) as info:
        program(*inputs())
    return info.value, time.monotonic() - start


@pytest.mark.parametrize("thread", ["main", "other"])
@pytest.mark.parametrize("name", sorted(ESCAPES))
def test_no_finally_block_handler_or_recursion_outlives_the_call_deadline(name, thread):
    code = body(*ESCAPES[name], RETURN)
    outcome: list = []
    if thread == "main":
        outcome.append(_call_with_limit(code, 0.5))
    else:  # a Ray task's thread, or any other: the deadline holds there too
        worker = threading.Thread(target=lambda: outcome.append(_call_with_limit(code, 0.5)))
        worker.start()
        worker.join(30)
    error, seconds = outcome[0]
    assert error.kind == "timeout" and "ran past its limit of 0.5 s" in str(error), str(error)
    assert seconds < 4.0, seconds


FINALLY_AT_BATCH = cartpole_reward(
    "calls[0] += 1", "if calls[0] > 20:", "    f(0)",
    prelude="calls = [0]\ndef f(n):\n    try:\n        return f(n + 1)\n    finally:\n"
            "        f(n + 1)\n")


def test_an_in_process_training_ends_at_the_call_deadline():
    program = compile_reward(FINALLY_AT_BATCH, envs.make_task(CARTPOLE))
    start = time.monotonic()
    result = train(CARTPOLE, program, frames=1024, config=SMALL,
                   limits=TrainingLimits(call_s=1.0))
    assert not result.ok and "ran past its limit of 1 s" in result.error, result.error
    assert time.monotonic() - start < 15


def test_an_in_process_training_ends_at_its_own_time_limit_inside_a_call():
    """A call limit longer than the whole training's: the training's end stops the call."""
    program = compile_reward(FINALLY_AT_BATCH, envs.make_task(CARTPOLE))
    limits = TrainingLimits(base_s=3.0, seconds_per_frame=0.0, call_s=600.0)
    start = time.monotonic()
    result = train(CARTPOLE, program, frames=1024, config=SMALL, limits=limits)
    assert not result.ok and "the end of its training's time limit" in result.error
    assert time.monotonic() - start < 15


def test_a_process_executor_training_ends_at_the_call_deadline():
    start = time.monotonic()
    with ProcessExecutor(workers=1) as executor:
        (result,) = executor.run([job(FINALLY_AT_BATCH, call_s=1.0)])
    assert not result.ok and "ran past its limit of 1 s" in result.error, result.error
    assert time.monotonic() - start < 30

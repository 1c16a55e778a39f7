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
from rf_gym.training import PPOConfig, TrainingLimits, TrainingPlan, train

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
    plan = TrainingPlan(1024, seeds=(seed,), ppo=SMALL, limits=TrainingLimits(**limits))
    return TrainJob(CARTPOLE, code, plan, components=components)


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
    result = train(CARTPOLE, program,
                   TrainingPlan(frames=1024, ppo=SMALL, limits=TrainingLimits(call_s=1.0)))
    assert not result.ok and "ran past its limit of 1 s" in result.error, result.error
    assert time.monotonic() - start < 15


def test_an_in_process_training_ends_at_its_own_time_limit_inside_a_call():
    """A call limit longer than the whole training's: the training's end stops the call."""
    program = compile_reward(FINALLY_AT_BATCH, envs.make_task(CARTPOLE))
    limits = TrainingLimits(base_s=3.0, seconds_per_frame=0.0, call_s=600.0)
    start = time.monotonic()
    result = train(CARTPOLE, program, TrainingPlan(frames=1024, ppo=SMALL, limits=limits))
    assert not result.ok and "the end of its training's time limit" in result.error
    assert time.monotonic() - start < 15


def test_a_process_executor_training_ends_at_the_call_deadline():
    start = time.monotonic()
    with ProcessExecutor(workers=1) as executor:
        (result,) = executor.run([job(FINALLY_AT_BATCH, call_s=1.0)])
    assert not result.ok and "ran past its limit of 1 s" in result.error, result.error
    assert time.monotonic() - start < 30


# ------------------------------------------------------------------ hash order, addresses
PROCESS_DEPENDENT = '''
class Holder:
    pass

def describe(s, fn, obj):
    a, b, *rest = s
    parts = [str(list(s)), str(tuple(s)), str(s), repr(s), ",".join(s), str([*s]),
             str(sorted(s, key=len)), min(s, key=len), max(s, key=len), a + b,
             str(list(enumerate(s))), str(list(zip(s, s))), str(list(map(len, s))),
             str(dict(zip(s, s))), str(s - {"eta"}), "%s" % (s,), "%r" % (obj,), f"{s}",
             f"{s!r}", f"{fn}", "{}".format(s), "{!r}".format(fn), repr(fn), str(obj),
             ascii(obj), format(obj), str([s, (s,)])]
    return "|".join(parts)

def compute_reward(state, action):
    s = {"alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota"}
    text = describe(s, compute_reward, Holder())
    code = 0
    for i, c in enumerate(text):
        code = (code * 31 + ord(c)) % 1000003
    return state["height"] * 0.0 + float(code), {}
'''

_PROBE = r'''
import sys
sys.path.insert(0, sys.argv[1])
from sandbox_helpers import TASK, inputs
from rf_gym.reward import RewardProgram
code = sys.argv[2]
namespace = {}
exec(compile(code, "<plain>", "exec"), namespace)   # plain Python: what the rule must hide
s = {"alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota"}
plain = namespace["describe"](s, namespace["compute_reward"], namespace["Holder"]())
sandboxed = [float(RewardProgram(code, TASK.name, tuple(TASK.state_variables),
                                 TASK.action_dim)(*inputs())[0][0]) for _ in range(2)]
print(hash(plain), sandboxed[0], sandboxed[1])
'''


def test_reward_code_sees_no_hash_order_and_no_addresses():
    """The same program under four hash seeds, twice per process: plain Python gives four
    texts (the test can fail), the sandbox one reward."""
    import os
    import subprocess

    here = os.path.dirname(__file__)
    outputs = []
    for seed in range(4):
        run = subprocess.run([sys.executable, "-c", _PROBE, here, PROCESS_DEPENDENT],
                             capture_output=True, text=True, timeout=120,
                             env={**os.environ, "PYTHONHASHSEED": str(seed)})
        assert run.returncode == 0, run.stderr[-2000:]
        outputs.append(run.stdout.split())
    assert len({plain for plain, _, _ in outputs}) > 1, "plain Python showed no process state"
    rewards = {value for _, *values in outputs for value in values}
    assert len(rewards) == 1, rewards


@pytest.mark.parametrize("line", ["s = {Holder(), Holder()}", "s = {lambda: 1, lambda: 2}"])
def test_a_set_of_objects_told_apart_only_by_identity_is_refused_when_ordered(line):
    code = ("class Holder:\n    pass\n\n" + body(line, "t = list(s)", RETURN))
    error, _ = _call_with_limit(code, 5.0)
    assert error.kind == "runtime" and "a set holds two items shown as" in str(error)


# ------------------------------------------------------------------ one long C-level op
@pytest.mark.parametrize("lines", [
    ["x = 7 ** (10 ** 7)"], ["x = pow(7, 10 ** 7)"], ["x = math.factorial(10 ** 6)"],
    ["x = math.comb(10 ** 6, 5 * 10 ** 5)"], ["x = math.perm(10 ** 6, 10 ** 5)"],
    ["x = math.prod(range(1, 10 ** 5))"], ["x = 3", "for _ in range(40):", "    x *= x"],
    ["x = 1 << 10 ** 9"], ["x = [0] * 10 ** 9"], ["x = 'a' * 10 ** 9"], ["x = 10 ** 9 * (1,)"],
], ids=lambda lines: lines[-1].strip())
def test_no_single_operation_runs_longer_than_a_deadline_can_stop(lines):
    """The deadline cannot interrupt C code: its size is worked out before it runs."""
    error, seconds = _call_with_limit(body(*lines, RETURN), 0.5)
    assert error.kind == "memory" and seconds < 1.0, (str(error), seconds)


def test_ordinary_arithmetic_is_unchanged():
    code = body("a = 2 ** 10 + pow(3, 4) + (1 << 5) + math.factorial(10) + math.prod([2, 3])",
                "b = [0.5] * 3 + list('ab' * 2)", "h = state['height'] ** 2 * 0.5",
                "h *= 2", "return h + a + len(b), {}")
    program = RewardProgram(code, TASK.name, tuple(TASK.state_variables), TASK.action_dim)
    state, action = inputs()
    reward, _ = program(state, action)
    expected = state["height"] ** 2 * 0.5 * 2 + 1024 + 81 + 32 + 3628800 + 6 + 7
    assert torch_allclose(reward, expected)


def torch_allclose(a, b) -> bool:
    import torch

    return bool(torch.allclose(a, b.to(a.dtype)))


@pytest.mark.parametrize("lines", [
    ["l = [0] * 1000", "for _ in range(30):", "    l = l + l"],
    ["s = 'ab' * 1000", "for _ in range(30):", "    s += s"],
], ids=["list_doubling", "str_doubling"])
def test_a_sequence_doubled_past_the_cap_is_refused_before_it_is_made(lines):
    error, seconds = _call_with_limit(body(*lines, RETURN), 0.5)
    assert error.kind == "memory" and "joining sequences" in str(error), str(error)
    assert seconds < 1.0

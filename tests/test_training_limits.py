"""Hostile reward code inside real trainings, and the limits that bound every training.

Each hostile reward passes the smoke test (it misbehaves only later, or only at the
training's batch size) and must end its own training within a bound, with a clear error in
the node's feedback, while the search goes on. The limits are measured against real
trainings of every built-in task.
"""

from __future__ import annotations

import os
import time

import pytest

import envs
import rf_gym
from rf_gym import ProcessExecutor, TrainJob
from rf_gym.designers import ProgrammaticDesigner
from rf_gym.reward import compile_reward
from rf_gym.training import DEFAULT_LIMITS, PPOConfig, TrainingLimits, TrainingPlan, train

SMALL = PPOConfig(num_envs=8, frames_per_batch=256, minibatch_size=128, epochs=1,
                  eval_episodes=2)
TASK = "cartpole-balance"


def reward(*body: str, prelude: str = "") -> str:
    lines = "\n".join(f"    {line}" for line in body)
    return f"import torch\n{prelude}\ndef compute_reward(state, action):\n{lines}\n"


UPRIGHT = 'upright = state["pole_angle_cos"]'
LATE = "calls = [0]\n"  # module state: counts the calls of this program instance

HOSTILE = {
    "nan_later": (reward("calls[0] += 1", UPRIGHT,
                         "if calls[0] > 100:",
                         "    upright = upright * float('nan')",
                         "return upright, {'upright': upright}", prelude=LATE),
                  "reward_runtime", "reward contains NaN or inf"),
    "raises_later": (reward("calls[0] += 1", UPRIGHT,
                            "if calls[0] > 100:",
                            "    raise ValueError('the state went somewhere new')",
                            "return upright, {'upright': upright}", prelude=LATE),
                     "reward_runtime", "line 8: raise ValueError"),
    "renames_components": (reward("calls[0] += 1", UPRIGHT,
                                  "name = 'upright' if calls[0] < 100 else 'tilt'",
                                  "return upright, {name: upright}", prelude=LATE),
                           "reward_runtime", "returned the components ['tilt']"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_reward_that_breaks_later_fails_its_training_with_the_reason(name):
    code, failure, text = HOSTILE[name]
    program = compile_reward(code, envs.make_task(TASK))  # the smoke test passes
    result = train(TASK, program, TrainingPlan(frames=4096, seeds=(0,), ppo=SMALL))
    assert not result.ok and result.failure == failure
    assert text in result.error and "in training, after 8" in result.error  # call 101: 808
    assert result.feedback.startswith("The reward function failed during training")
    assert text in result.feedback


def test_reward_slow_only_at_training_batch_size_is_stopped_by_its_time_share():
    # cheap in the smoke test's batch, a Python loop over each copy at the training's
    slow = reward(UPRIGHT, "total = upright * 0.0",
                  "if upright.shape[0] > 8:",
                  "    for i in range(upright.shape[0]):",
                  "        for j in range(300):",
                  "            total = total + torch.cos(upright) * 0.0",
                  "return upright + total, {}")
    program = compile_reward(slow, envs.make_task(TASK))
    limits = TrainingLimits(reward_floor_s=1.0)
    cfg = PPOConfig(num_envs=16, frames_per_batch=512, minibatch_size=256, epochs=1)
    start = time.perf_counter()
    result = train(TASK, program, TrainingPlan(frames=100_000, seeds=(0,), ppo=cfg, limits=limits))
    assert not result.ok and result.failure == "reward_runtime"
    assert "too slow at the training's batch size" in result.error
    assert time.perf_counter() - start < 30  # 100k frames of it would take many minutes


def test_one_slow_call_is_interrupted_at_its_line():
    slow = reward(UPRIGHT, "total = upright * 0.0",
                  "for j in range(20000):",
                  "    total = total + upright * 0.0",
                  "return upright + total, {}")
    program = compile_reward(slow, envs.make_task(TASK))
    result = train(TASK, program, TrainingPlan(frames=4096, seeds=(0,), ppo=SMALL,
                                               limits=TrainingLimits(call_s=0.01)))
    assert not result.ok and result.failure == "reward_runtime"
    assert "one call of compute_reward ran past its limit of 0.01 s" in result.error
    assert "line 6: for j in range(20000):" in result.error  # the loop's next count stops it


def test_a_construct_the_loop_budget_does_not_count_is_interrupted_too():
    """sorted(key=...) calls candidate code a million times without a loop: only the
    per-call deadline stops it, mid-call."""
    slow = reward(UPRIGHT, "n = 10 ** 6 if upright.shape[0] > 8 else 1",
                  "keys = sorted(range(n), key=lambda i: math.sin(i) * math.cos(i) * i)",
                  "return upright, {}")
    program = compile_reward(slow, envs.make_task(TASK))
    cfg = PPOConfig(num_envs=16, frames_per_batch=512, minibatch_size=256, epochs=1)
    start = time.perf_counter()
    result = train(TASK, program, TrainingPlan(frames=4096, seeds=(0,), ppo=cfg,
                                               limits=TrainingLimits(call_s=0.05)))
    assert not result.ok and "ran past its limit of 0.05 s" in result.error, result.error
    assert time.perf_counter() - start < 10


def test_training_past_its_time_limit_stops_itself():
    limits = TrainingLimits(base_s=1.0, seconds_per_frame=1e-5)  # 1.5 s for 50k frames
    start = time.perf_counter()
    result = train(TASK, "native",  # 196 batches of 256 frames: 50,176 frames trained
                   TrainingPlan(frames=50_000, seeds=(0,), ppo=SMALL, limits=limits))
    assert not result.ok and result.failure == "timeout"
    assert "of 50,176 frames" in result.error and "is 1.50176 s" in result.error
    assert time.perf_counter() - start < 6
    assert result.feedback.startswith("The training ran past its time limit")


def test_reward_that_allocates_at_training_batch_size_fails_on_memory():
    # 16 copies x 2**24 floats (1 GiB) only when the batch is larger than the smoke test's
    hungry = reward(UPRIGHT,
                    "if upright.shape[0] > 8:",
                    "    upright = (upright[:, None] * torch.ones(2 ** 24)).mean(dim=1)",
                    "return upright, {}")
    spec = envs.make_task(TASK)
    program = compile_reward(hungry, spec)
    cfg = PPOConfig(num_envs=16, frames_per_batch=512, minibatch_size=256, epochs=1)
    limits = TrainingLimits(base_memory_mb=512, memory_kib_per_batch_frame=0)
    job = TrainJob(TASK, hungry, TrainingPlan(2048, ppo=cfg), components=program.component_names)
    with ProcessExecutor(workers=1, limits=limits) as executor:
        (result,) = executor.run([job])
        (after,) = executor.run([TrainJob(TASK, None, TrainingPlan(512, ppo=cfg),
                                          reward_source="native")])
    assert not result.ok and result.failure == "memory", result.error
    assert "out of memory" in result.error and "line 6" in result.error
    assert after.ok  # the worker lives on, its memory limit lifted


class HostileAmongGood(ProgrammaticDesigner):
    """The real programmatic designer, except that its 2nd and 4th proposals are hostile."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def propose(self, request, tree):
        proposal = super().propose(request, tree)
        self.count += 1
        if self.count in (2, 4):
            proposal.code = HOSTILE["nan_later" if self.count == 2 else "raises_later"][0]
        return proposal


def test_search_goes_on_past_hostile_candidates_and_keeps_the_others(tmp_path):
    env = rf_gym.parallel_env(task=TASK, slots=5, budget=5, frames_per_candidate=4096,
                              ppo=SMALL, designer=HostileAmongGood(), run_dir=tmp_path,
                              executor=ProcessExecutor(workers=2))
    env.reset(seed=0)
    env.step({agent: {"operator": 0, "node": 0, "partners": [0, 0]} for agent in env.agents})
    tree = env.tree
    env.close()
    candidates = tree.candidates
    assert len(candidates) == 5
    failed = [n for n in candidates if n.status == "failed"]
    assert len(failed) == 2, [(n.id, n.error) for n in candidates]
    assert {"NaN or inf" in n.error or "raise ValueError" in n.error for n in failed} == {True}
    assert all(n.feedback.startswith("The reward function failed during training")
               for n in failed)
    assert all(n.status == "ok" and n.score == n.score for n in candidates if n not in failed)
    assert len(rf_gym.SearchTree.load(tmp_path)) == len(tree)


def _vm_kib(field: str) -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise KeyError(field)


def measuring_train(job: TrainJob):
    """A real training that reports its wall time and its worker's address-space growth."""
    from rf_gym.executors.base import run_job

    size = _vm_kib("VmSize")
    result = run_job(job)
    result.curves["measured/vm_growth_mib"] = [(0, (_vm_kib("VmPeak") - size) / 1024)]
    return result


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads /proc")
def test_default_limits_leave_wide_room_for_every_builtin_task():
    """One default batch of each task's default training (two workers, as a search runs
    them): the time its default frames would take at that rate, and the memory it grew by,
    sit well inside the default limits."""
    cfg = PPOConfig(eval_episodes=2)
    specs = [envs.make_task(name) for name in envs.list_tasks()]
    jobs = [TrainJob(spec.name, None, TrainingPlan(cfg.frames_per_batch, ppo=cfg),
                     reward_source="native" if spec.has_native_reward else "sparse")
            for spec in specs]
    with ProcessExecutor(workers=2, train_fn=measuring_train) as executor:
        results = executor.run(jobs)
    tight = []
    for spec, job, result in zip(specs, jobs, results, strict=True):
        assert result.ok, (spec.name, result.error)
        per_frame = result.wall_time / result.frames  # start and evaluation included
        frames = spec.frames_per_candidate
        growth = result.curves["measured/vm_growth_mib"][0][1]
        if not (per_frame * frames * 3 < DEFAULT_LIMITS.time_s(frames)
                and growth * 1.5 < job.memory_limit_mb):
            tight.append((spec.name, round(per_frame * frames), DEFAULT_LIMITS.time_s(frames),
                          round(growth), job.memory_limit_mb))
    assert not tight, tight

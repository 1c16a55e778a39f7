"""The Ray executor against a real local Ray head on 127.0.0.1, started by these tests."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest

ray = pytest.importorskip("ray")

import rf_gym  # noqa: E402
from rf_gym import ProcessExecutor, TrainJob  # noqa: E402
from rf_gym.executors.base import run_job  # noqa: E402
from rf_gym.executors.ray_executor import RayExecutor  # noqa: E402
from rf_gym.training import PPOConfig, TrainingLimits, TrainingPlan  # noqa: E402

# the train functions below travel to Ray's workers by value (this module is not on their path)
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

SMALL = PPOConfig(num_envs=8, frames_per_batch=512, minibatch_size=256, epochs=1,
                  eval_episodes=2)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    """``ray start --head`` on 127.0.0.1 with two CPUs; its address. Ray (2.61 on) requires
    token authentication: the head, this process and the command line share a fresh token."""
    ray_bin = shutil.which("ray") or os.path.join(os.path.dirname(sys.executable), "ray")
    port = _free_port()
    temp = tmp_path_factory.mktemp("ray")
    saved = os.environ.get("RAY_AUTH_TOKEN")
    os.environ["RAY_AUTH_TOKEN"] = secrets.token_hex(32)
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    subprocess.run([ray_bin, "start", "--head", "--node-ip-address=127.0.0.1",
                    f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                    "--disable-usage-stats", f"--temp-dir={temp}"],
                   check=True, capture_output=True, env=env, timeout=180)
    address = f"127.0.0.1:{port}"
    yield address
    if ray.is_initialized():
        ray.shutdown()
    subprocess.run([ray_bin, "stop", "--force"], capture_output=True, timeout=120)
    if saved is None:
        os.environ.pop("RAY_AUTH_TOKEN", None)
    else:
        os.environ["RAY_AUTH_TOKEN"] = saved


@pytest.fixture
def executor(head):
    ex = RayExecutor(head)
    yield ex
    ex.close()


def search_tree(executor, task="pendulum-swingup"):
    env = rf_gym.parallel_env(task=task, slots=3, budget=3, frames_per_candidate=1024,
                              ppo=SMALL, executor=executor, cache=False)
    env.reset(seed=11)
    env.step({a: {"operator": 0, "node": 0, "partners": [0, 0]} for a in env.agents})
    nodes = [(n.code, n.status, n.score, n.curves) for n in env.tree.nodes]
    env.close()
    return nodes


@pytest.mark.slow  # a 24-s real search twice; the default suite runs rf-gym on the cluster
def test_ray_gives_the_same_tree_as_the_process_executor(executor):
    on_ray = search_tree(executor)
    on_processes = search_tree(ProcessExecutor(workers=2))
    assert on_ray == on_processes
    assert all(status == "ok" for _, status, _, _ in on_ray)


def _dies_on_crash(job: TrainJob):
    if job.code and "CRASH" in job.code:
        time.sleep(0.5)  # mid-training: the Ray worker (the training child's parent) dies
        os.kill(os.getppid(), signal.SIGKILL)
        os._exit(1)
    return run_job(job)


@pytest.mark.slow  # 24 s; the default suite runs rf-gym on the cluster
def test_a_lost_worker_fails_its_node_and_the_others_go_on(head):
    code = ("def compute_reward(state, action):\n"
            "    r = state['pole_angle_cos']\n    return r, {}\n")
    jobs = [TrainJob("cartpole-balance", code, TrainingPlan(512, seeds=(i,), ppo=SMALL), job_id=i)
            for i in range(3)]
    jobs[1] = TrainJob("cartpole-balance", code + "# CRASH\n",
                       TrainingPlan(512, seeds=(1,), ppo=SMALL))
    with RayExecutor(head, train_fn=_dies_on_crash) as ex:
        results = ex.run(jobs)
    assert [r.ok for r in results] == [True, False, True], [r.error for r in results]
    assert results[1].failure == "worker" and "Ray worker" in results[1].error


def _sleeps(job: TrainJob):
    time.sleep(120)
    return run_job(job)


def test_a_training_past_its_time_limit_is_cancelled(head):
    limits = TrainingLimits(base_s=1.0, seconds_per_frame=0.0, grace_s=0.5)
    start = time.perf_counter()
    with RayExecutor(head, train_fn=_sleeps, limits=limits) as ex:
        (result,) = ex.run([TrainJob("cartpole-balance", None, TrainingPlan(512, ppo=SMALL),
                                     reward_source="native")])
    assert not result.ok and result.failure == "timeout"
    assert "timed out: no result" in result.error  # the training child killed in its worker
    assert time.perf_counter() - start < 30


def test_rf_gym_run_on_the_ray_cluster(head, tmp_path):
    if ray.is_initialized():
        ray.shutdown()  # the command line is its own Ray driver
    out = subprocess.run(
        [sys.executable, "-m", "rf_gym.lab.cli", "run", "--task", "cartpole-balance",
         "--budget", "2", "--frames-per-candidate", "1024", "--executor", "ray",
         "--ray-address", head, "--run-dir", str(tmp_path / "run"), "--no-cache",
         "--no-report", "--no-progress", "--reeval-seeds", "0", "--ppo.num-envs", "8",
         "--ppo.frames-per-batch", "512", "--ppo.minibatch-size", "256", "--ppo.epochs", "1",
         "--ppo.eval-episodes", "2"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["candidates"] == 2 and summary["failed"] == 0


def test_unreachable_cluster_is_a_clear_error():
    if ray.is_initialized():
        ray.shutdown()
    with pytest.raises(ConnectionError, match="could not reach the Ray cluster at "
                                              "'127.0.0.1:1'"):
        RayExecutor("127.0.0.1:1")


FINALLY_LATER = ("calls = [0]\n"
                 "def f(n):\n    try:\n        return f(n + 1)\n    finally:\n        f(n + 1)\n"
                 "def compute_reward(state, action):\n    calls[0] += 1\n"
                 "    if calls[0] > 20:\n        f(0)\n"
                 "    r = state['pole_angle_cos']\n    return r, {}\n")
HUNGRY_LATER = ("import torch\ncalls = [0]\n"
                "def compute_reward(state, action):\n    calls[0] += 1\n"
                "    r = state['pole_angle_cos']\n"
                "    if calls[0] > 20:\n"
                "        r = r + torch.ones(2 ** 24).sum() * torch.ones(2 ** 24).sum() * 0.0\n"
                "        hold = [torch.ones(2 ** 24) for _ in range(40)]\n"
                "    return r, {}\n")
GOOD = "def compute_reward(state, action):\n    r = state['pole_angle_cos']\n    return r, {}\n"


@pytest.mark.slow  # 26 s; the default suite tests the process executor's own limits
def test_a_ray_training_keeps_the_call_deadline_and_the_memory_limit(executor):
    """Ray trains in a child of its worker: the call deadline holds there, the job's memory
    limit applies, and the next job on the same worker trains."""
    limits = TrainingLimits(call_s=1.0, base_memory_mb=256)
    jobs = [TrainJob("cartpole-balance", code, TrainingPlan(1024, ppo=SMALL, limits=limits))
            for code in (FINALLY_LATER, HUNGRY_LATER, GOOD)]
    start = time.perf_counter()
    slow, hungry, good = [executor.run([job])[0] for job in jobs]
    assert not slow.ok and "ran past its limit of 1 s" in slow.error, slow.error
    assert not hungry.ok and hungry.failure == "memory", hungry.error
    assert good.ok, good.error
    assert time.perf_counter() - start < 120

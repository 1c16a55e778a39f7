"""The MuJoCo backend against the original implementations, task by task.

The per-copy classes (which run the original dm-control / Gymnasium code one copy at a time)
are the reference: from the same seeds and the same random actions, over 300 steps that cross
episode boundaries, the batched backend must agree on every output within 1e-5 (it agrees
exactly on all 14 tasks today), and a fixed policy's full-episode scores must agree.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import envs

TASKS = envs.list_tasks()
TOLERANCE = 1e-5


def both(spec: envs.TaskSpec, copies: int) -> tuple[envs.BatchedSimulator, ...]:
    return (envs.make_simulator(spec, copies, backend="instances"),
            envs.make_simulator(spec, copies, backend="batched"))


def assert_close(a: np.ndarray, b: np.ndarray, what: str) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=TOLERANCE, err_msg=what)


@pytest.mark.parametrize("name", TASKS)
def test_every_builtin_task_has_a_batched_backend(name):
    spec = envs.make_task(name)
    assert spec.batched and envs.backend_name(spec) == "mujoco-batch"


@pytest.mark.parametrize("name", TASKS)
def test_batched_backend_equals_the_original_across_episode_boundaries(name):
    spec = dataclasses.replace(envs.make_task(name), episode_length=120)
    ref, fast = both(spec, 3)
    rng = np.random.default_rng(7)
    seeds = [101, 102, 103]
    assert_close(ref.reset(range(3), seeds), fast.reset(range(3), seeds), "reset observation")
    resets = 0
    for t in range(300):
        actions = rng.uniform(-1.0, 1.0, (3, spec.action_dim)).astype(np.float32)
        a, b = ref.step(actions), fast.step(actions)
        at = f"{name}, step {t}"
        assert_close(a.observation, b.observation, f"observation, {at}")
        for key in spec.state_variables:
            assert_close(a.state[key], b.state[key], f"state {key!r}, {at}")
        for field in ("native_reward", "sparse_reward", "fitness"):
            assert_close(getattr(a, field), getattr(b, field), f"{field}, {at}")
        np.testing.assert_array_equal(a.terminated, b.terminated, f"terminated, {at}")
        np.testing.assert_array_equal(a.truncated, b.truncated, f"truncated, {at}")
        assert not a.diverged.any() and not b.diverged.any()
        done = np.flatnonzero(a.done)
        if len(done):
            resets += len(done)
            seeds = [int(s) for s in rng.integers(0, 2**31, len(done))]
            assert_close(ref.reset(done, seeds), fast.reset(done, seeds), f"reset, {at}")
    assert resets >= 6  # every copy crossed at least two episode boundaries
    ref.close()
    fast.close()


def episode_scores(sim: envs.BatchedSimulator, spec: envs.TaskSpec, weights: np.ndarray,
                   seeds: list[int]) -> np.ndarray:
    """Task score of one episode per copy under the fixed policy ``tanh(W obs)``."""
    obs = sim.reset(range(len(seeds)), seeds)
    score = np.zeros(len(seeds))
    running = np.ones(len(seeds), bool)
    for _ in range(spec.episode_length):
        out = sim.step(np.tanh(obs @ weights))
        fitness = np.where(running, out.fitness, 0.0)
        score = score + fitness if spec.score_reduction == "sum" else np.maximum(score, fitness)
        running &= ~out.done
        obs = out.observation
        if not running.any():
            break
        if out.done.any():  # keep the finished copies stepping on a fresh episode
            ids = np.flatnonzero(out.done)
            obs[ids] = sim.reset(ids, [0] * len(ids))
    return score


@pytest.mark.parametrize("name", TASKS)
def test_a_fixed_policy_scores_the_same_on_both_backends(name):
    spec = envs.make_task(name)
    weights = np.random.default_rng(3).normal(0, 0.3, (spec.observation_dim, spec.action_dim))
    ref, fast = both(spec, 2)
    a = episode_scores(ref, spec, weights, [5, 6])
    b = episode_scores(fast, spec, weights, [5, 6])
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=TOLERANCE)
    ref.close()
    fast.close()


@pytest.mark.parametrize("name", ["cartpole-swingup", "walker-walk", "ant-run"])
def test_a_diverging_copy_ends_its_own_episode_only(name):
    spec = envs.make_task(name)
    sim = envs.make_simulator(spec, 3, backend="batched")
    sim.reset(range(3), [1, 2, 3])
    zero = np.zeros((3, spec.action_dim))
    sim.step(zero)
    sim.batch.bind("qvel")[1] = np.nan  # copy 1's physics blows up
    out = sim.step(zero)
    assert out.diverged.tolist() == [False, True, False]
    assert out.truncated[1] and not out.terminated[1] and not out.truncated[[0, 2]].any()
    assert np.isfinite(out.observation).all()
    assert all(np.isfinite(v).all() for v in out.state.values())
    assert sim.diverged_episodes == 1
    sim.reset([1], [9])
    assert not sim.step(zero).diverged.any()
    sim.close()


def test_a_nan_from_a_per_copy_simulator_is_contained():
    spec = envs.make_task("pendulum-swingup")
    sim = envs.make_simulator(spec, 2, backend="instances")
    sim.reset([0, 1], [0, 1])
    sim.instances[0].env.physics.data.qvel[:] = np.inf
    out = sim.step(np.zeros((2, 1)))
    assert out.diverged.tolist() == [True, False] and out.truncated[0]
    assert np.isfinite(out.observation).all() and out.native_reward[0] == 0.0

"""Tests of the built-in tasks: conformance over every registered task, then per-task checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

import envs
from envs._util import ActionScaler, HoldCounter, quat_forward_axis, quat_up_axis

TASKS = envs.list_tasks()
N_STEPS = 20


def _rollout(inst: envs.TaskInstance, actions: np.ndarray) -> list[envs.StepResult]:
    return [inst.step(a) for a in actions]


def _actions(spec: envs.TaskSpec, n: int = N_STEPS, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, spec.action_dim))


def _check_state(spec: envs.TaskSpec, state: dict[str, np.ndarray]) -> None:
    assert set(state) == set(spec.state_variables), "undeclared or missing state keys"
    for name, var in spec.state_variables.items():
        value = state[name]
        assert isinstance(value, np.ndarray), name
        assert value.dtype == np.float64, name
        assert value.shape == var.shape, name
        assert np.all(np.isfinite(value)), name


# --- conformance over every registered task -------------------------------------------------


@pytest.mark.parametrize("name", TASKS)
def test_spec_is_well_formed(name: str) -> None:
    spec = envs.make_task(name)
    assert spec.name == name
    assert len(spec.description) > 80
    assert spec.state_variables
    for var in spec.state_variables.values():
        assert var.description
    assert spec.source in ("dm_control", "gymnasium")
    assert spec.frames_per_candidate > 0
    if "novel" in spec.tags:
        assert not spec.has_native_reward
        assert spec.score_reduction == "max" and spec.score_range == (0.0, 1.0)
        assert spec.score_name == "success rate"


@pytest.mark.parametrize("name", TASKS)
def test_reset_and_step_conform_to_spec(name: str) -> None:
    spec = envs.make_task(name)
    inst = spec.make()
    obs, state = inst.reset(seed=0)
    assert obs.shape == (spec.observation_dim,) and obs.dtype == np.float64
    _check_state(spec, state)
    for result in _rollout(inst, _actions(spec)):
        assert result.observation.shape == (spec.observation_dim,)
        assert result.observation.dtype == np.float64
        assert np.all(np.isfinite(result.observation))
        _check_state(spec, result.state)
        for reward in (result.native_reward, result.sparse_reward, result.fitness):
            assert isinstance(reward, float) and math.isfinite(reward)
        assert 0.0 <= result.sparse_reward <= 1.0
        assert isinstance(result.terminated, bool) and isinstance(result.truncated, bool)
        assert not result.truncated
        if not spec.has_native_reward:
            assert result.native_reward == 0.0
        if spec.score_reduction == "max":
            assert result.fitness in (0.0, 1.0)
        if result.terminated:
            break
    inst.close()


@pytest.mark.parametrize("name", TASKS)
def test_reset_with_seed_is_deterministic(name: str) -> None:
    spec = envs.make_task(name)
    first, second = spec.make(), spec.make()
    obs_a, state_a = first.reset(seed=7)
    obs_b, state_b = second.reset(seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    for key in state_a:
        np.testing.assert_array_equal(state_a[key], state_b[key])
    actions = _actions(spec, 5)
    for ra, rb in zip(_rollout(first, actions), _rollout(second, actions), strict=True):
        np.testing.assert_array_equal(ra.observation, rb.observation)
        assert ra.fitness == rb.fitness and ra.native_reward == rb.native_reward
    obs_again, _ = first.reset(seed=7)
    np.testing.assert_array_equal(obs_again, obs_a)
    obs_other, _ = first.reset(seed=8)
    assert not np.array_equal(obs_other, obs_a)


@pytest.mark.parametrize("name", ["cartpole-swingup", "ant-run"])
def test_reset_none_continues_the_stream(name: str) -> None:
    spec = envs.make_task(name)
    first, second = spec.make(), spec.make()
    obs_seeded, _ = first.reset(seed=1)
    second.reset(seed=1)
    obs_a, _ = first.reset()
    obs_b, _ = second.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a, obs_seeded)


@pytest.mark.parametrize("name", ["cartpole-balance", "ant-lie-down"])
def test_the_framework_truncates_exactly_at_episode_length(name: str) -> None:
    spec = envs.make_task(name)
    sim = envs.make_simulator(spec, 2)
    sim.reset([0, 1], [0, 1])
    zero = np.zeros((2, spec.action_dim))
    for _ in range(spec.episode_length - 1):
        out = sim.step(zero)
        assert not out.truncated.any() and not out.terminated.any()
    assert sim.step(zero).truncated.all()
    with pytest.raises(RuntimeError, match=r"copies \[0, 1\] must be reset"):
        sim.step(zero)
    sim.reset([1], [5])
    with pytest.raises(RuntimeError, match=r"copies \[0\] must be reset"):
        sim.step(zero)
    sim.close()


def test_step_before_reset_raises() -> None:
    inst = envs.make_task("pendulum-swingup").make()
    with pytest.raises(RuntimeError, match="reset"):
        inst.step(np.zeros(1))


# --- dm-control: state agrees with dm-control's own helpers ---------------------------------


def test_dm_control_observation_is_the_flattened_native_one() -> None:
    inst = envs.make_task("walker-walk").make()
    inst.reset(seed=0)
    result = inst.step(np.full(6, 0.3))
    native = inst.env.task.get_observation(inst.env.physics)
    flat = np.concatenate([np.ravel(v) for v in native.values()])
    np.testing.assert_array_equal(result.observation, flat)


@pytest.mark.parametrize(
    ("name", "pairs"),
    [
        (
            "cartpole-swingup",
            {"cart_position": "cart_position", "pole_angle_cos": "pole_angle_cosine"},
        ),
        (
            "pendulum-swingup",
            {"pole_angle_cos": "pole_vertical", "angular_velocity": "angular_velocity"},
        ),
        ("cheetah-run", {"forward_velocity": "speed"}),
        (
            "walker-walk",
            {
                "torso_height": "torso_height",
                "torso_upright": "torso_upright",
                "forward_velocity": "horizontal_velocity",
            },
        ),
        (
            "hopper-stand",
            {
                "torso_height_above_foot": "height",
                "forward_velocity": "speed",
                "foot_touch": "touch",
            },
        ),
        (
            "reacher-easy",
            {"finger_to_target": "finger_to_target", "distance_to_target": "finger_to_target_dist"},
        ),
        (
            "finger-spin",
            {"spinner_angular_velocity": "hinge_velocity", "spinner_tip_position": "tip_position"},
        ),
    ],
)
def test_dm_control_state_matches_physics_helpers(name: str, pairs: dict[str, str]) -> None:
    spec = envs.make_task(name)
    inst = spec.make()
    inst.reset(seed=3)
    physics = inst.env.physics
    for action in _actions(spec, 10):
        result = inst.step(action)
        for var, helper in pairs.items():
            expected = np.reshape(getattr(physics, helper)(), spec.state_variables[var].shape)
            np.testing.assert_allclose(result.state[var], expected, rtol=1e-12, atol=1e-12)


def test_cartpole_sparse_is_dm_controls_sparse_reward() -> None:
    inst = envs.make_task("cartpole-balance").make()
    inst.reset(seed=0)
    task, physics = inst.env.task, inst.env.physics
    seen = set()
    for action in _actions(envs.make_task("cartpole-balance"), 60) * 0.2:
        result = inst.step(action)
        assert result.sparse_reward == float(task._get_reward(physics, sparse=True))
        seen.add(result.sparse_reward)
    assert 1.0 in seen


def test_dm_control_fitness_is_native_reward() -> None:
    spec = envs.make_task("reacher-easy")
    inst = spec.make()
    inst.reset(seed=0)
    for result in _rollout(inst, _actions(spec)):
        assert result.fitness == result.native_reward
        assert result.sparse_reward == result.native_reward


# --- Gymnasium MuJoCo ------------------------------------------------------------------------


def test_ant_run_matches_raw_ant_v5() -> None:
    from gymnasium.envs.mujoco.ant_v5 import AntEnv

    spec = envs.make_task("ant-run")
    inst, raw = spec.make(), AntEnv()
    obs, _ = inst.reset(seed=5)
    raw_obs, _ = raw.reset(seed=5)
    np.testing.assert_array_equal(obs, raw_obs)
    for action in _actions(spec):
        result = inst.step(action)
        raw_obs, reward, terminated, _, info = raw.step(action)
        np.testing.assert_array_equal(result.observation, raw_obs)
        assert result.native_reward == reward and result.terminated == terminated
        assert result.fitness == pytest.approx(info["x_velocity"] * raw.dt)
        if terminated:
            break


def test_humanoid_rescales_actions_and_fitness_telescopes() -> None:
    spec = envs.make_task("humanoid-run")
    inst = spec.make()
    inst.reset(seed=0)
    com = inst.env.data.subtree_com[0]
    start_x, total = float(com[0]), 0.0
    for action in _actions(spec, 10):
        result = inst.step(action)
        np.testing.assert_allclose(inst.env.data.ctrl, 0.4 * action)
        total += result.fitness
        if result.terminated:
            break
    assert total == pytest.approx(float(com[0]) - start_x, abs=1e-12)
    assert result.state["forward_velocity"] == pytest.approx(result.fitness / inst.env.dt)


# --- novel tasks: success logic --------------------------------------------------------------


def _place_ant(inst: envs.TaskInstance, xy: tuple[float, float], quat=None) -> None:
    env = inst.env
    qpos = env.data.qpos.copy()
    qpos[:2] = xy
    if quat is not None:
        qpos[2], qpos[3:7] = 0.3, quat
    env.set_state(qpos, np.zeros_like(env.data.qvel))


def test_ant_lie_down_succeeds_after_20_steps_belly_up() -> None:
    inst = envs.make_task("ant-lie-down").make()
    inst.reset(seed=0)
    _place_ant(inst, (0.0, 0.0), quat=(0.0, 1.0, 0.0, 0.0))  # 180 degrees about x
    zero = np.zeros(8)
    for step in range(1, 31):
        result = inst.step(zero)
        assert result.state["upside_down"] > 0.9
        assert result.state["upside_down_steps"] == step
        expected = float(step >= 20)
        assert result.fitness == expected and result.sparse_reward == expected


def test_ant_lie_down_standing_ant_does_not_succeed() -> None:
    spec = envs.make_task("ant-lie-down")
    inst = spec.make()
    inst.reset(seed=0)
    results = _rollout(inst, np.zeros((30, 8)))
    assert all(r.fitness == 0.0 for r in results)
    assert results[-1].state["upside_down"] < -0.9


def test_ant_patrol_return_phases() -> None:
    inst = envs.make_task("ant-patrol-return").make()
    obs, state = inst.reset(seed=0)
    assert state["phase"] == 0.0 and state["distance_to_checkpoint"] > 2.5
    np.testing.assert_allclose(state["direction_to_goal"], [1.0, 0.0], atol=0.1)
    zero = np.zeros(8)
    _place_ant(inst, (3.0, 0.0))
    result = inst.step(zero)
    assert result.state["phase"] == 1.0 and result.sparse_reward == 1.0
    assert result.fitness == 0.0 and result.observation[-3] == 1.0
    np.testing.assert_allclose(result.state["direction_to_goal"], [-1.0, 0.0], atol=0.1)
    result = inst.step(zero)
    assert result.sparse_reward == 0.0 and result.fitness == 0.0
    _place_ant(inst, (0.1, 0.0))
    result = inst.step(zero)
    assert result.fitness == 1.0 and result.sparse_reward == 1.0
    result = inst.step(zero)
    assert result.fitness == 1.0 and result.sparse_reward == 0.0


def test_ant_patrol_return_start_is_not_success_in_phase_0() -> None:
    inst = envs.make_task("ant-patrol-return").make()
    inst.reset(seed=0)
    results = _rollout(inst, np.zeros((5, 8)))
    assert all(r.fitness == 0.0 and r.state["distance_to_start"] < 0.5 for r in results)


def _park_cartpole(inst: envs.TaskInstance, cart_x: float) -> None:
    physics = inst.env.physics
    with physics.reset_context():
        physics.data.qpos[:] = (cart_x, 0.0)
        physics.data.qvel[:] = 0.0


def test_cartpole_park_succeeds_after_100_parked_steps() -> None:
    inst = envs.make_task("cartpole-park").make()
    inst.reset(seed=0)
    _park_cartpole(inst, 1.0)
    for step in range(1, 111):
        result = inst.step(np.zeros(1))
        assert result.state["parked_steps"] == step
        assert result.fitness == float(step >= 100) == result.sparse_reward
        assert result.native_reward == 0.0


def test_cartpole_park_balanced_in_the_centre_is_not_success() -> None:
    inst = envs.make_task("cartpole-park").make()
    inst.reset(seed=0)
    _park_cartpole(inst, 0.0)
    results = _rollout(inst, np.zeros((120, 1)))
    assert all(r.fitness == 0.0 for r in results)
    assert results[-1].state["pole_angle_cos"] > 0.99
    assert results[-1].state["cart_to_target"] == pytest.approx(-1.0)


# --- helpers ---------------------------------------------------------------------------------


def test_hold_counter_latches_success() -> None:
    counter = HoldCounter(3)
    assert [counter.update(c) for c in (True, True, False, True, True, True, False)] == [
        False,
        False,
        False,
        False,
        False,
        True,
        False,
    ]
    assert counter.succeeded
    counter.reset()
    assert counter.steps == 0 and not counter.succeeded


def test_action_scaler() -> None:
    identity = ActionScaler(-np.ones(2), np.ones(2))
    action = np.array([0.5, -1.0])
    assert identity.identity and identity(action) is action
    scaler = ActionScaler(np.array([0.0, -0.4]), np.array([2.0, 0.4]))
    np.testing.assert_allclose(scaler(np.array([-1.0, 1.0])), [0.0, 0.4])
    np.testing.assert_allclose(scaler(np.array([0.0, 0.5])), [1.0, 0.2])


def test_quaternion_axes() -> None:
    assert quat_up_axis(np.array([1.0, 0.0, 0.0, 0.0])) == (0.0, 0.0, 1.0)
    assert quat_up_axis(np.array([0.0, 1.0, 0.0, 0.0]))[2] == -1.0
    half = math.sqrt(0.5)  # 90 degrees about z: x axis turns to +y
    np.testing.assert_allclose(
        quat_forward_axis(np.array([half, 0.0, 0.0, half])), [0, 1, 0], atol=1e-12
    )



"""Gymnasium MuJoCo tasks: ant-run (Ant-v5) and humanoid-run (Humanoid-v5).

Each instance builds the unwrapped Gymnasium env class directly (no ``TimeLimit``,
``OrderEnforcing`` or checker wrappers); the framework enforces ``episode_length``. The native
reward is the v5 env's own reward; the per-step fitness is the forward (+x) displacement in
that step, so the score is the distance run over the episode:

- ant-run: torso displacement; 1000 steps of 0.05 s = 50 s, score range (0, 50) m, i.e. full
  marks at an average of 1 m/s, about what PPO reaches on Ant in a few million frames.
  Sparse reward: 1 on steps where the torso moves forward at >= 1 m/s (that full-marks pace).
- humanoid-run: centre-of-mass displacement; 1000 steps of 0.015 s = 15 s, score range
  (0, 20) m (an average of 1.33 m/s). Sparse reward: 1 on steps with centre-of-mass forward
  speed >= 1.33 m/s.

Both terminate when unhealthy, as the v5 envs do (Ant: torso z outside [0.2, 1.0] m;
Humanoid: torso z outside [1.0, 2.0] m).
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from envs._util import ActionScaler, quat_up_axis, scalar
from envs.spec import StateVariable, StepResult, TaskInstance, TaskSpec, state_variables


class GymMujocoInstance(TaskInstance):
    """One copy of a Gymnasium MuJoCo env, unwrapped (the framework counts the time limit).

    Subclasses implement :meth:`_make_env`, :meth:`_state` and :meth:`_rewards`.
    """

    def __init__(self, **env_kwargs: Any) -> None:
        self._env = self._make_env(**env_kwargs)
        self._model, self._data = self._env.model, self._env.data
        self._dt = float(self._env.dt)
        space = self._env.action_space
        self._scale = ActionScaler(space.low, space.high)
        self._action_dim = int(space.shape[0])
        self._needs_reset = True

    @property
    def env(self) -> Any:
        """The wrapped, unwrapped Gymnasium env (for tests and debugging)."""
        return self._env

    @property
    def action_dim(self) -> int:
        return self._action_dim

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Starts an episode; ``seed`` re-seeds the env's generator (None continues it)."""
        obs, _ = self._env.reset(seed=seed)
        self._needs_reset = False
        self._on_reset()
        return self._observe(obs), self._state()

    def step(self, action: np.ndarray) -> StepResult:
        """Advances one control step with ``action`` in ``[-1, 1]^action_dim``."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has not started or "
                               "has terminated)")
        obs, reward, terminated, _, info = self._env.step(self._scale(action))
        native, sparse, fitness = self._rewards(float(reward), info)
        terminated = bool(terminated)
        self._needs_reset = terminated
        return StepResult(self._observe(obs), self._state(), native, sparse, fitness, terminated)

    def close(self) -> None:
        """Releases the env."""
        self._env.close()

    def render(self, width: int, height: int) -> np.ndarray:
        """The frame the env's own ``render_mode="rgb_array"`` draws (its tracking camera),
        at ``width`` x ``height`` (set before the first frame)."""
        renderer = self._env.mujoco_renderer
        if self._env.render_mode != "rgb_array":
            self._env.render_mode = "rgb_array"
            renderer.width, renderer.height = width, height
        return self._env.render()

    @property
    def control_timestep(self) -> float:
        return self._dt

    def _on_reset(self) -> None:
        """Hook: clears per-episode task counters (no-op by default)."""

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        """The policy observation: the env's own vector by default."""
        return obs

    @abc.abstractmethod
    def _make_env(self, **env_kwargs: Any) -> Any:
        raise NotImplementedError

    @abc.abstractmethod
    def _state(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    @abc.abstractmethod
    def _rewards(self, native: float, info: dict[str, Any]) -> tuple[float, float, float]:
        """Returns ``(native_reward, sparse_reward, fitness)`` for the step just taken."""
        raise NotImplementedError


class AntInstance(GymMujocoInstance):
    """Ant-v5 (a torso with four two-joint legs); the state variables shared by ant tasks."""

    def _make_env(self, **env_kwargs: Any) -> Any:
        from gymnasium.envs.mujoco.ant_v5 import AntEnv

        return AntEnv(**env_kwargs)

    def _state(self) -> dict[str, np.ndarray]:
        qpos, qvel = self._data.qpos, self._data.qvel
        return {
            "torso_height": scalar(qpos[2]),
            "torso_upright": scalar(quat_up_axis(qpos[3:7])[2]),
            "torso_quat": qpos[[4, 5, 6, 3]].copy(),  # MuJoCo's (w, x, y, z) as (x, y, z, w)
            "forward_velocity": scalar(qvel[0]),
            "lateral_velocity": scalar(qvel[1]),
            "torso_xy": qpos[0:2].copy(),
            "torso_angular_velocity": qvel[3:6].copy(),
            "joint_positions": qpos[7:15].copy(),
            "joint_velocities": qvel[6:14].copy(),
        }


TORSO_QUAT = (
    "torso_quat",
    (4,),
    "Torso orientation as a unit quaternion [x, y, z, w] (Isaac Gym's order; [0, 0, 0, 1] is "
    "the starting orientation); use quat_rotate_inverse(torso_quat, v) to express a world "
    "vector v in the torso's frame.",
    "",
)
"""The ``torso_quat`` state variable of the ant and humanoid tasks (MuJoCo's free-joint
quaternion, reordered)."""


def ant_variables(terminates: bool) -> dict[str, StateVariable]:
    """The state variables shared by the ant tasks (``terminates``: ends when unhealthy)."""
    limit = "the episode ends outside [0.2, 1.0]" if terminates else "no height ends the episode"
    return state_variables(
        (
            "torso_height",
            (),
            "Height of the torso centre above the ground (episodes start at "
            f"0.75; about 0.4 resting on relaxed legs; {limit}).",
            "m",
        ),
        (
            "torso_upright",
            (),
            "Cosine of the torso's tilt: 1 level with legs down, 0 on its "
            "side, -1 upside down (belly up).",
            "",
        ),
        TORSO_QUAT,
        (
            "forward_velocity",
            (),
            "Instantaneous torso velocity along world +x (forward); + is forward.",
            "m/s",
        ),
        ("lateral_velocity", (), "Instantaneous torso velocity along world +y (sideways).", "m/s"),
        ("torso_xy", (2,), "Torso position [x, y] in the world; episodes start near [0, 0].", "m"),
        (
            "torso_angular_velocity",
            (3,),
            "Torso angular velocity [roll, pitch, yaw rate] in the torso's own frame.",
            "rad/s",
        ),
        (
            "joint_positions",
            (8,),
            "Joint angles [hip, ankle] of the front-left, front-right, "
            "back-left and back-right legs, in that order (8 values).",
            "rad",
        ),
        ("joint_velocities", (8,), "Angular velocities of the same eight joints.", "rad/s"),
    )


class AntRun(AntInstance):
    """ant-run: Ant-v5 running forward; fitness is torso x displacement per step."""

    _SPARSE_SPEED = 1.0

    def _rewards(self, native: float, info: dict[str, Any]) -> tuple[float, float, float]:
        x_velocity = float(info["x_velocity"])
        return native, float(x_velocity >= self._SPARSE_SPEED), x_velocity * self._dt


class HumanoidRun(GymMujocoInstance):
    """humanoid-run: Humanoid-v5 running forward; fitness is centre-of-mass x displacement."""

    _SPARSE_SPEED = 20.0 / 15.0

    def _make_env(self, **env_kwargs: Any) -> Any:
        from gymnasium.envs.mujoco.humanoid_v5 import HumanoidEnv

        return HumanoidEnv(**env_kwargs)

    def _on_reset(self) -> None:
        self._com = self._data.subtree_com[0]
        self._prev_com = self._com.copy()
        self._com_velocity = np.zeros(3)

    def _rewards(self, native: float, info: dict[str, Any]) -> tuple[float, float, float]:
        com = self._com.copy()
        self._com_velocity = (com - self._prev_com) / self._dt
        self._prev_com = com
        x_velocity = float(self._com_velocity[0])
        return native, float(x_velocity >= self._SPARSE_SPEED), x_velocity * self._dt

    def _state(self) -> dict[str, np.ndarray]:
        qpos, qvel, com_velocity = self._data.qpos, self._data.qvel, self._com_velocity
        return {
            "torso_height": scalar(qpos[2]),
            "torso_upright": scalar(quat_up_axis(qpos[3:7])[2]),
            "torso_quat": qpos[[4, 5, 6, 3]].copy(),  # MuJoCo's (w, x, y, z) as (x, y, z, w)
            "forward_velocity": scalar(com_velocity[0]),
            "lateral_velocity": scalar(com_velocity[1]),
            "com_velocity": com_velocity.copy(),
            "torso_angular_velocity": qvel[3:6].copy(),
            "joint_positions": qpos[7:24].copy(),
            "joint_velocities": qvel[6:23].copy(),
        }


_HUMANOID_JOINTS = (
    "abdomen z (yaw), abdomen y (pitch), abdomen x (roll), right hip x, z, y, right knee, "
    "left hip x, z, y, left knee, right shoulder 1, 2, right elbow, left shoulder 1, 2, left elbow"
)

SPECS: tuple[TaskSpec, ...] = (
    TaskSpec(
        name="ant-run",
        description=(
            "A four-legged 'ant' robot (a round torso with four legs of two joints each, hip "
            "and ankle) walks on a flat floor in 3-D; actions are torques at the eight joints. "
            "Run forward along the world +x direction as far as possible in 50 seconds. The "
            "episode ends early if the torso drops below 0.2 m or rises above 1.0 m "
            "(the ant falls, flips or jumps), so stay healthy while running."
        ),
        action_dim=8,
        observation_dim=105,
        state_variables=ant_variables(terminates=True),
        episode_length=1000,
        score_reduction="sum",
        score_range=(0.0, 50.0),
        factory=AntRun,
        batched="envs.mujoco_batch.gym_tasks:AntSimulator",
        score_name="distance run (m)",
        frames_per_candidate=500_000,
        source="gymnasium",
        tags=("locomotion",),
    ),
    TaskSpec(
        name="humanoid-run",
        description=(
            "A 3-D humanoid (torso, abdomen, two legs with hip and knee joints, two arms with "
            "shoulder and elbow joints) starts standing; actions are torques at its 17 joints. "
            "Run forward along the world +x direction, moving the body's centre of mass as far "
            "as possible in 15 seconds. The episode ends early if the torso drops below 1.0 m "
            "or rises above 2.0 m (it falls), so keep balance while running."
        ),
        action_dim=17,
        observation_dim=348,
        state_variables=state_variables(
            (
                "torso_height",
                (),
                "Height of the torso above the ground (about 1.4 standing; "
                "the episode ends outside [1.0, 2.0]).",
                "m",
            ),
            (
                "torso_upright",
                (),
                "Cosine of the torso's tilt from vertical: 1 upright, 0 lying, -1 upside down.",
                "",
            ),
            TORSO_QUAT,
            (
                "forward_velocity",
                (),
                "Velocity of the whole body's centre of mass along world "
                "+x (forward), averaged over the last step.",
                "m/s",
            ),
            (
                "lateral_velocity",
                (),
                "Centre-of-mass velocity along world +y (sideways), averaged over the last step.",
                "m/s",
            ),
            (
                "com_velocity",
                (3,),
                "Centre-of-mass velocity [x, y, z] in the world, averaged "
                "over the last step (z + is upward).",
                "m/s",
            ),
            (
                "torso_angular_velocity",
                (3,),
                "Torso angular velocity [roll, pitch, yaw rate] in the torso's own frame.",
                "rad/s",
            ),
            ("joint_positions", (17,), f"Joint angles [{_HUMANOID_JOINTS}].", "rad"),
            ("joint_velocities", (17,), "Angular velocities of the same 17 joints.", "rad/s"),
        ),
        episode_length=1000,
        score_reduction="sum",
        score_range=(0.0, 20.0),
        factory=HumanoidRun,
        batched="envs.mujoco_batch.gym_tasks:HumanoidSimulator",
        score_name="distance run (m)",
        frames_per_candidate=1_000_000,
        source="gymnasium",
        tags=("locomotion",),
    ),
)

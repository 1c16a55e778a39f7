"""The dm-control :class:`TaskInstance` classes (private to ``envs``; specs: ``dm_control_tasks``).

One instance wraps one ``dm_control.rl.control.Environment`` loaded without a time limit (the
framework enforces ``episode_length``, so dm-control never auto-resets). Subclasses cache
raw indices into the MuJoCo arrays in :meth:`DmControlInstance._bind` and read them in
:meth:`DmControlInstance._state`; named indexers are never used in the hot loop. The cached
views stay valid for the instance's life: dm-control resets ``MjData`` in place
(``mj_resetData``) and an instance never reloads its model.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import numpy as np

from envs._util import ActionScaler, make_flattener, scalar
from envs.spec import StepResult, TaskInstance


class DmControlInstance(TaskInstance):
    """One copy of a dm-control task.

    Subclasses set :attr:`domain` and :attr:`task_name` (or override :meth:`_load`), and
    implement :meth:`_bind`, :meth:`_state` and :meth:`_sparse`. Novel tasks override
    :meth:`_rewards` to replace the native reward and the fitness.

    Attributes:
        domain: dm-control suite domain, e.g. ``"cartpole"``.
        task_name: dm-control suite task, e.g. ``"swingup"``.
    """

    domain: ClassVar[str] = ""
    task_name: ClassVar[str] = ""

    def __init__(self) -> None:
        from dm_control.rl.control import PhysicsError

        self._physics_error = PhysicsError
        self._env = self._load()
        self._physics = self._env.physics
        model, data = self._physics.model.ptr, self._physics.data.ptr
        self._bind(model, data)
        spec = self._env.action_spec()
        self._scale = ActionScaler(spec.minimum, spec.maximum)
        self._action_dim = int(spec.shape[0])
        self._needs_reset = True
        self._flatten = None

    @property
    def env(self) -> Any:
        """The wrapped ``dm_control`` environment (for tests and debugging)."""
        return self._env

    @property
    def action_dim(self) -> int:
        return self._action_dim

    def _load(self) -> Any:
        """Builds the dm-control environment, with no time limit of its own."""
        from absl import logging
        from dm_control import suite

        logging.set_verbosity(logging.ERROR)  # walker.xml's deprecated settotalmass, each load
        return suite.load(self.domain, self.task_name, task_kwargs={"time_limit": float("inf")})

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Starts an episode; ``seed`` re-seeds the task's random state (None continues it)."""
        if seed is not None:
            self._env.task.random.seed(seed)
        ts = self._env.reset()
        if self._flatten is None:
            self._flatten = make_flattener(ts.observation)
        self._needs_reset = False
        self._on_reset()
        self._obs = self._observe(ts.observation)
        return self._obs, self._state()

    def step(self, action: np.ndarray) -> StepResult:
        """Advances one control step with ``action`` in ``[-1, 1]^action_dim``."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has not started or "
                               "has terminated)")
        try:
            ts = self._env.step(self._scale(action))
        except self._physics_error:  # an unstable simulation: the framework ends the episode
            self._needs_reset = True
            return StepResult(self._obs, self._state(), 0.0, 0.0, 0.0, False, diverged=True)
        native, sparse, fitness = self._rewards(float(ts.reward))
        terminated = ts.discount == 0.0
        self._needs_reset = terminated
        self._obs = self._observe(ts.observation)
        return StepResult(self._obs, self._state(), native, sparse, fitness, terminated)

    def close(self) -> None:
        """Releases the environment."""
        self._env.close()

    def render(self, width: int, height: int) -> np.ndarray:
        """The frame of the task's first camera, drawn by MuJoCo's renderer."""
        return self._physics.render(height=height, width=width, camera_id=0)

    @property
    def control_timestep(self) -> float:
        return float(self._env.control_timestep())

    def _on_reset(self) -> None:
        """Hook: clears per-episode task counters (no-op by default)."""

    def _observe(self, observation: Any) -> np.ndarray:
        """The policy's observation: dm-control's, flattened (tasks may append to it)."""
        return self._flatten(observation)

    def _rewards(self, native: float) -> tuple[float, float, float]:
        """Returns ``(native_reward, sparse_reward, fitness)``; fitness is the native reward."""
        return native, self._sparse(native), native

    @abc.abstractmethod
    def _bind(self, model: Any, data: Any) -> None:
        """Caches indices and array views into the ``mujoco.MjModel`` / ``mujoco.MjData``."""
        raise NotImplementedError

    @abc.abstractmethod
    def _state(self) -> dict[str, np.ndarray]:
        """The declared state variables, computed from the cached views."""
        raise NotImplementedError

    @abc.abstractmethod
    def _sparse(self, native: float) -> float:
        """The task's sparse reward for the current physics state."""
        raise NotImplementedError


class CartpoleInstance(DmControlInstance):
    """Cart-pole: the cart slides along a rail, the pole swings about a hinge on the cart."""

    domain = "cartpole"

    def _bind(self, model: Any, data: Any) -> None:
        self._qpos, self._qvel = data.qpos, data.qvel
        self._pole = data.xmat[model.body("pole_1").id]

    def _state(self) -> dict[str, np.ndarray]:
        qpos, qvel, pole = self._qpos, self._qvel, self._pole
        return {
            "cart_position": scalar(qpos[0]),
            "cart_velocity": scalar(qvel[0]),
            "pole_angle_cos": scalar(pole[8]),
            "pole_angle_sin": scalar(pole[2]),
            "pole_angular_velocity": scalar(qvel[1]),
        }

    def _sparse(self, native: float) -> float:
        return float(abs(self._qpos[0]) <= 0.25 and self._pole[8] >= 0.995)


class CartpoleBalance(CartpoleInstance):
    """cartpole-balance: starts near upright."""

    task_name = "balance"


class CartpoleSwingup(CartpoleInstance):
    """cartpole-swingup: starts hanging down."""

    task_name = "swingup"


class PendulumSwingup(DmControlInstance):
    """pendulum-swingup: a torque-limited pendulum."""

    domain, task_name = "pendulum", "swingup"

    def _bind(self, model: Any, data: Any) -> None:
        self._qvel = data.qvel
        self._pole = data.xmat[model.body("pole").id]

    def _state(self) -> dict[str, np.ndarray]:
        pole = self._pole
        return {
            "pole_angle_cos": scalar(pole[8]),
            "pole_angle_sin": scalar(pole[2]),
            "angular_velocity": scalar(self._qvel[0]),
        }

    def _sparse(self, native: float) -> float:
        return native


class CheetahRun(DmControlInstance):
    """cheetah-run: a planar half-cheetah."""

    domain, task_name = "cheetah", "run"

    def _bind(self, model: Any, data: Any) -> None:
        self._qpos, self._qvel, self._sensors = data.qpos, data.qvel, data.sensordata
        self._speed = int(model.sensor("torso_subtreelinvel").adr[0])
        self._torso = data.xpos[model.body("torso").id]

    def _state(self) -> dict[str, np.ndarray]:
        qpos, qvel = self._qpos, self._qvel
        return {
            "forward_velocity": scalar(self._sensors[self._speed]),
            "torso_height": scalar(self._torso[2]),
            "torso_pitch": scalar(qpos[2]),
            "torso_angular_velocity": scalar(qvel[2]),
            "joint_positions": qpos[3:9].copy(),
            "joint_velocities": qvel[3:9].copy(),
        }

    def _sparse(self, native: float) -> float:
        return float(self._sensors[self._speed] >= 10.0)


class WalkerInstance(DmControlInstance):
    """Planar walker (two legs, a torso)."""

    domain = "walker"
    move_speed = 0.0

    def _bind(self, model: Any, data: Any) -> None:
        self._qpos, self._qvel, self._sensors = data.qpos, data.qvel, data.sensordata
        self._speed = int(model.sensor("torso_subtreelinvel").adr[0])
        torso = model.body("torso").id
        self._torso_pos, self._torso_rot = data.xpos[torso], data.xmat[torso]
        self._xpos = data.xpos
        self._feet = np.array([model.body("right_foot").id, model.body("left_foot").id])

    def _state(self) -> dict[str, np.ndarray]:
        qpos, qvel = self._qpos, self._qvel
        return {
            "torso_height": scalar(self._torso_pos[2]),
            "torso_upright": scalar(self._torso_rot[8]),
            "forward_velocity": scalar(self._sensors[self._speed]),
            "torso_angular_velocity": scalar(qvel[2]),
            "feet_height": self._xpos[self._feet, 2],
            "joint_positions": qpos[3:9].copy(),
            "joint_velocities": qvel[3:9].copy(),
        }

    def _sparse(self, native: float) -> float:
        standing = self._torso_pos[2] >= 1.2 and self._torso_rot[8] >= 0.9
        return float(standing and self._sensors[self._speed] >= self.move_speed)


class WalkerStand(WalkerInstance):
    """walker-stand."""

    task_name = "stand"


class WalkerWalk(WalkerInstance):
    """walker-walk."""

    task_name, move_speed = "walk", 1.0


class HopperStand(DmControlInstance):
    """hopper-stand: a one-legged planar hopper."""

    domain, task_name = "hopper", "stand"

    def _bind(self, model: Any, data: Any) -> None:
        self._qpos, self._qvel, self._sensors = data.qpos, data.qvel, data.sensordata
        self._speed = int(model.sensor("torso_subtreelinvel").adr[0])
        self._touch = np.array([model.sensor(n).adr[0] for n in ("touch_toe", "touch_heel")])
        torso, foot = model.body("torso").id, model.body("foot").id
        self._torso_pos, self._torso_rot = data.xpos[torso], data.xmat[torso]
        self._torso_com, self._foot_com = data.xipos[torso], data.xipos[foot]

    def _height_above_foot(self) -> float:
        return float(self._torso_com[2] - self._foot_com[2])

    def _state(self) -> dict[str, np.ndarray]:
        qpos, qvel = self._qpos, self._qvel
        return {
            "torso_height": scalar(self._torso_pos[2]),
            "torso_height_above_foot": scalar(self._height_above_foot()),
            "torso_upright": scalar(self._torso_rot[8]),
            "forward_velocity": scalar(self._sensors[self._speed]),
            "foot_height": scalar(self._foot_com[2]),
            "foot_touch": np.log1p(self._sensors[self._touch]),
            "joint_positions": qpos[3:7].copy(),
            "joint_velocities": qvel[3:7].copy(),
        }

    def _sparse(self, native: float) -> float:
        return float(0.6 <= self._height_above_foot() <= 2.0)


class ReacherEasy(DmControlInstance):
    """reacher-easy: a two-link planar arm and a randomly placed target."""

    domain, task_name = "reacher", "easy"

    def _bind(self, model: Any, data: Any) -> None:
        self._qpos, self._qvel = data.qpos, data.qvel
        self._target_id, self._finger_id = model.geom("target").id, model.geom("finger").id
        self._target = data.geom_xpos[self._target_id]
        self._finger = data.geom_xpos[self._finger_id]
        self._geom_size = model.geom_size
        self._radii = 0.0

    def _on_reset(self) -> None:
        size = self._geom_size
        self._radii = float(size[self._target_id, 0] + size[self._finger_id, 0])

    def _state(self) -> dict[str, np.ndarray]:
        to_target = self._target[:2] - self._finger[:2]
        return {
            "finger_to_target": to_target,
            "distance_to_target": scalar(np.sqrt(to_target @ to_target)),
            "target_size": scalar(self._radii),
            "joint_positions": self._qpos[:2].copy(),
            "joint_velocities": self._qvel[:2].copy(),
        }

    def _sparse(self, native: float) -> float:
        return native


class FingerSpin(DmControlInstance):
    """finger-spin: a two-link finger and a free-spinning body on a hinge."""

    domain, task_name = "finger", "spin"

    def _bind(self, model: Any, data: Any) -> None:
        self._sensors = data.sensordata

        def adr(name: str, axis: int = 0) -> int:
            return int(model.sensor(name).adr[0]) + axis

        # One gather per step: [hinge vel, proximal, distal, proximal vel, distal vel,
        # touch top, touch bottom, tip x, z, spinner x, z, touch-top x, z, touch-bottom x, z].
        self._gather = np.array(
            [
                adr("hinge_velocity"),
                adr("proximal"),
                adr("distal"),
                adr("proximal_velocity"),
                adr("distal_velocity"),
                adr("touchtop"),
                adr("touchbottom"),
                adr("tip"),
                adr("tip", 2),
                adr("spinner"),
                adr("spinner", 2),
                adr("touchtop_pos"),
                adr("touchtop_pos", 2),
                adr("touchbottom_pos"),
                adr("touchbottom_pos", 2),
            ]
        )

    def _state(self) -> dict[str, np.ndarray]:
        v = self._sensors[self._gather]
        spinner = v[9:11]
        return {
            "spinner_angular_velocity": v[0, ...],
            "spinner_tip_position": v[7:9] - spinner,
            "fingertip_to_spinner": spinner - 0.5 * (v[11:13] + v[13:15]),
            "fingertip_touch": np.log1p(v[5:7]),
            "joint_positions": v[1:3],
            "joint_velocities": v[3:5],
        }

    def _sparse(self, native: float) -> float:
        return native

"""The Gymnasium MuJoCo tasks (Ant-v5, Humanoid-v5) and the novel ant tasks, vectorized.

Gymnasium reads every derived field as ``mj_step`` leaves it (``stage=None``), and calls
``mj_rnePostConstraint`` for ``cfrc_ext`` (the contact forces in the observation and the
contact cost), which no batched MuJoCo call computes: the batch is persistent, and each copy's
MjData is materialized after the step to run it (about 20 µs a copy, ~10% of Ant's physics),
so the result equals Gymnasium's exactly. The reward weights and ranges are read from the
resetter's Gymnasium env, so the task's constructor arguments are honoured.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from envs._util import ActionScaler
from envs.mujoco_batch.base import MujocoSimulator, step_result
from envs.simulator import SimStep
from envs.spec import TaskInstance


class GymMujocoSimulator(MujocoSimulator):
    """Gymnasium semantics: derived fields as ``mj_step`` leaves them, plus ``cfrc_ext``."""

    stage = None
    persistent = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.env = self.resetter.env
        self.dt = float(self.env.dt)
        self.scale = ActionScaler(self.env.action_space.low, self.env.action_space.high)
        self._scratch = mujoco.MjData(self.model)
        self.cfrc_ext = np.zeros((self.num_envs, self.model.nbody, 6))

    def physics_of(self, instance: TaskInstance) -> tuple[Any, Any]:
        return instance.env.model, instance.env.data

    def substeps_of(self, instance: TaskInstance) -> int:
        return int(instance.env.frame_skip)

    def controls(self, actions: np.ndarray) -> np.ndarray:
        return self.scale(actions)

    def _step(self, actions: np.ndarray) -> SimStep:
        self.ctrl[:] = self.controls(actions)
        self.batch.step(nstep=self.substeps)
        for i in range(self.num_envs):  # Gymnasium's explicit mj_rnePostConstraint
            self.batch.get_data(i, self._scratch)
            mujoco.mj_rnePostConstraint(self.model, self._scratch)
            self.cfrc_ext[i] = self._scratch.cfrc_ext
        out = self._outputs(actions)
        bad = self._bad_count()
        out.diverged = out.diverged | (bad > self._bad)
        self._bad = bad
        return out


def up_axis(quat: np.ndarray) -> np.ndarray:
    """``[B, 3]`` world direction of each body's z axis from ``[B, 4]`` (w, x, y, z) quats."""
    w, x, y, z = quat.T
    return np.column_stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x),
                            1.0 - 2.0 * (x * x + y * y)])


def forward_axis(quat: np.ndarray) -> np.ndarray:
    """``[B, 3]`` world direction of each body's x axis from ``[B, 4]`` (w, x, y, z) quats."""
    w, x, y, z = quat.T
    return np.column_stack([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z),
                            2.0 * (x * z - w * y)])


class AntSimulator(GymMujocoSimulator):
    """ant-run: Ant-v5's observation and reward; fitness is the torso's x displacement."""

    fields = ("qpos", "qvel", "xpos")
    include_positions = False

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.torso = int(self.model.body("torso").id)
        self.prev_x = np.zeros(self.num_envs)

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        self.prev_x[i] = self.data.xpos[self.torso, 0]
        self.cfrc_ext[i] = 0.0

    def ant_state(self) -> dict[str, np.ndarray]:
        f = self.f
        return {"torso_height": f.qpos[:, 2].copy(),
                "torso_upright": up_axis(f.qpos[:, 3:7])[:, 2],
                "torso_quat": f.qpos[:, [4, 5, 6, 3]].copy(),
                "forward_velocity": f.qvel[:, 0].copy(), "lateral_velocity": f.qvel[:, 1].copy(),
                "torso_xy": f.qpos[:, 0:2].copy(), "torso_angular_velocity": f.qvel[:, 3:6].copy(),
                "joint_positions": f.qpos[:, 7:15].copy(),
                "joint_velocities": f.qvel[:, 6:14].copy()}

    def ant_step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                     np.ndarray]:
        """``(observation, Ant-v5 reward, terminated, x velocity)``."""
        f, env = self.f, self.env
        x = f.xpos[:, self.torso, 0].copy()
        x_velocity = (x - self.prev_x) / self.dt
        self.prev_x = x
        contact = np.clip(self.cfrc_ext, *env._contact_force_range)
        position = f.qpos if self.include_positions else f.qpos[:, 2:]
        obs = np.concatenate([position, f.qvel, contact[:, 1:].reshape(self.num_envs, -1)],
                             axis=1)
        low, high = env._healthy_z_range
        finite = np.isfinite(f.qpos).all(axis=1) & np.isfinite(f.qvel).all(axis=1)
        healthy = finite & (low <= f.qpos[:, 2]) & (f.qpos[:, 2] <= high)
        reward = (x_velocity * env._forward_reward_weight + healthy * env._healthy_reward
                  - (env._ctrl_cost_weight * np.square(actions).sum(axis=1)
                     + env._contact_cost_weight * np.square(contact).sum(axis=(1, 2))))
        terminated = ~healthy & env._terminate_when_unhealthy
        return obs, reward, terminated, x_velocity

    def _outputs(self, actions: np.ndarray) -> SimStep:
        obs, reward, terminated, x_velocity = self.ant_step(actions)
        sparse = x_velocity >= self.resetter._SPARSE_SPEED
        return step_result(obs, self.ant_state(), reward, sparse, x_velocity * self.dt,
                           terminated)


class HumanoidSimulator(GymMujocoSimulator):
    """humanoid-run: Humanoid-v5's observation and reward; fitness is the centre-of-mass x
    displacement."""

    fields = ("qpos", "qvel", "xipos", "cinert", "cvel", "qfrc_actuator", "subtree_com")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.mass = self.model.body_mass[:, None].copy()
        self.prev_mass_x = np.zeros(self.num_envs)
        self.prev_com = np.zeros((self.num_envs, 3))

    def _mass_x(self, xipos: np.ndarray) -> np.ndarray:
        return (np.sum(self.mass * xipos, axis=-2) / np.sum(self.mass))[..., 0]

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        self.prev_mass_x[i] = self._mass_x(self.data.xipos)
        self.prev_com[i] = self.data.subtree_com[0]
        self.cfrc_ext[i] = 0.0

    def _outputs(self, actions: np.ndarray) -> SimStep:
        f, env, b = self.f, self.env, self.num_envs
        mass_x = self._mass_x(f.xipos)
        x_velocity = (mass_x - self.prev_mass_x) / self.dt
        self.prev_mass_x = mass_x
        obs = np.concatenate([f.qpos[:, 2:], f.qvel, f.cinert[:, 1:].reshape(b, -1),
                              f.cvel[:, 1:].reshape(b, -1), f.qfrc_actuator[:, 6:],
                              self.cfrc_ext[:, 1:].reshape(b, -1)], axis=1)
        low, high = env._healthy_z_range
        healthy = (low < f.qpos[:, 2]) & (f.qpos[:, 2] < high)
        contact = np.clip(env._contact_cost_weight * np.square(self.cfrc_ext).sum(axis=(1, 2)),
                          *env._contact_cost_range)
        reward = (env._forward_reward_weight * x_velocity + healthy * env._healthy_reward
                  - (env._ctrl_cost_weight * np.square(self.ctrl).sum(axis=1) + contact))
        com = f.subtree_com[:, 0].copy()
        com_velocity = (com - self.prev_com) / self.dt
        self.prev_com = com
        state = {"torso_height": f.qpos[:, 2].copy(),
                 "torso_upright": up_axis(f.qpos[:, 3:7])[:, 2],
                 "torso_quat": f.qpos[:, [4, 5, 6, 3]].copy(),
                 "forward_velocity": com_velocity[:, 0].copy(),
                 "lateral_velocity": com_velocity[:, 1].copy(), "com_velocity": com_velocity,
                 "torso_angular_velocity": f.qvel[:, 3:6].copy(),
                 "joint_positions": f.qpos[:, 7:24].copy(),
                 "joint_velocities": f.qvel[:, 6:23].copy()}
        sparse = com_velocity[:, 0] >= self.resetter._SPARSE_SPEED
        terminated = ~healthy & env._terminate_when_unhealthy
        return step_result(obs, state, reward, sparse, com_velocity[:, 0] * self.dt,
                           terminated)

"""The dm-control suite tasks on the MuJoCo backend, vectorized over the batch.

Each class mirrors one per-copy class of ``envs._dm_instances`` (the reference in the tests):
the same observation (dm-control's, flattened in its dict order), state variables, native
reward (dm-control's own, with its ``tolerance``), sparse reward and fitness, computed with
numpy on ``[B, ...]`` views of the batch's MjData fields.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from dm_control.utils.rewards import tolerance

from envs.mujoco_batch.base import MujocoSimulator, step_result
from envs.simulator import SimStep
from envs.spec import TaskInstance

COS_8_DEGREES = float(np.cos(np.deg2rad(8)))


class DmControlSimulator(MujocoSimulator):
    """dm-control semantics: ``mj_step1`` after the last substep (``stage=VEL``)."""

    def physics_of(self, instance: TaskInstance) -> tuple[Any, Any]:
        physics = instance.env.physics
        return physics.model.ptr, physics.data.ptr

    def substeps_of(self, instance: TaskInstance) -> int:
        return int(instance.env._n_sub_steps)

    def body(self, name: str) -> int:
        return int(self.model.body(name).id)

    def sensor(self, name: str) -> int:
        return int(self.model.sensor(name).adr[0])


class CartpoleSimulator(DmControlSimulator):
    """cartpole-balance and cartpole-swingup (and the physics of cartpole-park)."""

    fields = ("qpos", "qvel", "xmat")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.pole = self.body("pole_1")

    def cartpole_state(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        f = self.f
        cos, sin = f.xmat[:, self.pole, 8], f.xmat[:, self.pole, 2]
        obs = np.column_stack([f.qpos[:, 0], cos, sin, f.qvel[:, 0], f.qvel[:, 1]])
        state = {"cart_position": f.qpos[:, 0].copy(), "cart_velocity": f.qvel[:, 0].copy(),
                 "pole_angle_cos": cos.copy(), "pole_angle_sin": sin.copy(),
                 "pole_angular_velocity": f.qvel[:, 1].copy()}
        return obs, state

    def _outputs(self, actions: np.ndarray) -> SimStep:
        obs, state = self.cartpole_state()
        upright = (state["pole_angle_cos"] + 1) / 2
        centered = (1 + tolerance(state["cart_position"], margin=2)) / 2
        small_control = (4 + tolerance(self.ctrl[:, 0], margin=1, value_at_margin=0,
                                       sigmoid="quadratic")) / 5
        small_velocity = (1 + tolerance(state["pole_angular_velocity"], margin=5)) / 2
        native = upright * small_control * small_velocity * centered
        sparse = (np.abs(state["cart_position"]) <= 0.25) & (state["pole_angle_cos"] >= 0.995)
        return step_result(obs, state, native, sparse, native)


class PendulumSimulator(DmControlSimulator):
    fields = ("qvel", "xmat")

    def _outputs(self, actions: np.ndarray) -> SimStep:
        pole = self.body("pole")
        cos, sin = self.f.xmat[:, pole, 8].copy(), self.f.xmat[:, pole, 2].copy()
        velocity = self.f.qvel[:, 0].copy()
        obs = np.column_stack([cos, sin, velocity])
        native = tolerance(cos, (COS_8_DEGREES, 1))
        state = {"pole_angle_cos": cos, "pole_angle_sin": sin, "angular_velocity": velocity}
        return step_result(obs, state, native, native, native)


class CheetahSimulator(DmControlSimulator):
    fields = ("qpos", "qvel", "xpos", "sensordata")

    def _outputs(self, actions: np.ndarray) -> SimStep:
        f = self.f
        speed = f.sensordata[:, self.sensor("torso_subtreelinvel")].copy()
        obs = np.concatenate([f.qpos[:, 1:], f.qvel], axis=1)
        native = tolerance(speed, (10.0, float("inf")), margin=10.0, value_at_margin=0,
                           sigmoid="linear")
        state = {"forward_velocity": speed, "torso_height": f.xpos[:, self.body("torso"), 2].copy(),
                 "torso_pitch": f.qpos[:, 2].copy(), "torso_angular_velocity": f.qvel[:, 2].copy(),
                 "joint_positions": f.qpos[:, 3:9].copy(),
                 "joint_velocities": f.qvel[:, 3:9].copy()}
        return step_result(obs, state, native, speed >= 10.0, native)


class WalkerSimulator(DmControlSimulator):
    fields = ("qpos", "qvel", "xpos", "xmat", "sensordata")

    def _outputs(self, actions: np.ndarray) -> SimStep:
        f, torso = self.f, self.body("torso")
        move_speed = self.resetter.move_speed
        speed = f.sensordata[:, self.sensor("torso_subtreelinvel")].copy()
        height, upright = f.xpos[:, torso, 2].copy(), f.xmat[:, torso, 8].copy()
        orientations = f.xmat[:, 1:][:, :, [0, 2]].reshape(self.num_envs, -1)
        obs = np.concatenate([orientations, height[:, None], f.qvel], axis=1)
        standing = tolerance(height, (1.2, float("inf")), margin=0.6)
        stand = (3 * standing + (1 + upright) / 2) / 4
        native = stand
        if move_speed:
            move = tolerance(speed, (move_speed, float("inf")), margin=move_speed / 2,
                             value_at_margin=0.5, sigmoid="linear")
            native = stand * (5 * move + 1) / 6
        feet = [self.body("right_foot"), self.body("left_foot")]
        state = {"torso_height": height, "torso_upright": upright, "forward_velocity": speed,
                 "torso_angular_velocity": f.qvel[:, 2].copy(), "feet_height": f.xpos[:, feet, 2],
                 "joint_positions": f.qpos[:, 3:9].copy(),
                 "joint_velocities": f.qvel[:, 3:9].copy()}
        sparse = (height >= 1.2) & (upright >= 0.9) & (speed >= move_speed)
        return step_result(obs, state, native, sparse, native)


class HopperSimulator(DmControlSimulator):
    fields = ("qpos", "qvel", "xpos", "xmat", "xipos", "sensordata")

    def _outputs(self, actions: np.ndarray) -> SimStep:
        f, torso, foot = self.f, self.body("torso"), self.body("foot")
        touch = np.log1p(f.sensordata[:, [self.sensor("touch_toe"), self.sensor("touch_heel")]])
        obs = np.concatenate([f.qpos[:, 1:], f.qvel, touch], axis=1)
        above_foot = f.xipos[:, torso, 2] - f.xipos[:, foot, 2]
        standing = tolerance(above_foot, (0.6, 2.0))
        small_control = tolerance(self.ctrl, margin=1, value_at_margin=0, sigmoid="quadratic")
        native = standing * (small_control.mean(axis=1) + 4) / 5
        state = {"torso_height": f.xpos[:, torso, 2].copy(),
                 "torso_height_above_foot": above_foot,
                 "torso_upright": f.xmat[:, torso, 8].copy(),
                 "forward_velocity": f.sensordata[:, self.sensor("torso_subtreelinvel")].copy(),
                 "foot_height": f.xipos[:, foot, 2].copy(), "foot_touch": touch,
                 "joint_positions": f.qpos[:, 3:7].copy(),
                 "joint_velocities": f.qvel[:, 3:7].copy()}
        return step_result(obs, state, native, standing, native)


class ReacherSimulator(DmControlSimulator):
    """reacher-easy: the target moves each episode; it is a world geom with no contacts, so
    its position is kept per copy in numpy rather than in the batch's model."""

    fields = ("qpos", "qvel", "geom_xpos")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.target_geom = int(self.model.geom("target").id)
        self.finger_geom = int(self.model.geom("finger").id)
        self.target = np.zeros((self.num_envs, 2))
        self.radii = np.zeros(self.num_envs)

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        size = self.model.geom_size
        self.target[i] = self.model.geom_pos[self.target_geom, :2]
        self.radii[i] = size[self.target_geom, 0] + size[self.finger_geom, 0]

    def _outputs(self, actions: np.ndarray) -> SimStep:
        f = self.f
        to_target = self.target - f.geom_xpos[:, self.finger_geom, :2]
        distance = np.sqrt(np.einsum("bi,bi->b", to_target, to_target))
        obs = np.concatenate([f.qpos[:, :2], to_target, f.qvel[:, :2]], axis=1)
        native = np.where(distance <= self.radii, 1.0, 0.0)
        state = {"finger_to_target": to_target, "distance_to_target": distance,
                 "target_size": self.radii.copy(), "joint_positions": f.qpos[:, :2].copy(),
                 "joint_velocities": f.qvel[:, :2].copy()}
        return step_result(obs, state, native, native, native)


class FingerSimulator(DmControlSimulator):
    fields = ("sensordata",)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        adr = self.sensor
        self.gather = np.array([
            adr("hinge_velocity"), adr("proximal"), adr("distal"), adr("proximal_velocity"),
            adr("distal_velocity"), adr("touchtop"), adr("touchbottom"), adr("tip"),
            adr("tip") + 2, adr("spinner"), adr("spinner") + 2, adr("touchtop_pos"),
            adr("touchtop_pos") + 2, adr("touchbottom_pos"), adr("touchbottom_pos") + 2])

    def _outputs(self, actions: np.ndarray) -> SimStep:
        v = self.f.sensordata[:, self.gather]
        spinner = v[:, 9:11]
        tip = v[:, 7:9] - spinner
        touch = np.log1p(v[:, 5:7])
        obs = np.concatenate([v[:, 1:3], tip, v[:, [3, 4, 0]], touch], axis=1)
        native = (v[:, 0] <= -15.0).astype(np.float64)
        state = {"spinner_angular_velocity": v[:, 0].copy(), "spinner_tip_position": tip,
                 "fingertip_to_spinner": spinner - 0.5 * (v[:, 11:13] + v[:, 13:15]),
                 "fingertip_touch": touch, "joint_positions": v[:, 1:3].copy(),
                 "joint_velocities": v[:, 3:5].copy()}
        return step_result(obs, state, native, native, native)

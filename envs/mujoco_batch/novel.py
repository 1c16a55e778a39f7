"""The novel tasks on the MuJoCo backend: their success counters, vectorized over the batch.

The physics is that of the task they extend (cart-pole, Ant-v5); what is new is per-copy
bookkeeping (hold counters, a phase, a latched success), kept here as ``[B]`` arrays and
cleared when a copy resets. The constants come from :mod:`envs.novel_tasks`, the per-copy
reference.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs import novel_tasks as ref
from envs.mujoco_batch.base import step_result
from envs.mujoco_batch.dm_tasks import CartpoleSimulator
from envs.mujoco_batch.gym_tasks import AntSimulator, forward_axis, up_axis
from envs.simulator import SimStep


class HoldCounters:
    """``[B]`` run lengths of a condition and a latch once it held ``hold`` steps."""

    def __init__(self, num_envs: int, hold: int) -> None:
        self.hold = hold
        self.steps = np.zeros(num_envs)
        self.succeeded = np.zeros(num_envs, bool)

    def reset(self, i: int) -> None:
        self.steps[i], self.succeeded[i] = 0.0, False

    def update(self, condition: np.ndarray) -> np.ndarray:
        """Records one step of every copy; returns where the condition is held long enough."""
        self.steps = np.where(condition, self.steps + 1.0, 0.0)
        holding = self.steps >= self.hold
        self.succeeded |= holding
        return holding


class CartpoleParkSimulator(CartpoleSimulator):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.counters = HoldCounters(self.num_envs, ref.PARK_HOLD)

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        self.counters.reset(i)

    def _outputs(self, actions: np.ndarray) -> SimStep:
        obs, state = self.cartpole_state()
        offset = state["cart_position"] - ref.PARK_X
        parked = (np.abs(offset) < ref.PARK_TOLERANCE) & (state["pole_angle_cos"] > ref.PARK_COS)
        holding = self.counters.update(parked)
        state["cart_to_target"] = offset
        state["parked_steps"] = self.counters.steps.copy()
        obs = np.concatenate([obs, self.counters.steps[:, None]], axis=1)
        return step_result(obs, state, 0.0, holding, self.counters.succeeded)


class AntLieDownSimulator(AntSimulator):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.counters = HoldCounters(self.num_envs, ref.LIE_DOWN_HOLD)

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        super()._on_reset(i, observation)
        self.counters.reset(i)

    def _outputs(self, actions: np.ndarray) -> SimStep:
        obs, _, terminated, _ = self.ant_step(actions)
        up = up_axis(self.f.qpos[:, 3:7])
        holding = self.counters.update(-up[:, 2] > ref.LIE_DOWN_THRESHOLD)
        state = {**self.ant_state(), "torso_z_axis": up, "upside_down": -up[:, 2],
                 "upside_down_steps": self.counters.steps.copy()}
        obs = np.concatenate([obs, self.counters.steps[:, None]], axis=1)
        return step_result(obs, state, 0.0, holding, self.counters.succeeded, terminated)


class AntPatrolReturnSimulator(AntSimulator):
    """Phase 0 heads to the checkpoint, phase 1 back to the start; success latches."""

    include_positions = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.phase = np.zeros(self.num_envs)
        self.succeeded = np.zeros(self.num_envs, bool)

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        super()._on_reset(i, observation)
        self.phase[i], self.succeeded[i] = 0.0, False

    def _outputs(self, actions: np.ndarray) -> SimStep:
        obs, _, terminated, _ = self.ant_step(actions)
        xy = self.f.qpos[:, 0:2]
        to_checkpoint, to_start = np.asarray(ref.CHECKPOINT) - xy, -xy
        at_checkpoint = np.hypot(*to_checkpoint.T) < ref.GOAL_RADIUS
        at_start = np.hypot(*to_start.T) < ref.GOAL_RADIUS
        first = (self.phase == 0) & at_checkpoint
        back = (self.phase == 1) & ~self.succeeded & at_start
        self.phase = np.where(first, 1.0, self.phase)
        self.succeeded |= back
        goal = np.where(self.phase[:, None] > 0, to_start, to_checkpoint)
        distance = np.hypot(*goal.T)
        heading = forward_axis(self.f.qpos[:, 3:7])[:, :2]
        norm = np.hypot(*heading.T)
        state = {**self.ant_state(), "phase": self.phase.copy(),
                 "distance_to_checkpoint": np.hypot(*to_checkpoint.T),
                 "distance_to_start": np.hypot(*to_start.T), "distance_to_goal": distance,
                 "direction_to_goal": goal / np.maximum(distance, 1e-9)[:, None],
                 "torso_heading": heading / np.where(norm > 0, norm, 1.0)[:, None]}
        obs = np.concatenate([obs, self.phase[:, None], goal], axis=1)
        return step_result(obs, state, 0.0, first | back, self.succeeded.copy(), terminated)

"""Novel tasks with no human-designed reward: ant-lie-down, ant-patrol-return, cartpole-park.

Each is a success task: per-step fitness is 1 from the step the goal is achieved to the end of
the episode (latched), 0 before, and the score (``score_reduction="max"``) is 1 for a success.
The native reward is always 0. Sparse rewards:

- ant-lie-down: 1 on every step the ant has been belly-up for at least 20 consecutive steps.
- ant-patrol-return: 1 on the step the ant reaches the current phase's goal (the checkpoint,
  then the start), 0 otherwise.
- cartpole-park: 1 on every step the pole has been upright with the cart parked for at least
  100 consecutive steps.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from envs._dm_instances import CartpoleInstance
from envs._util import HoldCounter, quat_forward_axis, quat_up_axis, scalar
from envs.dm_control_variables import CARTPOLE_VARIABLES
from envs.gym_mujoco_tasks import AntInstance, ant_variables
from envs.spec import TaskSpec, state_variables

LIE_DOWN_THRESHOLD = 0.9
LIE_DOWN_HOLD = 20
CHECKPOINT = (3.0, 0.0)
GOAL_RADIUS = 0.5
PARK_X = 1.0
PARK_TOLERANCE = 0.25
PARK_COS = 0.95
PARK_HOLD = 100


class AntLieDown(AntInstance):
    """ant-lie-down: Ant-v5 that never terminates; success is lying belly-up for 20 steps.

    The observation is Ant-v5's (105 values) and the belly-up counter: 106 values.
    """

    def __init__(self) -> None:
        super().__init__(terminate_when_unhealthy=False)
        self._hold = HoldCounter(LIE_DOWN_HOLD)
        self._up_axis = (0.0, 0.0, 1.0)

    def _on_reset(self) -> None:
        self._hold.reset()
        self._up_axis = quat_up_axis(self._data.qpos[3:7])

    def _rewards(self, native: float, info: dict[str, Any]) -> tuple[float, float, float]:
        self._up_axis = quat_up_axis(self._data.qpos[3:7])
        holding = self._hold.update(-self._up_axis[2] > LIE_DOWN_THRESHOLD)
        return 0.0, float(holding), float(self._hold.succeeded)

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        """Ant-v5's observation and the belly-up counter (the reward may read it)."""
        return np.concatenate((obs, (self._hold.steps,)))

    def _state(self) -> dict[str, np.ndarray]:
        state = super()._state()
        state["torso_z_axis"] = np.array(self._up_axis)
        state["upside_down"] = scalar(-self._up_axis[2])
        state["upside_down_steps"] = scalar(self._hold.steps)
        return state


class AntPatrolReturn(AntInstance):
    """ant-patrol-return: run to a checkpoint 3 m ahead, then back to the start.

    The observation is Ant-v5's with the torso's x, y kept (107 values), followed by the phase
    and the world-frame vector [dx, dy] from the torso to the current goal: 110 values.
    """

    def __init__(self) -> None:
        super().__init__(exclude_current_positions_from_observation=False)
        self._phase = 0
        self._succeeded = False
        self._to_checkpoint = (0.0, 0.0)
        self._to_start = (0.0, 0.0)

    def _on_reset(self) -> None:
        self._phase = 0
        self._succeeded = False
        self._measure()

    def _measure(self) -> None:
        x, y = float(self._data.qpos[0]), float(self._data.qpos[1])
        self._to_checkpoint = (CHECKPOINT[0] - x, CHECKPOINT[1] - y)
        self._to_start = (-x, -y)

    def _goal_vector(self) -> tuple[float, float]:
        return self._to_start if self._phase else self._to_checkpoint

    def _rewards(self, native: float, info: dict[str, Any]) -> tuple[float, float, float]:
        self._measure()
        reached = False
        if self._phase == 0 and math.hypot(*self._to_checkpoint) < GOAL_RADIUS:
            self._phase, reached = 1, True
        elif self._phase == 1 and not self._succeeded and math.hypot(*self._to_start) < GOAL_RADIUS:
            self._succeeded, reached = True, True
        return 0.0, float(reached), float(self._succeeded)

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        dx, dy = self._goal_vector()
        return np.concatenate((obs, (self._phase, dx, dy)))

    def _state(self) -> dict[str, np.ndarray]:
        state = super()._state()
        dx, dy = self._goal_vector()
        distance = math.hypot(dx, dy)
        heading = quat_forward_axis(self._data.qpos[3:7])
        norm = math.hypot(heading[0], heading[1]) or 1.0
        state["phase"] = scalar(self._phase)
        state["distance_to_checkpoint"] = scalar(math.hypot(*self._to_checkpoint))
        state["distance_to_start"] = scalar(math.hypot(*self._to_start))
        state["distance_to_goal"] = scalar(distance)
        state["direction_to_goal"] = np.array((dx, dy)) / max(distance, 1e-9)
        state["torso_heading"] = np.array((heading[0] / norm, heading[1] / norm))
        return state


class CartpolePark(CartpoleInstance):
    """cartpole-park: swing up, then balance with the cart parked at x = +1 m.

    The observation is the cart-pole's (5 values) and the parked-steps counter: 6 values.
    """

    def __init__(self) -> None:
        super().__init__()
        self._hold = HoldCounter(PARK_HOLD)

    def _load(self) -> Any:
        from dm_control.rl import control
        from dm_control.suite import cartpole

        class _ParkTask(cartpole.Balance):
            """The swing-up start, with no reward of its own (the instance scores it)."""

            def get_reward(self, physics: Any) -> float:
                return 0.0

        physics = cartpole.Physics.from_xml_string(*cartpole.get_model_and_assets())
        return control.Environment(physics, _ParkTask(swing_up=True, sparse=False))

    def _on_reset(self) -> None:
        self._hold.reset()

    def _observe(self, observation: Any) -> np.ndarray:
        """The cart-pole observation and the parked-steps counter (the reward may read it)."""
        return np.concatenate((self._flatten(observation), (self._hold.steps,)))

    def _rewards(self, native: float) -> tuple[float, float, float]:
        parked = abs(self._qpos[0] - PARK_X) < PARK_TOLERANCE and self._pole[8] > PARK_COS
        holding = self._hold.update(bool(parked))
        return 0.0, float(holding), float(self._hold.succeeded)

    def _state(self) -> dict[str, np.ndarray]:
        state = super()._state()
        state["cart_to_target"] = scalar(self._qpos[0] - PARK_X)
        state["parked_steps"] = scalar(self._hold.steps)
        return state


def _success_spec(name: str, description: str, **kwargs: Any) -> TaskSpec:
    """A novel success task: score is the success rate, no native reward."""
    return TaskSpec(
        name=name,
        description=description,
        score_reduction="max",
        score_range=(0.0, 1.0),
        score_name="success rate",
        has_native_reward=False,
        **kwargs,
    )


_LIE_DOWN_VARIABLES = {
    **ant_variables(terminates=False),
    **state_variables(
        (
            "torso_z_axis",
            (3,),
            "World-frame direction of the torso's 'up' axis (the side "
            "the legs point away from): [0, 0, 1] standing, [0, 0, -1] belly-up.",
            "",
        ),
        (
            "upside_down",
            (),
            "How upside down the torso is: -torso_z_axis[2]; 1 fully "
            "belly-up, 0 on its side, -1 standing normally. Success needs > 0.9.",
            "",
        ),
        (
            "upside_down_steps",
            (),
            "Consecutive steps so far with upside_down > 0.9 (success at 20); the policy "
            "observes it too.",
            "steps",
        ),
    ),
}

_PATROL_VARIABLES = {
    **ant_variables(terminates=True),
    **state_variables(
        (
            "phase",
            (),
            "0 while heading to the checkpoint at (3, 0); 1 after reaching it, "
            "while heading back to the start (0, 0).",
            "",
        ),
        ("distance_to_checkpoint", (), "Torso distance (in x-y) to the checkpoint (3, 0).", "m"),
        ("distance_to_start", (), "Torso distance (in x-y) to the start (0, 0).", "m"),
        (
            "distance_to_goal",
            (),
            "Torso distance (in x-y) to the current goal: the "
            "checkpoint in phase 0, the start in phase 1.",
            "m",
        ),
        (
            "direction_to_goal",
            (2,),
            "Unit vector [x, y] in the world from the torso towards the current goal.",
            "",
        ),
        (
            "torso_heading",
            (2,),
            "Unit vector [x, y] in the world along the torso's own "
            "x axis (its 'facing' direction, projected on the floor).",
            "",
        ),
    ),
}

SPECS: tuple[TaskSpec, ...] = (
    _success_spec(
        "ant-lie-down",
        "A four-legged 'ant' robot (a round torso with four legs of two joints each) stands on "
        "a flat floor; actions are torques at the eight joints. Turn over and lie on its back: "
        "belly up with the feet pointing at the sky (the torso within about 25 degrees of "
        "fully inverted), and stay like that for 20 consecutive steps (1 second). The "
        "episode does not end when the ant falls over.",
        action_dim=8,
        observation_dim=106,
        state_variables=_LIE_DOWN_VARIABLES,
        episode_length=500,
        factory=AntLieDown,
        batched="envs.mujoco_batch.novel:AntLieDownSimulator",
        frames_per_candidate=500_000,
        source="gymnasium",
        tags=("novel", "locomotion"),
    ),
    _success_spec(
        "ant-patrol-return",
        "A four-legged 'ant' robot (a round torso with four legs of two joints each) starts at "
        "the origin of a flat floor; actions are torques at the eight joints. Walk to a "
        "checkpoint 3 m ahead at (x, y) = (3, 0) until the torso is within 0.5 m of it, then "
        "turn around and come back until the torso is within 0.5 m of the start (0, 0). "
        "Success is completing the round trip within the episode. The episode ends early if "
        "the torso drops below 0.2 m or rises above 1.0 m (the ant falls or flips).",
        action_dim=8,
        observation_dim=110,
        state_variables=_PATROL_VARIABLES,
        episode_length=1000,
        factory=AntPatrolReturn,
        batched="envs.mujoco_batch.novel:AntPatrolReturnSimulator",
        frames_per_candidate=1_000_000,
        source="gymnasium",
        tags=("novel", "locomotion", "navigation"),
    ),
    _success_spec(
        "cartpole-park",
        "A pole is hinged to a cart that slides along a rail from x = -1.8 to +1.8 m; the "
        "action is the force on the cart. The pole starts hanging down with the cart at the "
        "centre. Swing the pole up and balance it upright (within about 18 degrees of "
        "vertical) with the cart parked at x = +1.0 m (within 0.25 m of it), not at the "
        "centre, and hold that for 100 consecutive steps (1 second).",
        action_dim=1,
        observation_dim=6,
        state_variables={
            **CARTPOLE_VARIABLES,
            **state_variables(
                (
                    "cart_to_target",
                    (),
                    "Cart position minus the parking spot x = +1.0: 0 when "
                    "parked exactly, < 0 when the cart is left of the spot.",
                    "m",
                ),
                (
                    "parked_steps",
                    (),
                    "Consecutive steps so far with the pole upright "
                    "(pole_angle_cos > 0.95) and |cart_to_target| < 0.25 (success at 100); "
                    "the policy observes it too.",
                    "steps",
                ),
            ),
        },
        episode_length=1000,
        factory=CartpolePark,
        batched="envs.mujoco_batch.novel:CartpoleParkSimulator",
        frames_per_candidate=300_000,
        source="dm_control",
        tags=("novel", "classic"),
    ),
)

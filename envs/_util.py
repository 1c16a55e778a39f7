"""Small helpers shared by the built-in task modules (private to ``envs``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

Flattener = Callable[[Mapping[str, np.ndarray]], np.ndarray]


def scalar(value: float) -> np.ndarray:
    """A fresh 0-d float64 array holding ``value``."""
    return np.array(value, dtype=np.float64)


class ActionScaler:
    """Maps actions from ``[-1, 1]`` to a simulator's ``[low, high]`` box.

    Where the box already is ``[-1, 1]`` the action passes through untouched (no copy); the
    simulators clamp controls to their actuator ranges themselves.
    """

    def __init__(self, low: np.ndarray, high: np.ndarray) -> None:
        low = np.asarray(low, dtype=np.float64)
        high = np.asarray(high, dtype=np.float64)
        self.identity = bool(np.all(low == -1.0) and np.all(high == 1.0))
        self._center = (high + low) / 2.0
        self._half = (high - low) / 2.0

    def __call__(self, action: np.ndarray) -> np.ndarray:
        if self.identity:
            return action
        return self._center + self._half * action


def make_flattener(example: Mapping[str, np.ndarray]) -> Flattener:
    """A function concatenating an observation dict (in its order) into one float64 vector.

    The fast path (every entry already 1-d) skips the per-entry ``ravel``.
    """
    if all(np.ndim(v) == 1 for v in example.values()):
        return lambda obs: np.concatenate(tuple(obs.values()), dtype=np.float64)
    return lambda obs: np.concatenate([np.ravel(v) for v in obs.values()], dtype=np.float64)


def quat_up_axis(q: np.ndarray) -> tuple[float, float, float]:
    """World-frame direction of a body's local z axis, from its ``(w, x, y, z)`` quaternion."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)


def quat_forward_axis(q: np.ndarray) -> tuple[float, float, float]:
    """World-frame direction of a body's local x axis, from its ``(w, x, y, z)`` quaternion."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)


class HoldCounter:
    """Counts consecutive steps a condition holds; success latches once it held ``hold`` steps.

    Attributes:
        hold: Consecutive steps needed for success.
        steps: Current run length of steps with the condition true.
        succeeded: Whether the condition has held ``hold`` steps at some point this episode.
    """

    def __init__(self, hold: int) -> None:
        self.hold = hold
        self.steps = 0
        self.succeeded = False

    def reset(self) -> None:
        """Clears the counter and the latch for a new episode."""
        self.steps = 0
        self.succeeded = False

    def update(self, condition: bool) -> bool:
        """Records one step; returns whether the condition is held long enough right now."""
        self.steps = self.steps + 1 if condition else 0
        holding = self.steps >= self.hold
        self.succeeded = self.succeeded or holding
        return holding

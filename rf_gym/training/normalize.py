"""Running normalization of observations and rewards, batched over the copies.

The semantics are Gymnasium's ``NormalizeObservation`` and ``NormalizeReward`` (the recipe
CleanRL's PPO uses on continuous control), on Gymnasium's own ``RunningMeanStd``: an
observation is normalized once, when it arrives, with the statistics of every observation
seen so far, and clipped to ``[-clip, clip]``; a reward is divided by the running standard
deviation of each copy's discounted return. Reward scaling makes PPO's updates insensitive to
the scale a candidate reward happens to have; the designed reward the feedback reports is
the unscaled one.
"""

from __future__ import annotations

import copy

import numpy as np
from gymnasium.wrappers.utils import RunningMeanStd

EPSILON = 1e-8
CLIP = 10.0


class ObservationNormalizer:
    """Normalizes ``[n, dim]`` observations by running mean and variance."""

    def __init__(self, dim: int, clip: float = CLIP) -> None:
        self.rms = RunningMeanStd(shape=(dim,))
        self.clip = clip
        self.frozen = False

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if not self.frozen and len(obs):
            self.rms.update(obs)
        scaled = (obs - self.rms.mean) / np.sqrt(self.rms.var + EPSILON)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)

    def frozen_copy(self) -> ObservationNormalizer:
        """A copy whose statistics no longer change (for evaluation)."""
        out = copy.deepcopy(self)
        out.frozen = True
        return out


class ReturnScaler:
    """Divides each copy's reward by the running std of its discounted return."""

    def __init__(self, num_envs: int, gamma: float) -> None:
        self.rms = RunningMeanStd(shape=())
        self.returns = np.zeros(num_envs)
        self.gamma = gamma

    def __call__(self, reward: np.ndarray, done: np.ndarray) -> np.ndarray:
        self.returns = self.returns * self.gamma + reward
        self.rms.update(self.returns)
        self.returns[done] = 0.0
        return (reward / np.sqrt(self.rms.var + EPSILON)).astype(np.float32)

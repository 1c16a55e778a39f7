"""Shared inputs of the reward-sandbox tests: a toy task, a Eureka-style reply, builders."""

from __future__ import annotations

import torch

from envs.spec import StateVariable, TaskSpec
from rf_gym.reward import RewardProgram, compile_reward

TIMEOUT_S = 3.0
MEMORY_MB = 64  # touching pages is slow on shared machines; a small cap fails fast


def no_simulator():
    raise RuntimeError("the sandbox tests never build a simulator")


TASK = TaskSpec(
    name="toy",
    description="Stay at height 1 while moving forward.",
    action_dim=2,
    observation_dim=4,
    state_variables={
        "height": StateVariable("height", (), "torso height", "m"),
        "vel": StateVariable("vel", (3,), "torso velocity", "m/s"),
    },
    episode_length=10,
    score_reduction="sum",
    score_range=(0.0, 1.0),
    factory=no_simulator,
)

EUREKA_REPLY = '''
# Reward for the toy task.
import torch
import math
from typing import Dict, Tuple
from torch import Tensor


@torch.jit.script
def _upright_bonus(height: torch.Tensor, target: float, temperature: float) -> torch.Tensor:
    return torch.exp(-torch.abs(height - target) / temperature)


def compute_reward(state: Dict[str, Tensor], action: Tensor) -> Tuple[Tensor, Dict[str, Tensor]]:
    """Stay at height 1 while moving forward, with small actions."""
    height_temperature: float = 0.25
    velocity_temperature = 2.0
    target_height = 1.0

    upright = _upright_bonus(state["height"], target_height, height_temperature)
    forward_velocity = state["vel"][:, 0]
    speed_reward = torch.tanh(forward_velocity / velocity_temperature)
    action_cost = 0.01 * torch.sum(action ** 2, dim=-1)

    reward = upright + 0.5 * speed_reward - action_cost
    components = {
        "upright": upright,
        "speed": speed_reward,
        "action_cost": -action_cost,
    }
    return reward, components

'''


def inputs() -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    state = {
        "height": torch.tensor([1.0, 1.25, 0.5, 2.0]),
        "vel": torch.tensor([[0.0, 9, 9], [2.0, 9, 9], [-2.0, 9, 9], [1.0, 9, 9]]),
    }
    action = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5]])
    return state, action


def body(*lines: str) -> str:
    return "import torch\n\ndef compute_reward(state, action):\n" + "".join(
        f"    {line}\n" for line in lines
    )


def compile_code(code: str, **kwargs) -> RewardProgram:
    kwargs = {"timeout_s": TIMEOUT_S, "memory_mb": MEMORY_MB} | kwargs
    return compile_reward(code, TASK, **kwargs)

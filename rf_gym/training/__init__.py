"""The inner trainer: batched TorchRL env, PPO from TorchRL's parts, evaluation, feedback.

All TorchRL imports of rf_gym live in this package.
"""

from __future__ import annotations

from rf_gym.training.batched_env import BatchedTaskEnv
from rf_gym.training.evaluation import evaluate, random_policy_scores
from rf_gym.training.feedback import (
    FAILURE_KINDS,
    FeedbackOptions,
    build_feedback,
    failure_feedback,
)
from rf_gym.training.limits import DEFAULT_LIMITS, TrainingLimits
from rf_gym.training.plan import TrainingPlan
from rf_gym.training.ppo import PPOConfig
from rf_gym.training.result import SCORES, TrainingResult, combine_seeds, rescore, standard_error
from rf_gym.training.trainer import train

__all__ = [
    "FAILURE_KINDS",
    "SCORES",
    "BatchedTaskEnv",
    "DEFAULT_LIMITS",
    "FeedbackOptions",
    "PPOConfig",
    "TrainingLimits",
    "TrainingPlan",
    "TrainingResult",
    "build_feedback",
    "combine_seeds",
    "failure_feedback",
    "random_policy_scores",
    "rescore",
    "standard_error",
    "evaluate",
    "train",
]

"""rf_gym: reward-function design as a Gymnasium environment.

``import rf_gym`` registers ``"rf_gym/RewardDesign-v0"``. Import what you need from here,
from ``envs`` and from ``agents``, never from private modules.
"""

from __future__ import annotations

import gymnasium as _gym

from rf_gym.core import IllegalActionError, derive_seed, make_designer, make_executor
from rf_gym.executors import Executor, InlineExecutor, ProcessExecutor, TrainJob, run_job
from rf_gym.meta_env import RewardDesignEnv
from rf_gym.parallel_env import RewardDesignParallelEnv, parallel_env
from rf_gym.tree import NO_PARENT, ROOT, Node, SearchTree

__version__ = "0.1.0"
ENV_ID = "rf_gym/RewardDesign-v0"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="rf_gym.meta_env:RewardDesignEnv")

__all__ = [
    "ENV_ID",
    "NO_PARENT",
    "ROOT",
    "Executor",
    "IllegalActionError",
    "InlineExecutor",
    "Node",
    "ProcessExecutor",
    "RewardDesignEnv",
    "RewardDesignParallelEnv",
    "SearchTree",
    "TrainJob",
    "derive_seed",
    "make_designer",
    "make_executor",
    "parallel_env",
    "run_job",
]

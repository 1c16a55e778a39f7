"""rf_gym: reward-function design as a Gymnasium environment.

``import rf_gym`` registers ``"rf_gym/RewardDesign-v0"``. Import what you need from here,
from ``envs`` and from ``agents``, never from private modules. The lab (command line, runs,
comparisons, reports) lives in :mod:`rf_gym.lab`, above ``agents``; importing ``rf_gym``
does not load it.
"""

from __future__ import annotations

import gymnasium as _gym

from rf_gym.executors.base import Executor, InlineExecutor, TrainJob, run_job
from rf_gym.executors.process_executor import ProcessExecutor
from rf_gym.meta.actions import CheckedAction, IllegalActionError
from rf_gym.meta.config import (
    ConfigError,
    EpisodeConfig,
    LLMOptions,
    RuntimeConfig,
    SearchConfig,
)
from rf_gym.meta.core import SearchCore, derive_seed
from rf_gym.meta.factories import make_designer, make_executor
from rf_gym.meta.meta_env import ENV_ID, RewardDesignEnv
from rf_gym.meta.parallel_env import RewardDesignParallelEnv, parallel_env
from rf_gym.search.operators import (
    MUTATION_VARIANTS,
    OPERATOR_INDEX,
    OPERATOR_NAMES,
    OPERATORS,
    Operator,
    operator,
)
from rf_gym.search.tree import NO_PARENT, ROOT, Node, SearchTree, best_of
from rf_gym.version import __version__

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="rf_gym.meta.meta_env:RewardDesignEnv")

__all__ = [
    "ENV_ID",
    "MUTATION_VARIANTS",
    "NO_PARENT",
    "OPERATORS",
    "OPERATOR_INDEX",
    "OPERATOR_NAMES",
    "ROOT",
    "CheckedAction",
    "ConfigError",
    "EpisodeConfig",
    "Executor",
    "IllegalActionError",
    "InlineExecutor",
    "LLMOptions",
    "Node",
    "Operator",
    "ProcessExecutor",
    "RewardDesignEnv",
    "RewardDesignParallelEnv",
    "RuntimeConfig",
    "SearchConfig",
    "SearchCore",
    "SearchTree",
    "TrainJob",
    "best_of",
    "derive_seed",
    "make_designer",
    "make_executor",
    "operator",
    "parallel_env",
    "run_job",
    "__version__",
]

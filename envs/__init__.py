"""Inner tasks for rf_gym: specs, registry and the built-in dm-control / Gymnasium tasks.

``envs`` imports nothing of rf_gym. Importing it registers every built-in task.
"""

from __future__ import annotations

import os as _os

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "disable"  # headless: no OpenGL context is ever needed

from envs import builtin as _builtin  # noqa: E402,F401  (registers the built-in tasks)
from envs.registry import TaskContractError, check_task, list_tasks, make_task, register_task
from envs.simulator import (
    BatchedSimulator,
    InstanceSimulator,
    SimStep,
    backend_name,
    make_simulator,
)
from envs.spec import StateVariable, StepResult, TaskInstance, TaskSpec, state_variables

__all__ = [
    "BatchedSimulator",
    "InstanceSimulator",
    "SimStep",
    "StateVariable",
    "StepResult",
    "TaskContractError",
    "TaskInstance",
    "TaskSpec",
    "backend_name",
    "check_task",
    "list_tasks",
    "make_simulator",
    "make_task",
    "register_task",
    "state_variables",
]

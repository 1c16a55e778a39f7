"""Registers the built-in tasks: dm-control suite, Gymnasium MuJoCo and the novel tasks.

Building a spec imports no simulator; dm-control and Gymnasium are imported when the first
instance of one of their tasks is made.
"""

from __future__ import annotations

from envs import dm_control_tasks, gym_mujoco_tasks, novel_tasks
from envs.registry import register_task
from envs.spec import TaskSpec

BUILTIN_SPECS: tuple[TaskSpec, ...] = (
    *dm_control_tasks.SPECS,
    *gym_mujoco_tasks.SPECS,
    *novel_tasks.SPECS,
)

for _spec in BUILTIN_SPECS:
    register_task(_spec, check=False)  # checked task by task in the tests (building every
    # simulator at import would cost ~1 s); a user's register_task checks by default

"""A task's state as Python source: the environment context of the paper prompt sets.

RF-Agent's and Eureka's prompts give the model the environment as code, the task class cut
down to its observation method (their ``envs/*_obs.py`` files), and REvolve's gives it the
environment class with its observation table and ``_get_obs``. The model reads each input
as an assignment in code, with the comment that says what it is. rf_gym's reward code reads
the task's named state variables, so the paper sets show those the same way: a class whose
one method builds the ``state`` dict, each entry with its shape, units and meaning. It is
made from the task's declared state variables alone, so a task a user registers gets one
too, and it shows neither the simulator's internals nor the task's own reward.

>>> class_name("cartpole-swingup"), class_name("3d-walker")
('CartpoleSwingup', 'Task3dWalker')
"""

from __future__ import annotations

import re
import textwrap
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from envs import TaskSpec

WIDTH = 96
"""Longest line of the generated source."""


def class_name(task_name: str) -> str:
    """The task's name as a Python class name (CamelCase; ``Task`` before a leading digit)."""
    name = "".join(part[:1].upper() + part[1:] for part in re.split(r"[^0-9A-Za-z]+", task_name))
    return name if name[:1].isalpha() else f"Task{name}"


def _comment(text: str, indent: str) -> list[str]:
    return textwrap.wrap(" ".join(text.split()), WIDTH - len(indent) - 2,
                         initial_indent=f"{indent}# ", subsequent_indent=f"{indent}# ")


def observation_code(task: TaskSpec) -> str:
    """The source of a class whose ``compute_state`` builds the ``state`` dict the reward
    function receives, one commented assignment per state variable."""
    body = " " * 8
    lines = [f"class {class_name(task.name)}:",
             '    """Rest of the environment definition omitted."""', "",
             "    def compute_state(self) -> dict[str, torch.Tensor]:"]
    lines += _comment("The state handed to compute_reward(state, action). Every tensor has a "
                      "leading batch dimension B, one row per simulated copy; the action is a "
                      f"tensor of shape [B, {task.action_dim}] with entries in [-1, 1].", body)
    lines.append(f"{body}state = {{}}")
    for var in task.state_variables.values():
        shape = ", ".join(["B", *map(str, var.shape)])
        units = f" [{var.units}]" if var.units else ""
        lines += _comment(f"{var.description}{units}", body)
        source = f"self.{var.name}" if var.name.isidentifier() else f"self.read({var.name!r})"
        lines.append(f'{body}state["{var.name}"] = {source}  # shape [{shape}]')
    lines.append(f"{body}return state")
    return "\n".join(lines)

"""The reward sandbox: compile, check and run LLM-written reward code.

Candidate code defines ``compute_reward(state, action) -> (reward [B], {name: [B]})`` in
torch. :func:`compile_reward` refuses anything outside a whitelisted torch/math namespace,
smoke-tests it in a time- and memory-limited child process and returns a picklable
:class:`RewardProgram`; every failure is a :class:`RewardCodeError` with a ``kind``.
"""

from __future__ import annotations

from rf_gym.reward.budget import LOOP_BUDGET
from rf_gym.reward.errors import KINDS, RewardCodeError
from rf_gym.reward.isolation import reset_torch_state
from rf_gym.reward.limits import MAX_ELEMENTS
from rf_gym.reward.sandbox import PendingCompile, RewardProgram, compile_reward, start_compile
from rf_gym.reward.smoke import sample_inputs

__all__ = [
    "KINDS",
    "LOOP_BUDGET",
    "MAX_ELEMENTS",
    "PendingCompile",
    "RewardCodeError",
    "RewardProgram",
    "compile_reward",
    "reset_torch_state",
    "sample_inputs",
    "start_compile",
]

"""What keeps one call of candidate code from outliving itself.

* :func:`reset_torch_state` puts back the process-wide torch state a training relies on
  (grad mode on, no inference mode, no torch-function mode); it runs at the start of every
  training and every smoke test, and refuses to go on where the state cannot be put back.
* :class:`TorchState` is taken before each call of candidate code and checked after it:
  a call that leaves grad mode changed fails, and the mode is put back.
* The per-call deadline lives in :mod:`rf_gym.reward.watchdog`: it is enforced from a
  thread of its own, outside the candidate's frames.
"""

from __future__ import annotations

import dataclasses

import torch

from rf_gym.reward.errors import RewardCodeError


@dataclasses.dataclass(frozen=True)
class TorchState:
    """The process-wide torch switches candidate code could leave changed."""

    grad: bool
    inference: bool
    function_modes: int

    @classmethod
    def now(cls) -> TorchState:
        return cls(torch.is_grad_enabled(), torch.is_inference_mode_enabled(),
                   torch._C._len_torch_function_stack())

    def restore(self) -> list[str]:
        """Puts grad mode back as it was; returns what had changed (empty: nothing)."""
        now = TorchState.now()
        changed = [name for name in ("grad", "inference", "function_modes")
                   if getattr(now, name) != getattr(self, name)]
        if now.grad != self.grad:
            torch.set_grad_enabled(self.grad)
        while torch._C._len_torch_function_stack() > self.function_modes:
            torch._C._pop_torch_function_stack()
        return changed


def reset_torch_state() -> None:
    """Grad mode on, no torch-function mode: the state every training and smoke test starts
    from, whatever ran before it in this process.

    Raises:
        RuntimeError: Inference mode is on (it cannot be switched off from outside the
            ``with`` block that entered it), so this process cannot train correctly.
    """
    TorchState(grad=True, inference=False, function_modes=0).restore()
    if torch.is_inference_mode_enabled():
        raise RuntimeError("torch inference mode is on in this process; a training needs it "
                           "off (start the training outside torch.inference_mode())")


def changed_state_error(changed: list[str]) -> RewardCodeError:
    """The error for a call of candidate code that left torch's state changed."""
    what = {"grad": "grad mode", "inference": "inference mode",
            "function_modes": "the torch-function mode stack"}
    return RewardCodeError("forbidden", "compute_reward left " + " and ".join(
        what[name] for name in changed) + " changed after it returned; reward code must "
        "leave torch's global state as it found it (use `with torch.no_grad():` blocks)")

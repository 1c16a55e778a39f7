"""How long, and in how much memory, one candidate's training may run.

A fixed limit is either too tight for a long training or useless for a short one, so the
limits grow with the candidate: wall time with its frames, memory with its batch (what a
training allocates is the batch buffer, the simulator copies and the reward's tensors, none
of which grows with the number of batches). The reward code gets a budget of its own inside
that time: a reward that is cheap in the smoke test's small batch can still be slow at the
training's batch size, and such a training stops with a clear error instead of using up the
whole time limit.

The defaults leave a wide margin over what the built-in tasks need; the measurements that
back them are in ``tests/test_training_limits.py``.
"""

from __future__ import annotations

import dataclasses

from rf_gym.reward import RewardCodeError


class TrainingTimeLimit(Exception):
    """A training ran past :meth:`TrainingLimits.time_s`."""


@dataclasses.dataclass(frozen=True)
class TrainingLimits:
    """Per-training limits.

    Attributes:
        base_s: Wall time every training may take, whatever its frames (start, evaluation).
        seconds_per_frame: Wall time allowed per training frame on top of ``base_s``. The
            default, 3 ms, is a rate of 333 frames/s: more than 3x slower than one default
            batch of the slowest built-in task (ant-patrol-return, 0.93 ms/frame with its
            start and evaluation, two trainings on this 2-core machine).
        base_memory_mb: Memory a training may allocate beyond what its worker holds when the
            training starts (MiB, address space); None: no memory limit. The built-in tasks
            grow a worker by 370 MiB (cartpole) to 1.2 GiB (ant, humanoid: MuJoCo's threads)
            over one default batch.
        memory_kib_per_batch_frame: Memory allowed per frame of the PPO batch on top of
            ``base_memory_mb`` (KiB).
        reward_floor_s: Seconds of reward-code time every training may spend.
        reward_ratio: Beyond ``reward_floor_s``, the reward code may take at most this many
            times the rest of the training (physics, policy, updates).
        call_s: Wall-time limit of one call of the reward code.
        grace_s: A training checks its time limit after each batch and stops itself; a
            process executor kills one that has not answered this long after its limit.
    """

    base_s: float = 120.0
    seconds_per_frame: float = 3e-3
    base_memory_mb: int | None = 2048
    memory_kib_per_batch_frame: float = 256.0
    reward_floor_s: float = 20.0
    reward_ratio: float = 3.0
    call_s: float = 10.0
    grace_s: float = 15.0

    def __post_init__(self) -> None:
        for name in ("base_s", "reward_floor_s", "reward_ratio", "call_s", "grace_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TrainingLimits.{name} must be > 0, got {getattr(self, name)}")
        for name in ("seconds_per_frame", "memory_kib_per_batch_frame"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrainingLimits.{name} must be >= 0, got {getattr(self, name)}")
        if self.base_memory_mb is not None and self.base_memory_mb < 1:
            raise ValueError(f"TrainingLimits.base_memory_mb must be >= 1 or None, "
                             f"got {self.base_memory_mb}")

    def time_s(self, frames: int) -> float:
        """Wall-time limit of a training of ``frames`` frames."""
        return self.base_s + self.seconds_per_frame * frames

    def memory_mb(self, frames_per_batch: int) -> int | None:
        """Memory limit (MiB beyond the worker's size at the start) of a training whose PPO
        batch holds ``frames_per_batch`` frames; None: unlimited."""
        if self.base_memory_mb is None:
            return None
        return int(self.base_memory_mb + self.memory_kib_per_batch_frame * frames_per_batch
                   / 1024)

    def check_reward_time(self, reward_s: float, total_s: float, frames: int) -> None:
        """Raises a ``timeout`` :class:`RewardCodeError` when the reward code has taken more
        than its share of a training so far (``reward_s`` of ``total_s`` seconds)."""
        rest = max(total_s - reward_s, 0.0)
        if reward_s > self.reward_floor_s and reward_s > self.reward_ratio * rest:
            raise RewardCodeError(
                "timeout",
                f"the reward code took {reward_s:.1f} s of the first {frames:,} frames' "
                f"{total_s:.1f} s of training, more than {self.reward_ratio:g}x the physics, "
                "policy and updates together; it is too slow at the training's batch size "
                "(vectorize loops over the batch, avoid large intermediate tensors)")

    def check_call_time(self, seconds: float, batch: int) -> None:
        """Raises a ``timeout`` :class:`RewardCodeError` when one reward call took longer than
        :attr:`call_s`."""
        if seconds > self.call_s:
            raise RewardCodeError(
                "timeout",
                f"one call of compute_reward took {seconds:.1f} s on a batch of {batch} "
                f"(limit {self.call_s:g} s per call)")


DEFAULT_LIMITS = TrainingLimits()

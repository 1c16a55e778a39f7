"""The batched simulator interface the trainer steps: B copies of one task at once.

Lifecycle, as the trainer drives it:

1. ``sim = make_simulator(spec, B)`` builds B copies;
2. ``sim.reset(ids, seeds)`` starts an episode in the copies ``ids`` (all of them at first),
   each from its own seed, and returns their observations;
3. ``sim.step(actions)`` advances every copy one control step with ``actions [B, A]`` in
   ``[-1, 1]`` and returns a :class:`SimStep` of ``[B, ...]`` arrays;
4. the copies a step ended (``terminated | truncated``) must be reset before the next step.

The time limit is the framework's job: :meth:`BatchedSimulator.step` counts each copy's steps
and truncates it at ``spec.episode_length``, so no backend counts time. Backends implement
``_reset`` and ``_step``. :class:`InstanceSimulator` runs any per-copy
:class:`~envs.spec.TaskInstance` behind this interface (user tasks, any Python simulator).
"""

from __future__ import annotations

import abc
import dataclasses
import importlib
from collections.abc import Sequence

import numpy as np

from envs.spec import StepResult, TaskInstance, TaskSpec


@dataclasses.dataclass
class SimStep:
    """One control step of B copies.

    Attributes:
        observation: ``[B, observation_dim]`` float64, the policy's observations.
        state: Each declared state variable, ``[B, *shape]`` float64.
        native_reward: ``[B]``, the task's human-designed reward (0 without one).
        sparse_reward: ``[B]``, the task's sparse reward.
        fitness: ``[B]``, per-step contribution to the task score.
        terminated: ``[B]`` bool, the episode reached a terminal state.
        truncated: ``[B]`` bool, the episode hit the time limit (or the simulator cut it).
        diverged: ``[B]`` bool, the physics state became invalid (NaN, inf, or an unstable
            simulation): the copy's episode was cut (``truncated``) and its values this step
            are not to be trusted. Default: none diverged.
    """

    observation: np.ndarray
    state: dict[str, np.ndarray]
    native_reward: np.ndarray
    sparse_reward: np.ndarray
    fitness: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    diverged: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.diverged is None:
            self.diverged = np.zeros(len(self.terminated), bool)

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class BatchedSimulator(abc.ABC):
    """B copies of one task, reset by id and stepped together (see the module docstring).

    Args:
        spec: The task.
        num_envs: The number of copies B.
    """

    def __init__(self, spec: TaskSpec, num_envs: int) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.spec = spec
        self.num_envs = num_envs
        self.steps = np.zeros(num_envs, np.int64)
        self.diverged_episodes = 0
        """Episodes cut because their physics became invalid, since the simulator was built."""
        self._running = np.zeros(num_envs, bool)
        self._last: SimStep | None = None

    def reset(self, ids: Sequence[int], seeds: Sequence[int]) -> np.ndarray:
        """Starts episodes in copies ``ids`` from ``seeds``; returns their observations
        ``[len(ids), observation_dim]``."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        if len(seeds) != len(ids):
            raise ValueError(f"reset got {len(ids)} ids but {len(seeds)} seeds")
        if len(ids) and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise ValueError(f"copy ids must be in 0..{self.num_envs - 1}, got {ids.tolist()}")
        self.steps[ids] = 0
        self._running[ids] = True
        obs = self._reset(ids, [int(s) for s in seeds])
        if self._last is not None:
            self._last.observation[ids] = obs
        return obs

    def step(self, actions: np.ndarray) -> SimStep:
        """Advances every copy one control step; ``actions`` is ``[B, action_dim]``, clipped
        to ``[-1, 1]``."""
        expected = (self.num_envs, self.spec.action_dim)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        if not self._running.all():
            idle = np.flatnonzero(~self._running).tolist()
            raise RuntimeError(f"copies {idle} must be reset before the next step (their "
                               "episodes have not started or have ended)")
        out = self._step(np.clip(actions, -1.0, 1.0))
        self._contain(out)
        self.steps += 1
        out.terminated = out.terminated & ~out.diverged
        out.truncated = out.truncated | out.diverged | (self.steps >= self.spec.episode_length)
        self._running &= ~out.done
        return out

    def _contain(self, out: SimStep) -> None:
        """Marks copies with a non-finite observation or state as diverged, and gives them
        their last valid values, so nothing downstream (a reward, a value) sees NaN."""
        bad = out.diverged | ~np.isfinite(out.observation).all(axis=1)
        for value in out.state.values():
            bad |= ~np.isfinite(value.reshape(len(bad), -1)).all(axis=1)
        out.diverged = bad
        if bad.any():
            self.diverged_episodes += int(bad.sum())
            last = self._last
            for name, value in out.state.items():
                value[bad] = 0.0 if last is None else last.state[name][bad]
            out.observation[bad] = 0.0 if last is None else last.observation[bad]
            for reward in (out.native_reward, out.sparse_reward, out.fitness):
                reward[bad] = 0.0
        self._last = out

    @abc.abstractmethod
    def _reset(self, ids: np.ndarray, seeds: list[int]) -> np.ndarray:
        """Backend hook: new episodes in copies ``ids``; their observations."""

    @abc.abstractmethod
    def _step(self, actions: np.ndarray) -> SimStep:
        """Backend hook: one control step of every copy (the time limit is added after)."""

    def close(self) -> None:
        """Releases the copies (no-op by default)."""


class InstanceSimulator(BatchedSimulator):
    """The per-copy adapter: B :class:`~envs.spec.TaskInstance` objects, one Python call each."""

    def __init__(self, spec: TaskSpec, num_envs: int) -> None:
        super().__init__(spec, num_envs)
        self.instances: list[TaskInstance] = [spec.make() for _ in range(num_envs)]
        self._names = tuple(spec.state_variables)

    def _reset(self, ids: np.ndarray, seeds: list[int]) -> np.ndarray:
        rows = [self.instances[i].reset(seed=s)[0] for i, s in zip(ids, seeds, strict=True)]
        return np.stack(rows) if rows else np.zeros((0, self.spec.observation_dim))

    def _step(self, actions: np.ndarray) -> SimStep:
        results = [inst.step(a) for inst, a in zip(self.instances, actions, strict=True)]
        return stack_results(results, self._names)


    def close(self) -> None:
        for inst in self.instances:
            inst.close()


def stack_results(results: Sequence[StepResult], names: Sequence[str]) -> SimStep:
    """One :class:`SimStep` from per-copy step results."""
    flags = np.array([[r.native_reward, r.sparse_reward, r.fitness, r.terminated, r.truncated,
                       r.diverged] for r in results], dtype=np.float64)
    return SimStep(
        observation=np.stack([r.observation for r in results]),
        state={name: np.stack([r.state[name] for r in results]) for name in names},
        native_reward=flags[:, 0],
        sparse_reward=flags[:, 1],
        fitness=flags[:, 2],
        terminated=flags[:, 3] > 0.5,
        truncated=flags[:, 4] > 0.5,
        diverged=flags[:, 5] > 0.5,
    )


BACKENDS = ("auto", "batched", "instances")
"""``auto``: the task's batched backend if it has one, else per-copy instances."""


def make_simulator(spec: TaskSpec, num_envs: int, *, backend: str = "auto",
                   threads: int = 1) -> BatchedSimulator:
    """``num_envs`` copies of ``spec`` behind the batched interface.

    Args:
        spec: The task.
        num_envs: Copies.
        backend: ``"auto"``, ``"batched"`` (the task's batched backend, which it must have)
            or ``"instances"`` (per-copy instances, the reference implementation).
        threads: Threads of a batched backend.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "instances" or (backend == "auto" and spec.batched is None):
        return InstanceSimulator(spec, num_envs)
    if spec.batched is None:
        raise ValueError(f"task {spec.name!r} has no batched backend; use backend='auto' or "
                         "'instances'")
    module, _, name = spec.batched.partition(":")
    return getattr(importlib.import_module(module), name)(spec, num_envs, threads=threads)


def backend_name(spec: TaskSpec) -> str:
    """What :func:`make_simulator` uses for ``spec`` by default, for listings."""
    return "mujoco-batch" if spec.batched else "per-copy"

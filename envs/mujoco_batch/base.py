"""``MujocoSimulator``: B copies of a MuJoCo task stepped by ``mujoco.batch.Batch``.

One ``Batch`` holds every copy's integration state (qpos, qvel, warm start, controls, ...) as a
row and steps them all in C++ (``nthread`` threads, the GIL released), with live ``[B, ...]``
numpy views of the MjData fields a task reads. The task code then computes observations,
state variables, rewards and termination for the whole batch with numpy: no Python loop over
copies in the step path.

Initial states come from the original implementation: a *resetter* (one instance of the
task's per-copy class) resets with the copy's seed, and its integration state is copied into
the copy's row. Resets are rare (once per episode), so this costs little, and it keeps the
original random initial-state distributions exactly.

Stepping semantics match the originals bit for bit: dm-control runs ``mj_step1`` after the last
substep (``stage=mjSTAGE_VEL``), so its derived fields describe the new state; Gymnasium reads
them as ``mj_step`` left them (``stage=None``). A copy whose physics goes bad (MuJoCo's
BADQPOS/BADQVEL/BADQACC warnings, on which MuJoCo resets it) is reported as diverged, and
:class:`~envs.simulator.BatchedSimulator` ends its episode.
"""

from __future__ import annotations

import abc
from types import SimpleNamespace
from typing import Any, ClassVar

import mujoco
import numpy as np
from mujoco import batch as mjb

from envs.simulator import BatchedSimulator, SimStep
from envs.spec import TaskInstance, TaskSpec

INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION
BAD_STATE_WARNINGS = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                                       mujoco.mjtWarning.mjWARN_BADQVEL,
                                       mujoco.mjtWarning.mjWARN_BADQACC)]


class MujocoSimulator(BatchedSimulator):
    """Base class of the MuJoCo backend (see the module docstring).

    Subclasses set :attr:`fields` (the MjData fields they read) and :attr:`stage`, and
    implement :meth:`_outputs`; :meth:`_on_reset` keeps per-copy data that is not physics
    state (a target position, a counter).

    Args:
        spec: The task; ``spec.factory`` builds the resetter.
        num_envs: Copies B.
        threads: Threads of the batch (1 inside a training worker, which owns one core).
    """

    fields: ClassVar[tuple[str, ...]] = ("qpos", "qvel")
    """MjData fields bound as ``self.f.<name>``, ``[B, ...]`` views (``ctrl`` always is)."""
    stage: ClassVar[int | None] = int(mujoco.mjtStage.mjSTAGE_VEL)
    """Forward stages computed at the new state after the last substep (None: as mj_step)."""
    persistent: ClassVar[bool] = False
    """One MjData per copy (needed to run MuJoCo functions on a copy after its step)."""

    def __init__(self, spec: TaskSpec, num_envs: int, threads: int = 1) -> None:
        super().__init__(spec, num_envs)
        self.resetter = spec.make()
        self.resetter.reset(seed=0)  # per-episode constants (finger's damping) are set now
        self.model, self.data = self.physics_of(self.resetter)
        self.substeps = self.substeps_of(self.resetter)
        self.batch = mjb.Batch(self.model, num_envs, nthread=threads,
                               persistent=self.persistent)
        self.f = SimpleNamespace(**{name: self.batch.bind(name) for name in self.fields})
        self.ctrl = self.batch.bind("ctrl")
        self._row = np.empty(mujoco.mj_stateSize(self.model, INTEGRATION))
        self._bad = self._bad_count()

    # -------------------------------------------------------- per-family hooks
    @abc.abstractmethod
    def physics_of(self, instance: TaskInstance) -> tuple[Any, Any]:
        """The resetter's ``(MjModel, MjData)``."""
        raise NotImplementedError

    @abc.abstractmethod
    def substeps_of(self, instance: TaskInstance) -> int:
        """MuJoCo steps per control step."""
        raise NotImplementedError

    def controls(self, actions: np.ndarray) -> np.ndarray:
        """The controls for actions in ``[-1, 1]`` (identity by default)."""
        return actions

    def _on_reset(self, i: int, observation: np.ndarray) -> None:
        """Per-copy data after copy ``i`` was reset from the resetter (no-op by default)."""

    @abc.abstractmethod
    def _outputs(self, actions: np.ndarray) -> SimStep:
        """Observations, state variables, rewards and termination from the bound fields."""
        raise NotImplementedError

    # ------------------------------------------------------------ simulator
    def _reset(self, ids: np.ndarray, seeds: list[int]) -> np.ndarray:
        rows = []
        for i, seed in zip(ids, seeds, strict=True):
            obs, _ = self.resetter.reset(seed=seed)
            mujoco.mj_getState(self.model, self.data, self._row, INTEGRATION)
            self.batch.state[i] = self._row
            self._on_reset(int(i), obs)
            rows.append(obs)
        return np.stack(rows) if rows else np.zeros((0, self.spec.observation_dim))

    def _step(self, actions: np.ndarray) -> SimStep:
        self.ctrl[:] = self.controls(actions)
        if self.stage is None:
            self.batch.step(nstep=self.substeps)
        else:
            self.batch.step(nstep=self.substeps, stage=self.stage)
        out = self._outputs(actions)
        bad = self._bad_count()
        out.diverged = out.diverged | (bad > self._bad)
        self._bad = bad
        return out

    def _bad_count(self) -> np.ndarray:
        return self.batch.warning[:, BAD_STATE_WARNINGS, 1].sum(axis=1).astype(np.int64)

    def close(self) -> None:
        self.resetter.close()


def step_result(observation: np.ndarray, state: dict[str, np.ndarray], native: np.ndarray,
                sparse: np.ndarray, fitness: np.ndarray,
                terminated: np.ndarray | None = None) -> SimStep:
    """A :class:`SimStep` with float64 rewards and no truncation of the task's own."""
    b = len(observation)
    as_float = [np.asarray(x, np.float64) * np.ones(b) for x in (native, sparse, fitness)]
    done = np.zeros(b, bool) if terminated is None else np.asarray(terminated, bool)
    return SimStep(observation, state, *as_float, done, np.zeros(b, bool))

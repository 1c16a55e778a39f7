"""Task specifications: what an inner task is, independent of any trainer.

A :class:`TaskSpec` says how to build one copy of a simulator (:class:`TaskInstance`), what the
designer is told about it (a description and a table of named state variables), and how the
task's own score (its fitness) is computed from an episode. Nothing here imports torch or
anything else of rf_gym: the trainer batches instances, the sandbox reads the variable table.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable, Mapping
from typing import Literal

import numpy as np

ScoreReduction = Literal["sum", "max"]


@dataclasses.dataclass(frozen=True)
class Tunable:
    """A PPO setting a task may declare in ``TaskSpec.ppo_defaults``: the interval
    ``(low, high]`` its value must lie in, and the value a task that declares none trains
    with."""

    low: float
    high: float
    usual: float


PPO_TUNABLE: dict[str, Tunable] = {"clip_epsilon": Tunable(0.0, float("inf"), 0.2),
                                   "gamma": Tunable(0.0, 1.0, 0.99),
                                   "init_log_std": Tunable(-5.0, 2.0, 0.0)}
"""The PPO settings a task may tune, by ``PPOConfig`` field name."""


@dataclasses.dataclass(frozen=True)
class StateVariable:
    """One named quantity the reward code may read, computed from the simulator each step.

    Attributes:
        name: Key in the ``state`` dict handed to ``compute_reward``.
        shape: Shape per environment, without the batch dimension (``()`` for a scalar).
        description: What it means, in one line; shown to the designer.
        units: Physical units, if any (``"m"``, ``"m/s"``, ``"rad"``, ``""``).
    """

    name: str
    shape: tuple[int, ...]
    description: str
    units: str = ""


def state_variables(*rows: tuple[str, tuple[int, ...], str, str]) -> dict[str, StateVariable]:
    """A state-variable table from ``(name, shape, description, units)`` rows.

    >>> table = state_variables(("cart_position", (), "Cart position on the rail.", "m"))
    >>> table["cart_position"].units
    'm'
    """
    return {name: StateVariable(name, shape, desc, units) for name, shape, desc, units in rows}


@dataclasses.dataclass
class StepResult:
    """What one simulator copy reports after one control step.

    Attributes:
        observation: The policy's observation, float64 array of shape ``(observation_dim,)``.
        state: Current value of every declared state variable.
        native_reward: The task's human-designed reward (0 where the task has none).
        sparse_reward: The task's sparse reward (1 or 0 in most tasks).
        fitness: Per-step contribution to the task score (reduced by ``score_reduction``).
        terminated: The episode ended in a terminal state (no bootstrapping).
        truncated: The simulator cut the episode short for a reason of its own. The time
            limit (``TaskSpec.episode_length``) is the framework's job: an instance never
            needs to count its steps.
        diverged: The physics became invalid (an unstable simulation): the framework ends
            the episode and does not use this step's values. A non-finite observation or
            state counts as diverged too.
    """

    observation: np.ndarray
    state: dict[str, np.ndarray]
    native_reward: float
    sparse_reward: float
    fitness: float
    terminated: bool
    truncated: bool = False
    diverged: bool = False


class TaskInstance(abc.ABC):
    """One copy of a task's simulator, for any Python simulator (the per-copy contract).

    The framework resets it, steps it until the episode terminates or reaches the task's
    ``episode_length`` (counted by the framework), and resets it again; many copies are run
    behind one :class:`~envs.simulator.BatchedSimulator`.
    """

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Starts a new episode; returns the observation and the state variables."""

    @abc.abstractmethod
    def step(self, action: np.ndarray) -> StepResult:
        """Applies one action in ``[-1, 1]^action_dim`` and advances one control step."""

    @property
    def action_dim(self) -> int | None:
        """Size of the action vector, if the instance knows it (checked against the spec)."""
        return None

    def close(self) -> None:
        """Releases simulator resources (no-op by default)."""

    def render(self, width: int, height: int) -> np.ndarray:
        """The current frame, ``[height, width, 3]`` uint8, drawn offscreen (MuJoCo's
        renderer needs ``MUJOCO_GL`` set to ``egl`` or ``osmesa`` before MuJoCo is imported).

        Raises:
            NotImplementedError: the task draws no frames (the default).
        """
        raise NotImplementedError(f"{type(self).__name__} does not render frames")

    @property
    def control_timestep(self) -> float | None:
        """Simulated seconds per step, if the instance knows them (a video's frame rate)."""
        return None


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """Everything rf_gym needs to know about one inner task.

    Attributes:
        name: Registry key, e.g. ``"cartpole-swingup"``.
        description: One paragraph for the designer: the goal, not the reward.
        state_variables: Named quantities the reward code may read.
        episode_length: Control steps before truncation.
        score_reduction: How per-step fitness becomes the episode score: ``"sum"`` (a return,
            as dm-control scores are) or ``"max"`` (success tasks: 1 once the goal is reached).
        score_range: ``(low, high)`` of the episode score, used to scale it to ``[0, 1]``.
        score_name: What the score is, for reports (``"episode return"``, ``"success rate"``).
        factory: Builds one :class:`TaskInstance` (a class or a module-level function, so
            that the spec can be sent to worker processes).
        action_dim: Size of the action vector; actions live in ``[-1, 1]``. None: read from
            an instance at registration.
        observation_dim: Size of the policy's observation vector. None: read from an
            instance at registration.
        has_native_reward: False for novel tasks, which have no human-designed reward.
        sparse_is_native: The native reward is already sparse (the sparse reward equals it),
            so a human-normalized score is 0/0 by construction.
        frames_per_candidate: Training frames of one candidate, by default.
        ppo_defaults: PPO settings this task trains with where the PPO configuration leaves
            them to the task (its fields that default to None, such as ``clip_epsilon``),
            by field name; measured per task, like ``frames_per_candidate``.
        batched: A batched backend for all copies at once, as ``"module:Class"`` (a
            :class:`~envs.simulator.BatchedSimulator` taking ``(spec, num_envs, threads)``),
            or None: the copies are per-copy instances behind an adapter.
        source: Where the simulator comes from (``"dm_control"``, ``"gymnasium"``).
        tags: Free-form labels (``"novel"``, ``"locomotion"``, ...).
    """

    name: str
    description: str
    state_variables: Mapping[str, StateVariable]
    episode_length: int
    score_reduction: ScoreReduction
    score_range: tuple[float, float]
    factory: Callable[[], TaskInstance]
    action_dim: int | None = None
    observation_dim: int | None = None
    score_name: str = "episode return"
    has_native_reward: bool = True
    sparse_is_native: bool = False
    frames_per_candidate: int = 100_000
    ppo_defaults: Mapping[str, float] = dataclasses.field(default_factory=dict)
    batched: str | None = None
    source: str = "dm_control"
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.score_reduction not in ("sum", "max"):
            raise ValueError(
                f"task {self.name!r}: score_reduction must be 'sum' or 'max', "
                f"got {self.score_reduction!r}"
            )
        low, high = self.score_range
        if not high > low:
            raise ValueError(f"task {self.name!r}: score_range {self.score_range} is empty")
        for key, var in self.state_variables.items():
            if key != var.name:
                raise ValueError(f"task {self.name!r}: state variable key {key!r} != {var.name!r}")
        for field in ("action_dim", "observation_dim", "episode_length", "frames_per_candidate"):
            value = getattr(self, field)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"task {self.name!r}: {field} must be an integer >= 1, "
                                 f"got {value!r}")

        for key, value in self.ppo_defaults.items():
            if (not isinstance(key, str) or isinstance(value, bool)
                    or not isinstance(value, (int, float))):
                raise ValueError(f"task {self.name!r}: ppo_defaults maps PPO field names to "
                                 f"numbers, got {key!r}: {value!r}")
            if key not in PPO_TUNABLE:
                raise ValueError(f"task {self.name!r}: ppo_defaults may set only "
                                 f"{sorted(PPO_TUNABLE)}, got {key!r}")
            low, high = PPO_TUNABLE[key].low, PPO_TUNABLE[key].high
            if not low < value <= high:
                raise ValueError(f"task {self.name!r}: ppo_defaults[{key!r}] must be in "
                                 f"({low}, {high}], got {value!r}")

    def make(self) -> TaskInstance:
        """Builds one simulator copy."""
        return self.factory()

    def frames(self, requested: int | None = None) -> int:
        """The frames a candidate trains for: ``requested``, or (None) the task's own."""
        return int(requested if requested is not None else self.frames_per_candidate)

    def scale_score(self, score: float) -> float:
        """Maps an episode score to ``[0, 1]`` by the declared range (clipped)."""
        low, high = self.score_range
        return float(np.clip((score - low) / (high - low), 0.0, 1.0))

    def variable_table(self) -> str:
        """The state-variable table shown to designers, one variable a line."""
        rows = []
        for var in self.state_variables.values():
            shape = "scalar" if var.shape == () else f"shape {list(var.shape)}"
            units = f" [{var.units}]" if var.units else ""
            rows.append(f"- state['{var.name}'] ({shape}{units}): {var.description}")
        return "\n".join(rows)

    def sample_state(self, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A random batch of plausible state values, for smoke-testing reward code."""
        return {
            name: rng.normal(size=(batch, *var.shape)).astype(np.float32)
            for name, var in self.state_variables.items()
        }

    def __repr__(self) -> str:
        return f"TaskSpec({self.name!r}, action_dim={self.action_dim}, source={self.source!r})"

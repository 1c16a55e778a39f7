"""``RewardDesignEnv``: reward-function design as a Gymnasium environment."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import envs
from rf_gym.core import Expansion, IllegalActionError, SearchCore, node_record
from rf_gym.designers.base import OPERATORS, Designer
from rf_gym.executors import Executor
from rf_gym.training import FeedbackOptions, PPOConfig

DEFAULT_STEPS_PER_CANDIDATE = 4


def observation_space(capacity: int, budget: int) -> spaces.Dict:
    """The observation space over ``capacity`` node slots (DESIGN §3)."""
    n, ops = capacity, len(OPERATORS)
    return spaces.Dict({
        "score": spaces.Box(0.0, 1.0, (n,), np.float32),
        "parent": spaces.Box(-1, n - 1, (n,), np.int64),
        "depth": spaces.Box(0, n, (n,), np.int64),
        "visits": spaces.Box(0, n, (n,), np.int64),
        "operator": spaces.Box(-1, ops - 1, (n,), np.int64),
        "status": spaces.Box(0, 2, (n,), np.int8),
        "self_verify": spaces.Box(-1.0, 1.0, (n,), np.float32),
        "budget_left": spaces.Box(0, budget, (1,), np.int64),
        "action_mask": spaces.Box(0, 1, (ops, n), np.int8),
    })


class MaskedActionSpace(spaces.Dict):
    """The action ``Dict`` whose ``sample`` also takes the observation's joint mask.

    ``space.sample(mask=obs["action_mask"])`` (an int8 ``[5, N]`` array, the form
    PettingZoo's ``parallel_api_test`` passes) draws a legal (operator, node) pair uniformly,
    with empty partners so the env picks them; a dict of per-key masks works as in Gymnasium.
    """

    def sample(self, mask: Any = None, probability: Any = None) -> dict[str, Any]:
        if not isinstance(mask, np.ndarray):
            return super().sample(mask=mask, probability=probability)
        n_ops, n = self["operator"].n, self["node"].n
        if mask.shape != (n_ops, n):
            raise ValueError(f"action mask must have shape ({n_ops}, {n}), got {mask.shape}")
        legal = np.argwhere(mask > 0)
        if len(legal) == 0:
            op, node = 0, 0
        else:
            op, node = legal[int(self.np_random.integers(len(legal)))]
        return {"operator": np.int64(op), "node": np.int64(node),
                "partners": np.zeros(n, np.int8)}


def action_space(capacity: int) -> MaskedActionSpace:
    """``Dict(operator=Discrete(5), node=Discrete(N), partners=MultiBinary(N))``."""
    return MaskedActionSpace({
        "operator": spaces.Discrete(len(OPERATORS)),
        "node": spaces.Discrete(capacity),
        "partners": spaces.MultiBinary(capacity),
    })


class RewardDesignEnv(gym.Env):
    """Reward-function design for one inner task, one candidate per step.

    The state is the search tree of reward candidates. An action picks an operator and the
    node(s) it acts on; the transition asks the designer for a new design thought and reward
    code, trains a PPO policy with it on the inner task and adds the scored node.

    ## Action Space
    ``Dict(operator=Discrete(5), node=Discrete(N), partners=MultiBinary(N))`` with
    ``N = budget + 1`` (node 0 is the root). Operators, in order: ``init`` (root only),
    ``mutation``, ``crossover``, ``path_reasoning``, ``different_thought``. ``partners`` marks
    crossover's other parents or different-thought's nodes to move away from (at most 3);
    all zeros lets the env choose them (1–3 elites by rank weight, or 1–3 other subtrees).

    ## Observation Space
    A ``Dict`` of fixed-size arrays over the N node slots: ``score`` (scaled task score in
    [0, 1]), ``parent`` (-1 for none), ``depth``, ``visits`` (subtree size), ``operator``
    (-1 for the root and empty slots), ``status`` (0 empty, 1 ok, 2 failed), ``self_verify``,
    ``budget_left`` and ``action_mask`` (int8 ``[5, N]``, the legal (operator, node) pairs).

    ## Rewards
    The improvement of the best scaled task score: new best − previous best (so an episode's
    return is its final best scaled score). Illegal actions get 0.

    ## Episode End
    Terminated when the budget of candidates is spent; truncated after ``max_steps`` steps
    (default 4 × budget), so an agent that keeps acting illegally still ends. An illegal
    action trains nothing and ``info["illegal_action"]`` says why (``strict=True`` raises
    ``ValueError`` instead).

    ## Version History
    * v0: Initial version.

    Args:
        task: Inner task name or spec.
        designer: ``"programmatic"`` (offline default), ``"llm"`` or a Designer instance.
        budget: Candidates to train (tree nodes besides the root).
        frames_per_candidate: Training frames per candidate (default: the task's).
        run_dir: Folder for the SQLite tree; None keeps it in memory.
        max_steps: Truncation step count (default ``4 * budget``).
        strict: Raise on illegal actions instead of reporting them.
        executor: ``"process"`` (isolated workers, default), ``"inline"`` or an Executor.
        workers: Worker processes for the process executor.
        ppo_config: Inner PPO hyperparameters.
        self_verify: Ask the designer to rate candidates before training.
        thought_align: Ask the designer to realign thoughts after training.
        feedback: What the feedback text shows.
        resume: On reset, continue the tree stored in ``run_dir`` instead of starting anew.
        designer_kwargs: Passed to the designer when ``designer`` is a name.
    """

    metadata = {"render_modes": ["ansi"]}

    def __init__(self, task: str | envs.TaskSpec = "cartpole-swingup",
                 designer: str | Designer = "programmatic", budget: int = 16,
                 frames_per_candidate: int | None = None, run_dir: str | Path | None = None,
                 max_steps: int | None = None, strict: bool = False,
                 executor: str | Executor | None = None, workers: int = 1,
                 ppo_config: PPOConfig | None = None, self_verify: bool = True,
                 thought_align: bool = True, feedback: FeedbackOptions | None = None,
                 resume: bool = False, render_mode: str | None = None,
                 designer_kwargs: dict[str, Any] | None = None) -> None:
        self.core = SearchCore.build(task, designer, executor, workers, designer_kwargs,
                                     budget=budget, frames_per_candidate=frames_per_candidate,
                                     run_dir=run_dir, ppo_config=ppo_config,
                                     self_verify=self_verify, thought_align=thought_align,
                                     feedback=feedback)
        self.max_steps = max_steps or DEFAULT_STEPS_PER_CANDIDATE * budget
        self.strict = strict
        self.resume = resume
        self.render_mode = render_mode
        self.observation_space = observation_space(self.core.capacity, budget)
        self.action_space = action_space(self.core.capacity)
        self._steps = 0

    @property
    def tree(self):
        """The :class:`~rf_gym.tree.SearchTree` of this episode."""
        return self.core.tree

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        run_seed = int(self.np_random.integers(2**31)) if seed is None else int(seed)
        self.core.reset(run_seed, resume=self.resume or bool((options or {}).get("resume")))
        self._steps = 0
        return self.core.observation(), self._info()

    def step(self, action: dict[str, Any]):
        mask = self.core.action_mask()
        self._steps += 1
        try:
            expansion = self.core.check(action, mask)
        except IllegalActionError as exc:
            if self.strict:
                raise ValueError(str(exc)) from None
            return self._illegal(str(exc), mask)
        return self._expand(expansion)

    def _expand(self, expansion: Expansion):
        before = self.core.tree.best_scaled_score()
        (node,) = self.core.expand([expansion])
        reward = self.core.tree.best_scaled_score() - before
        terminated = self.core.budget_left <= 0
        truncated = not terminated and self._steps >= self.max_steps
        info = self._info(node=node_record(node))
        return self.core.observation(), float(reward), terminated, truncated, info

    def _illegal(self, reason: str, mask: np.ndarray):
        truncated = self._steps >= self.max_steps
        info = self._info(illegal_action=reason)
        return self.core.observation(mask), 0.0, False, truncated, info

    def _info(self, **extra: Any) -> dict[str, Any]:
        return {**self.core.info(self._steps), **extra}

    def render(self) -> str | None:
        return self.core.render() if self.render_mode == "ansi" else None

    def close(self) -> None:
        self.core.close()
        super().close()

"""The meta-environment made ready for an RL learner: one flat, masked discrete action.

:class:`FlatActions` wraps ``gym.make("rf_gym/RewardDesign-v0", ...)`` so that a learned
searcher sees what off-the-shelf algorithms expect:

- the action is ``Discrete(5 * N)``: ``a = operator * N + node`` (the env picks the
  partners, as an agent that leaves them empty; a mutation is an open one);
- ``action_masks()`` returns the legal actions as a flat boolean array, which is what
  ``sb3_contrib.MaskablePPO`` reads, unchanged;
- the observation adds per-node features an RL policy can use besides the tree's own
  arrays: reward components, flat and dominant component flags (the feedback's tips),
  failure kind, pruned flag and frames, and a few task features; all inside the
  observation space (``check_env``-clean), each node's computed once (:class:`NodeFeatures`,
  which the ``learned`` agent uses too);
- ``info`` keeps only plain values (no live tree, no SQLite handle), so
  ``gymnasium.vector`` sync and subprocess vector envs work.

    env = FlatActions(gym.make("rf_gym/RewardDesign-v0", task="cartpole-swingup", budget=16))
    model = MaskablePPO("MultiInputPolicy", env)   # sb3_contrib

For learning on the surrogate executor, :func:`surrogate_env` builds that env with
:class:`ReEvaluatedReturn` as its reward, and :func:`best_estimates` scores any agent on it;
``examples/train_searcher.py`` trains a searcher there with the node-sharing policy of
``agents.learned_policy``, and ``benchmarks/learned_searcher.py`` measures short trainings.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rf_gym.search.operators import OPERATORS
from rf_gym.training import FAILURE_KINDS
from rf_gym.training.feedback import component_curves, component_shares, is_dominant, is_flat

FAILURES = ("none", *sorted(FAILURE_KINDS))
"""Failure kinds in the ``failure`` feature's order (0: the node did not fail)."""
MAX_COMPONENTS = 16


class FlatActions(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """``Discrete(5 * N)`` actions with ``action_masks()``, extra node and task features, and
    a picklable ``info``. See the module docstring."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        self.capacity = int(env.observation_space["score"].shape[0])
        n = self.capacity
        self.action_space = spaces.Discrete(len(OPERATORS) * n)
        self.observation_space = spaces.Dict({
            **env.observation_space.spaces,
            "components": spaces.Box(0, MAX_COMPONENTS, (n,), np.int64),
            "flat_component": spaces.Box(0, 1, (n,), np.int8),
            "dominant_component": spaces.Box(0, 1, (n,), np.int8),
            "failure": spaces.Box(0, len(FAILURES) - 1, (n,), np.int64),
            "pruned": spaces.Box(0, 1, (n,), np.int8),
            "frames": spaces.Box(0.0, 1.0, (n,), np.float32),
            # observation size, action size, log10 of the frames per candidate
            "task": spaces.Box(0.0, np.array([1e4, 1e3, 10.0], np.float32), (3,), np.float32),
        })
        self._mask = np.zeros(len(OPERATORS) * n, bool)
        self._features = NodeFeatures(n)

    # ---------------------------------------------------------------- the API
    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        return self._observe(obs), plain(info)

    def step(self, action: int):
        obs, reward, terminated, truncated, info = self.env.step(self.unflatten(action))
        return self._observe(obs), reward, terminated, truncated, plain(info)

    def action_masks(self) -> np.ndarray:
        """The legal flat actions of the last observation (``MaskablePPO`` reads this)."""
        return self._mask.copy()

    def unflatten(self, action: int) -> dict[str, Any]:
        """The meta-env's action for flat action ``action``."""
        action = int(action)
        if not 0 <= action < self.action_space.n:
            raise ValueError(f"action must be in [0, {self.action_space.n}), got {action}")
        op, node = divmod(action, self.capacity)
        return {"operator": op, "node": node, "partners": np.zeros(self.capacity, np.int8)}

    # ---------------------------------------------------------------- features
    def _observe(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self._mask = obs["action_mask"].reshape(-1).astype(bool)
        core = self.env.unwrapped.core
        return {**obs, **self._features.of(core.tree, core.task, core.frames_per_candidate)}


class NodeFeatures:
    """The extra per-node and task features of :class:`FlatActions`' observation, for any
    tree (an agent acting with a learned policy computes them from ``info["tree"]``).

    A node's features are kept once computed (a committed node never changes), so a step
    costs O(new nodes), not O(tree).
    """

    KEYS = ("components", "flat_component", "dominant_component", "failure", "pruned",
            "frames")

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._tree: object = None
        self._arrays: dict[str, np.ndarray] = {}
        self._done = 0

    def of(self, tree: Any, task: Any, frames_per_candidate: int) -> dict[str, np.ndarray]:
        """The feature arrays of ``tree`` (fresh copies)."""
        frames_cap = max(int(frames_per_candidate), 1)
        if tree is not self._tree or len(tree) < self._done:
            self._tree, self._done = tree, 1
            self._arrays = {k: np.zeros(self.capacity, FEATURE_DTYPES[k]) for k in self.KEYS}
        out = self._arrays
        for node in tree.nodes[self._done:]:
            comps = component_curves(node.curves)
            shares = component_shares(comps)
            out["components"][node.id] = min(len(comps), MAX_COMPONENTS)
            out["flat_component"][node.id] = any(is_flat(v) for v in comps.values())
            out["dominant_component"][node.id] = any(is_dominant(k, shares) for k in shares)
            out["failure"][node.id] = FAILURES.index(node.failure) if node.failure else 0
            out["pruned"][node.id] = node.pruned
            out["frames"][node.id] = min(node.frames / frames_cap, 1.0)
        self._done = len(tree)
        task_row = np.array([task.observation_dim, task.action_dim, math.log10(frames_cap)],
                            np.float32)
        return {**{k: v.copy() for k, v in out.items()}, "task": task_row}


FEATURE_DTYPES = {"components": np.int64, "flat_component": np.int8,
                  "dominant_component": np.int8, "failure": np.int64, "pruned": np.int8,
                  "frames": np.float32}


def plain(info: dict[str, Any]) -> dict[str, Any]:
    """``info`` without what cannot be pickled or copied cheaply (the live tree)."""
    return {k: v for k, v in info.items() if k != "tree"}


class ReEvaluatedReturn(gym.Wrapper):
    """Each step's reward is the change in the executor's noise-free estimate of the tree's
    best node (``executor.best_estimate``, which the surrogate executor has), so an
    episode's return is that estimate when the budget is spent: the analogue of a real
    run's re-evaluated score, which a lucky draw cannot raise."""

    def reset(self, **kwargs):
        self.last = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        core = self.env.unwrapped.core
        now = core.executor.best_estimate(core.tree, core.task)
        reward, self.last = now - self.last, now
        return obs, reward, terminated, truncated, info


def _surrogate_meta_env(task: str, budget: int) -> gym.Env:
    """The meta-env of ``task`` on a fresh surrogate executor, at the frames its recorded
    trainings had, with its own dict actions and meta-reward."""
    from rf_gym.meta.meta_env import ENV_ID
    from rf_gym.surrogate import SurrogateExecutor

    executor = SurrogateExecutor()
    return gym.make(ENV_ID, task=task, budget=budget, executor=executor,
                    frames_per_candidate=executor.surrogate(task).frames)


def surrogate_env(task: str, budget: int) -> FlatActions:
    """The surrogate meta-env of ``task`` with :class:`ReEvaluatedReturn` as its reward and
    flat actions: what a searcher learns on."""
    return FlatActions(ReEvaluatedReturn(_surrogate_meta_env(task, budget)))


def best_estimates(agent, task: str, budget: int, seeds) -> list[float]:
    """Per seed, the surrogate's noise-free estimate of the best node after one search of
    ``budget`` by ``agent`` (any ``agents.Agent``), driving the meta-env with its own dict
    actions, as ``rf-gym run`` does."""
    values = []
    for seed in seeds:
        env = _surrogate_meta_env(task, budget)  # the estimate is read once, at the end
        obs, info = env.reset(seed=int(seed))
        agent.reset(seed=int(seed))
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            done = terminated or truncated
        core = env.unwrapped.core
        values.append(core.executor.best_estimate(core.tree, core.task))
        env.close()
    return values

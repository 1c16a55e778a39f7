"""The agent base class: an outer searcher acting on the reward-design environment."""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from rf_gym import SearchTree
from rf_gym.designers import OPERATORS

Action = dict[str, Any]


def softmax(x, temperature: float = 1.0) -> np.ndarray:
    """Numerically stable softmax of ``x / temperature``."""
    z = np.asarray(x, float) / temperature
    z = np.exp(z - z.max())
    return z / z.sum()


def make_action(operator: str | int, node: int, capacity: int,
                partners: tuple[int, ...] = ()) -> Action:
    """An action dict for the env's action space."""
    op = OPERATORS.index(operator) if isinstance(operator, str) else int(operator)
    mask = np.zeros(capacity, np.int8)
    mask[list(partners)] = 1
    return {"operator": op, "node": int(node), "partners": mask}


class Agent(abc.ABC):
    """An outer search strategy (Optuna's ``BaseSampler`` pattern).

    Subclasses implement :meth:`act`. An agent reads the search tree (``info["tree"]``) and
    keeps no state that the tree cannot rebuild, so a resumed run takes the same decisions.
    Agents that expand several nodes at once (MCTS's expansion, greedy's K samples)
    override :meth:`plan`; the parallel front end sends those out together, the Gymnasium
    one takes them one per step, and the decisions are the same either way.

    Args:
        seed: Seeds every random choice, together with the tree's size.
    """

    name = "agent"

    def __init__(self, seed: int | None = 0) -> None:
        self.seed = 0 if seed is None else int(seed)

    @abc.abstractmethod
    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Action:
        """The next action, from the observation and ``info["tree"]``."""

    def plan(self, obs: dict[str, np.ndarray], info: dict[str, Any], slots: int
             ) -> list[Action]:
        """Up to ``slots`` actions to take at once (default: one, from :meth:`act`)."""
        return [self.act(obs, info)]

    def reset(self, seed: int | None = None) -> None:
        """Called at the start of an episode (no-op by default)."""
        if seed is not None:
            self.seed = int(seed)

    def observe(self, obs, reward, terminated, truncated, info) -> None:
        """Called after every step (no-op by default)."""

    def rng(self, tree: SearchTree, stream: int = 0) -> np.random.Generator:
        """A generator determined by the seed, the tree's size and ``stream``."""
        return np.random.default_rng([self.seed, len(tree), stream])

    def _params(self) -> dict[str, Any]:
        return {"seed": self.seed}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self._params().items())
        return f"{type(self).__name__}({args})"

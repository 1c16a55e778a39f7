"""The agent base class: an outer searcher acting on the reward-design environment."""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from rf_gym import MUTATION_VARIANTS, SearchTree, operator

Action = dict[str, Any]
"""One action of the env's action space: ``{"operator", "node", "partners"}``."""


def softmax(x, temperature: float = 1.0) -> np.ndarray:
    """Numerically stable softmax of ``x / temperature``."""
    z = np.asarray(x, float) / temperature
    z = np.exp(z - z.max())
    return z / z.sum()


def make_action(op: str | int, node: int, capacity: int, partners: tuple[int, ...] = (),
                variant: str = "open", context: int = 0) -> Action:
    """An action dict for the env's action space.

    Args:
        op: Operator name or index.
        node: The node it acts on.
        capacity: The tree's node slots (``tree.capacity``).
        partners: Partner ids; empty lets the env pick them as RF-Agent does.
        variant: For a mutation, one of :data:`~rf_gym.MUTATION_VARIANTS`.
        context: Nodes of the tree the designer sees (0: all of it); the children of one
            expansion or generation share the tree as it was when it began.
    """
    mask = np.zeros(capacity, np.int8)
    mask[list(partners)] = 1
    return {"operator": operator(op).index, "node": int(node), "partners": mask,
            "variant": MUTATION_VARIANTS.index(variant), "context": int(context)}


class Agent(abc.ABC):
    """An outer search strategy (Optuna's ``BaseSampler`` pattern). Implement :meth:`plan`.

    The lifecycle of one search, as a runner (``rf-gym run``, or your loop) drives it:

    1. ``agent.reset(seed)`` once, before the env's first observation;
    2. each step, ``agent.plan(obs, info, slots)`` returns up to ``slots`` actions: the
       PettingZoo front end (``rf_gym.meta.parallel_env``) trains them together, one per slot;
       the Gymnasium front end calls :meth:`act`, which is ``plan(obs, info, 1)[0]``;
    3. after the step, ``agent.observe(obs, reward, terminated, truncated, info)`` for each
       action taken (a no-op unless overridden);
    4. this repeats until the budget of candidates is spent (``terminated``).

    ``info["tree"]`` is the whole :class:`~rf_gym.search.tree.SearchTree`. An agent keeps no state
    that the tree cannot rebuild, so a resumed run takes the same decisions, and a plan
    should not depend on ``slots`` beyond its length: the decisions are then the same
    whether actions are taken one per step or several at once.

    Args:
        seed: Seeds every random choice, together with the tree's size.
    """

    name = "agent"
    paper_profile: str = "controlled"
    """The profile of the searcher's paper (:data:`rf_gym.search.profiles.PROFILES`): its retries,
    LLM features and prompts; ``controlled`` for a searcher that has no paper."""

    def __init__(self, seed: int | None = 0) -> None:
        self.seed = 0 if seed is None else int(seed)

    @abc.abstractmethod
    def plan(self, obs: dict[str, np.ndarray], info: dict[str, Any], slots: int
             ) -> list[Action]:
        """Up to ``slots`` (at least one) actions to take now, from ``obs`` and
        ``info["tree"]``."""

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> Action:
        """The next single action (derived: the first action of a one-slot plan)."""
        return self.plan(obs, info, 1)[0]

    def reset(self, seed: int | None = None) -> None:
        """Called at the start of an episode; sets the seed if given."""
        if seed is not None:
            self.seed = int(seed)

    def observe(self, obs, reward, terminated, truncated, info) -> None:
        """Called after every action taken (no-op by default)."""

    def rng(self, tree: SearchTree, stream: int = 0) -> np.random.Generator:
        """A generator determined by the seed, the tree's size and ``stream``."""
        return np.random.default_rng([self.seed, len(tree), stream])

    def _params(self) -> dict[str, Any]:
        return {"seed": self.seed}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self._params().items())
        return f"{type(self).__name__}({args})"

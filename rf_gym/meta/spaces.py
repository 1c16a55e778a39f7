"""The meta-environment's observation and action spaces, shared by both front ends."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from rf_gym.search.operators import MUTATION_VARIANTS, OPERATORS
from rf_gym.search.tree_arrays import NODE_ARRAYS


def observation_space(capacity: int, budget: int) -> spaces.Dict:
    """The observation space over ``capacity`` node slots."""
    n, n_ops = capacity, len(OPERATORS)
    return spaces.Dict({
        **{name: spaces.Box(a.low, a.high(n, n_ops), (n,), a.dtype)
           for name, a in NODE_ARRAYS.items()},
        "budget_left": spaces.Box(0, budget, (1,), np.int64),
        "action_mask": spaces.Box(0, 1, (n_ops, n), np.int8),
    })


class MaskedActionSpace(spaces.Dict):
    """The action ``Dict`` whose ``sample`` also takes the observation's joint mask.

    ``space.sample(mask=obs["action_mask"])`` (an int8 ``[5, N]`` array, the form
    PettingZoo's ``parallel_api_test`` passes) draws a legal (operator, node) pair uniformly,
    with empty partners so the env picks them, an open mutation and the whole tree as
    context; a dict of per-key masks works as in Gymnasium.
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
                "partners": np.zeros(n, np.int8), "variant": np.int64(0),
                "context": np.int64(0)}


def action_space(capacity: int) -> MaskedActionSpace:
    """``Dict(operator=Discrete(5), node=Discrete(N), partners=MultiBinary(N),
    variant=Discrete(3), context=Discrete(N + 1))``.

    ``variant`` is the kind of a mutation (an index into
    :data:`~rf_gym.search.operators.MUTATION_VARIANTS`; other operators ignore it); ``context`` is
    how many nodes of the tree the designer sees (0: all of it), so the children of one
    expansion, iteration or generation are designed against the same tree however many are
    made per step. Both may be left out of an action (0: open mutation, whole tree).
    """
    return MaskedActionSpace({
        "operator": spaces.Discrete(len(OPERATORS)),
        "node": spaces.Discrete(capacity),
        "partners": spaces.MultiBinary(capacity),
        "variant": spaces.Discrete(len(MUTATION_VARIANTS)),
        "context": spaces.Discrete(capacity + 1),
    })

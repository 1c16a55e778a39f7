"""The tree's part of the observation: fixed-size per-node arrays, kept up to date as nodes
are appended (a race rescoring a node refreshes only its score entries)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from rf_gym.search.node import NO_PARENT, STATUS_CODES, Node


@dataclasses.dataclass(frozen=True)
class NodeArray:
    """One per-node array of the observation: its dtype, its value in an empty slot, and
    its bounds (the upper one from the capacity and the number of operators)."""

    dtype: type
    empty: float
    low: float
    high: Callable[[int, int], float]


NODE_ARRAYS: dict[str, NodeArray] = {
    "score": NodeArray(np.float32, 0.0, 0.0, lambda n, ops: 1.0),
    "parent": NodeArray(np.int64, NO_PARENT, -1, lambda n, ops: n - 1),
    "depth": NodeArray(np.int64, 0, 0, lambda n, ops: n),
    "visits": NodeArray(np.int64, 0, 0, lambda n, ops: n),
    "operator": NodeArray(np.int64, -1, -1, lambda n, ops: ops - 1),
    "status": NodeArray(np.int8, 0, 0, lambda n, ops: 3),
    "self_verify": NodeArray(np.float32, 0.0, -1.0, lambda n, ops: 1.0),
    "score_se": NodeArray(np.float32, 0.0, 0.0, lambda n, ops: 1.0),
    "seeds": NodeArray(np.int64, 0, 0, lambda n, ops: np.iinfo(np.int32).max),
}
"""The tree's part of the observation, array by array (the spaces are built from it)."""


class TreeArrays:
    """The arrays of one tree for one operator index.

    Args:
        capacity: Node slots.
        operator_index: Operator name -> its action index (unknown names get -1).
        score_span: The width of the task's score range, which scales a standard error as
            the score is scaled.
    """

    def __init__(self, capacity: int, operator_index: Mapping[str, int],
                 score_span: float) -> None:
        self.operator_index, self.score_span = operator_index, score_span
        self.out = {name: np.full(capacity, a.empty, a.dtype) for name, a in NODE_ARRAYS.items()}
        self.filled = 0

    def refresh(self, nodes: Sequence[Node]) -> dict[str, np.ndarray]:
        """Adds the nodes appended since the last call; returns copies of the arrays."""
        out = self.out
        for node in nodes[self.filled:]:
            i = node.id
            out["parent"][i] = node.parent
            out["depth"][i] = node.depth
            out["operator"][i] = self.operator_index.get(node.operator, -1)
            out["status"][i] = STATUS_CODES[node.status]
            out["self_verify"][i] = node.self_verify
            self._fill_scores(node)
            out["visits"][i] = 1
            while node.parent != NO_PARENT:  # one more node in each ancestor's subtree
                out["visits"][node.parent] += 1
                node = nodes[node.parent]
        self.filled = len(nodes)
        return {key: value.copy() for key, value in out.items()}

    def rescore(self, node: Node) -> None:
        """Refreshes a node already in the arrays whose score a race changed."""
        if node.id < self.filled:
            self._fill_scores(node)

    def _fill_scores(self, node: Node) -> None:
        """A node's entries that a race can change: score, standard error, seeds."""
        i, out = node.id, self.out
        out["score"][i] = node.scaled_score
        out["seeds"][i] = len(node.seeds) if node.ok else 0
        out["score_se"][i] = 0.0 if math.isnan(node.score_se) else \
            min(node.score_se / self.score_span, 1.0)

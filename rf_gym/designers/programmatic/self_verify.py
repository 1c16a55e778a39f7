"""The programmatic designer's self-verify: a surrogate score from already-trained nodes.

A candidate is rated by how the nodes that resemble it did: the similarity-weighted mean of
their scaled scores, centred on the mean of all trained candidates, divided by their spread
and squashed by ``tanh``, then shrunk towards 0 when little similar evidence exists.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic.feedback_reading import node_terms
from rf_gym.designers.programmatic.terms import Pair, Structure, Term, pair, structure

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.tree import Node, SearchTree

SAME_PAIR = 0.7
"""Match credit for the same (variable, kind); the same full structure adds the rest to 1."""
SAME_VARIABLE = 0.3
"""Match credit for the same variable shaped another way."""
MIN_SPREAD = 0.05
"""Floor of the score spread the deviation is divided by."""
GAIN = 2.0


Signature = tuple[Pair, Structure, str | None]
"""A term's (pair, structure, variable): all that matching compares."""


def signature(terms: Sequence[Term]) -> list[Signature]:
    return [(pair(t), structure(t), t.var) for t in terms]


def _match(a: Signature, b: Signature) -> float:
    if a[0] == b[0]:
        return 1.0 if a[1] == b[1] else SAME_PAIR
    if a[2] is not None and a[2] == b[2]:
        return SAME_VARIABLE
    return 0.0


def _similarity(a: list[Signature], b: list[Signature]) -> float:
    if not a or not b:
        return 0.0
    ab = sum(max(_match(x, y) for y in b) for x in a) / len(a)
    ba = sum(max(_match(y, x) for x in a) for y in b) / len(b)
    return (ab + ba) / 2


def similarity(a: Sequence[Term], b: Sequence[Term]) -> float:
    """Symmetric similarity in ``[0, 1]`` of two term lists (1 for the same structure)."""
    return _similarity(signature(a), signature(b))


_CHECKED: dict[int, tuple[Node, list[Signature] | None]] = {}
_CHECKED_MAX = 65_536


def _evidence(node: Node, task: TaskSpec) -> list[Signature] | None:
    """The signature of ``node_terms``, memoized per node object (a trained node's terms never
    change), so rating a candidate against a large tree does not re-read every node."""
    hit = _CHECKED.get(id(node))
    if hit is not None and hit[0] is node:
        return hit[1]
    if len(_CHECKED) >= _CHECKED_MAX:
        _CHECKED.clear()
    terms = node_terms(node, task)
    sig = signature(terms) if terms else None
    _CHECKED[id(node)] = (node, sig)
    return sig


def surrogate_score(terms: Sequence[Term], tree: SearchTree, task: TaskSpec) -> float:
    """Self-verify rating of ``terms`` in ``[-1, 1]`` (0 when the tree has nothing to say).

    Args:
        terms: The candidate's terms.
        tree: The search tree; its ok candidates with terms are the evidence.
        task: The task spec, to read the nodes' terms.
    """
    ok = [n for n in tree.nodes[1:] if n.ok and math.isfinite(n.scaled_score)]
    evidence = []
    mine = signature(terms)
    for node in ok:
        other = _evidence(node, task)
        if other:
            evidence.append((_similarity(mine, other) ** 2, node.scaled_score))
    weight = sum(w for w, _ in evidence)
    if not terms or weight <= 0:
        return 0.0
    scores = np.array([n.scaled_score for n in ok], dtype=float)
    centre, spread = float(scores.mean()), max(float(scores.std()), MIN_SPREAD)
    deviation = sum(w * (s - centre) for w, s in evidence) / weight
    confidence = weight / (weight + 1.0)
    return float(np.clip(math.tanh(GAIN * deviation / spread) * confidence, -1.0, 1.0))

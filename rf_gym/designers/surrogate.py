"""The programmatic designer's self-verify: a surrogate score from already-trained nodes.

A candidate is rated by how the nodes that resemble it did: the similarity-weighted mean of
their scaled scores, centred on the mean of all trained candidates, divided by their spread
and squashed by ``tanh``, then shrunk towards 0 when little similar evidence exists.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rf_gym.designers.grammar import Term, pair, structure
from rf_gym.designers.reading import node_terms

SAME_PAIR = 0.7
"""Match credit for the same (variable, kind); the same full structure adds the rest to 1."""
SAME_VARIABLE = 0.3
"""Match credit for the same variable shaped another way."""
MIN_SPREAD = 0.05
"""Floor of the score spread the deviation is divided by."""
GAIN = 2.0


def _match(a: Term, b: Term) -> float:
    if pair(a) == pair(b):
        return 1.0 if structure(a) == structure(b) else SAME_PAIR
    if a.get("var") is not None and a.get("var") == b.get("var"):
        return SAME_VARIABLE
    return 0.0


def similarity(a: Sequence[Term], b: Sequence[Term]) -> float:
    """Symmetric similarity in ``[0, 1]`` of two term lists (1 for the same structure)."""
    if not a or not b:
        return 0.0
    ab = sum(max(_match(x, y) for y in b) for x in a) / len(a)
    ba = sum(max(_match(y, x) for x in a) for y in b) / len(b)
    return (ab + ba) / 2


def surrogate_score(terms: Sequence[Term], tree: Any, task: Any) -> float:
    """Self-verify rating of ``terms`` in ``[-1, 1]`` (0 when the tree has nothing to say).

    Args:
        terms: The candidate's terms.
        tree: The search tree; its ok candidates with terms are the evidence.
        task: The task spec, to read the nodes' terms.
    """
    ok = [n for n in getattr(tree, "nodes", [])[1:] if n.ok and math.isfinite(n.scaled_score)]
    evidence = []
    for node in ok:
        other = node_terms(node, task)
        if other:
            evidence.append((similarity(terms, other) ** 2, node.scaled_score))
    weight = sum(w for w, _ in evidence)
    if not terms or weight <= 0:
        return 0.0
    scores = np.array([n.scaled_score for n in ok], dtype=float)
    centre, spread = float(scores.mean()), max(float(scores.std()), MIN_SPREAD)
    deviation = sum(w * (s - centre) for w, s in evidence) / weight
    confidence = weight / (weight + 1.0)
    return float(np.clip(math.tanh(GAIN * deviation / spread) * confidence, -1.0, 1.0))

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


_CHECKED: dict[int, tuple[Node, np.ndarray | None]] = {}
_CHECKED_MAX = 65_536
_IDS: dict[object, int] = {None: -1}


def _codes(sig: list[Signature]) -> np.ndarray:
    """``int [3, m]``: each term's pair, structure and variable as interned ids (-1: none)."""
    return np.array([[_IDS.setdefault(part, len(_IDS)) for part in term] for term in sig],
                    dtype=np.int64).T.reshape(3, len(sig))


def _evidence(node: Node, task: TaskSpec) -> np.ndarray | None:
    """The :func:`_codes` of ``node_terms``, memoized per node object (a trained node's terms
    never change), so rating a candidate against a large tree does not re-read every node."""
    hit = _CHECKED.get(id(node))
    if hit is not None and hit[0] is node:
        return hit[1]
    if len(_CHECKED) >= _CHECKED_MAX:
        _CHECKED.clear()
    terms = node_terms(node, task)
    codes = _codes(signature(terms)) if terms else None
    _CHECKED[id(node)] = (node, codes)
    return codes


def _similarities(mine: np.ndarray, others: list[np.ndarray]) -> list[float]:
    """:func:`_similarity` of ``mine`` with each of ``others`` (all :func:`_codes`), the match
    matrix built at once; the sums run in the same order as ``_similarity``'s, so the values
    are the same to the last bit."""
    tree = np.concatenate(others, axis=1)
    same_pair = mine[0][:, None] == tree[0][None, :]
    match = np.where(same_pair, np.where(mine[1][:, None] == tree[1][None, :], 1.0, SAME_PAIR),
                     np.where((mine[2][:, None] == tree[2][None, :]) & (mine[2][:, None] >= 0),
                              SAME_VARIABLE, 0.0))
    sizes = [o.shape[1] for o in others]
    starts = np.cumsum([0, *sizes[:-1]])
    best_of_theirs = np.maximum.reduceat(match, starts, axis=1).T.tolist()
    best_of_mine = match.max(axis=0).tolist()
    k = mine.shape[1]
    out = []
    for start, size, column in zip(starts.tolist(), sizes, best_of_theirs, strict=True):
        ab = sum(column) / k
        ba = sum(best_of_mine[start:start + size]) / size
        out.append((ab + ba) / 2)
    return out


def surrogate_score(terms: Sequence[Term], tree: SearchTree, task: TaskSpec) -> float:
    """Self-verify rating of ``terms`` in ``[-1, 1]`` (0 when the tree has nothing to say).

    Args:
        terms: The candidate's terms.
        tree: The search tree; its ok candidates with terms are the evidence.
        task: The task spec, to read the nodes' terms.
    """
    ok = [n for n in tree.nodes[1:] if n.ok and math.isfinite(n.scaled_score)]
    if not terms:
        return 0.0
    found = [(codes, n.scaled_score) for n in ok if (codes := _evidence(n, task)) is not None]
    if not found:
        return 0.0
    similar = _similarities(_codes(signature(terms)), [codes for codes, _ in found])
    evidence = [(sim ** 2, score) for sim, (_, score) in zip(similar, found, strict=True)]
    weight = sum(w for w, _ in evidence)
    if weight <= 0:
        return 0.0
    scores = np.array([n.scaled_score for n in ok], dtype=float)
    centre, spread = float(scores.mean()), max(float(scores.std()), MIN_SPREAD)
    deviation = sum(w * (s - centre) for w, s in evidence) / weight
    confidence = weight / (weight + 1.0)
    return float(np.clip(math.tanh(GAIN * deviation / spread) * confidence, -1.0, 1.0))

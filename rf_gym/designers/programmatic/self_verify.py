"""The programmatic designer's self-verify: a surrogate score from already-trained nodes.

A candidate is rated by how the nodes that resemble it did: the similarity-weighted mean of
their scaled scores, centred on the mean of all trained candidates, divided by their spread
and squashed by ``tanh``, then shrunk towards 0 when little similar evidence exists.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic.feedback_reading import node_terms
from rf_gym.designers.programmatic.terms import Pair, Structure, Term, pair, structure

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node, SearchTree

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


_IDS: dict[object, int] = {None: -1}


def _codes(sig: list[Signature]) -> np.ndarray:
    """``int [3, m]``: each term's pair, structure and variable as interned ids (-1: none)."""
    return np.array([[_IDS.setdefault(part, len(_IDS)) for part in term] for term in sig],
                    dtype=np.int64).T.reshape(3, len(sig))


class _Evidence:
    """The tree's evidence (each ok node's score and, if it has terms, their :func:`_codes`),
    read once per node: trees grow (a node is rescored only by a race, which the tree's
    ``revision`` counts) and a prefix view shares their node objects, so a grown tree adds
    only its new nodes, and a prefix reads the first part of what is kept.
    The codes sit side by side in one ``int [3, width]`` buffer."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self.revision = 0
        self._clear()

    def _clear(self) -> None:
        self.nodes: list[Node] = []  # every non-root node read, in tree order
        self.scores: list[float] = []  # the ok ones' scaled scores
        self.found: list[float] = []  # the scores of those with terms
        self.scored: list[Node] = []  # the nodes of ``scores``
        self.with_terms: list[Node] = []  # the nodes of ``found``
        self.starts: list[int] = []  # their codes' first column
        self.sizes: list[int] = []  # and number of terms
        self.upto: list[tuple[int, int]] = []  # per node read: (len(scores), len(found))
        self.matrix = np.empty((3, 256), np.int64)
        self.width = 0

    def view(self, nodes: list[Node], revision: int = 0
             ) -> tuple[list[float], list[float], np.ndarray, np.ndarray, np.ndarray]:
        """For ``nodes`` (a tree's, root excluded): the ok scores, the scores of those with
        terms, and their codes, starts and sizes. ``revision`` is the tree's count of
        rescored nodes (a race's new seeds): when it changed, everything is read again."""
        if revision != self.revision:  # a race rescored nodes: their terms stay
            self.scores = [n.scaled_score for n in self.scored]
            self.found = [n.scaled_score for n in self.with_terms]
            self.revision = revision
        n, known = len(nodes), len(self.nodes)
        if n > known:  # the same tree grown, or another one
            if known and nodes[known - 1] is not self.nodes[-1]:
                self._clear()
            for node in nodes[len(self.nodes):]:
                self._read(node)
        elif n and nodes[n - 1] is not self.nodes[n - 1]:  # another tree
            self._clear()
            for node in nodes:
                self._read(node)
        oks, found = self.upto[n - 1] if n else (0, 0)
        width = self.starts[found - 1] + self.sizes[found - 1] if found else 0
        return (self.scores[:oks], self.found[:found], self.matrix[:, :width],
                np.array(self.starts[:found], np.int64), np.array(self.sizes[:found], np.int64))

    def _read(self, node: Node) -> None:
        self.nodes.append(node)
        if node.ok and math.isfinite(node.scaled_score):
            self.scores.append(node.scaled_score)
            self.scored.append(node)
            terms = node_terms(node, self.task)
            if terms:
                codes = _codes(signature(terms))
                size = codes.shape[1]
                if self.width + size > self.matrix.shape[1]:
                    grown = np.empty((3, 2 * (self.width + size)), np.int64)
                    grown[:, :self.width] = self.matrix[:, :self.width]
                    self.matrix = grown
                self.matrix[:, self.width:self.width + size] = codes
                self.found.append(node.scaled_score)
                self.with_terms.append(node)
                self.starts.append(self.width)
                self.sizes.append(size)
                self.width += size
        self.upto.append((len(self.scores), len(self.found)))


_EVIDENCE: OrderedDict[int, _Evidence] = OrderedDict()
"""The evidence kept per task object, for the few trees rated last (a run rates one tree
after another as it grows; each kept entry holds its tree's nodes)."""
_EVIDENCE_KEPT = 8


def _evidence(task: TaskSpec) -> _Evidence:
    kept = _EVIDENCE.get(id(task))
    if kept is None or kept.task is not task:
        kept = _EVIDENCE[id(task)] = _Evidence(task)
        while len(_EVIDENCE) > _EVIDENCE_KEPT:
            _EVIDENCE.popitem(last=False)
    _EVIDENCE.move_to_end(id(task))
    return kept


def _similarities_at(mine: np.ndarray, tree: np.ndarray, starts: np.ndarray,
                     sizes: np.ndarray) -> np.ndarray:
    """:func:`_similarity` of ``mine`` with each term list ``tree[:, start:start + size]``,
    the match matrix built at once; every sum adds the same numbers in the same order as
    ``_similarity``'s (one column of terms at a time), so the values are the same to the
    last bit."""
    same_pair = mine[0][:, None] == tree[0][None, :]
    match = np.where(same_pair, np.where(mine[1][:, None] == tree[1][None, :], 1.0, SAME_PAIR),
                     np.where((mine[2][:, None] == tree[2][None, :]) & (mine[2][:, None] >= 0),
                              SAME_VARIABLE, 0.0))
    best_of_theirs = np.maximum.reduceat(match, starts, axis=1)  # [k, others]
    ab = best_of_theirs[0].copy()
    for row in best_of_theirs[1:]:
        ab += row
    best_of_mine = np.append(match.max(axis=0), 0.0)  # the 0 pads short term lists
    offsets = np.arange(int(sizes.max()))
    index = np.where(offsets[None, :] < sizes[:, None], starts[:, None] + offsets[None, :],
                     len(best_of_mine) - 1)
    mine_best = best_of_mine[index]  # [others, longest]
    ba = mine_best[:, 0].copy()
    for column in mine_best.T[1:]:
        ba += column
    return (ab / mine.shape[1] + ba / sizes) / 2


def self_verify_rating(terms: Sequence[Term], tree: SearchTree, task: TaskSpec) -> float:
    """Self-verify rating of ``terms`` in ``[-1, 1]`` (0 when the tree has nothing to say).

    Args:
        terms: The candidate's terms.
        tree: The search tree; its ok candidates with terms are the evidence.
        task: The task spec, to read the nodes' terms.
    """
    if not terms:
        return 0.0
    scores, found, codes, starts, sizes = _evidence(task).view(tree.nodes[1:], tree.revision)
    if not found:
        return 0.0
    similar = _similarities_at(_codes(signature(terms)), codes, starts, sizes).tolist()
    evidence = [(sim ** 2, score) for sim, score in zip(similar, found, strict=True)]
    weight = sum(w for w, _ in evidence)
    if weight <= 0:
        return 0.0
    ok = np.array(scores, dtype=float)
    centre, spread = float(ok.mean()), max(float(ok.std()), MIN_SPREAD)
    deviation = sum(w * (s - centre) for w, s in evidence) / weight
    confidence = weight / (weight + 1.0)
    return float(np.clip(math.tanh(GAIN * deviation / spread) * confidence, -1.0, 1.0))

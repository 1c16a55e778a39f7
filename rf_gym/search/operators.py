"""The five operators: what each one does, how many partners it takes, when it is legal.

An action names an operator, the node it acts on and, optionally, partner nodes. Everything
that depends on *which* operator it is lives here, in one :class:`Operator` object per
operator (Optuna's crossover operators with their ``n_parents`` are the model):

- its name and its index in the action space's ``operator`` field;
- how many partners it takes (``min_partners``/``max_partners``);
- on which nodes it is legal on a given tree (the action mask, MCTS's legality check), and
  why it is not (the error an illegal action gets);
- which partners the env picks when an agent leaves ``partners`` empty (RF-Agent's rules, as
  its ``rfagent_algo.py`` implements them);
- which nodes the designer is shown (``design_parents``).

Any finished candidate can be acted on, a failed one included: its code and its error are
what the designer then works from (RF-Agent expands failed nodes the same way).

>>> from rf_gym.search.operators import operator
>>> operator("crossover").max_partners, operator(2).name
(3, 'crossover')
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from rf_gym.search.tree import ROOT, Node, SearchTree

MAX_PARTNERS = 3
"""Most partners an operator takes (RF-Agent draws 1-3)."""
PATH_LENGTH = 4
"""Nodes path reasoning reads: the node and its nearest ancestors, root excluded."""
ELITE_RANK_OFFSET = 2
"""Crossover partners are drawn from the elites with weight ``1 / (rank + 2)``."""
ELITE_SIZE = 10
"""RF-Agent's elite set: the 10 best candidates by their own score, failed ones counting 0."""
MUTATION_VARIANTS = ("open", "mechanism", "parameters")
"""Kinds of mutation, by the action's ``variant`` index: ``open`` (one prompt, the designer
decides what to change from the feedback, as Eureka's reflection), ``mechanism`` (change how
the reward works) and ``parameters`` (keep its structure, tune its numbers), RF-Agent's two."""


@dataclasses.dataclass(frozen=True)
class Operator:
    """One operator of the action space. Subclasses override the legality and partner hooks.

    Attributes:
        name: Its name, e.g. ``"crossover"``.
        index: Its value in the action's ``operator`` field.
        min_partners: Fewest partners it uses (0: it takes none).
        max_partners: Most partners it takes.
        summary: What it asks the designer for, in one line.
    """

    name: str
    index: int
    min_partners: int = 0
    max_partners: int = 0
    summary: str = ""

    @property
    def takes_partners(self) -> bool:
        return self.max_partners > 0

    def legal_nodes(self, tree: SearchTree) -> list[int]:
        """Ids of the nodes it may act on now (the ``action_mask`` row): every candidate
        (a node's id is its position in the tree)."""
        return list(range(1, len(tree)))

    def is_legal(self, tree: SearchTree, node: int) -> bool:
        return node in self.legal_nodes(tree)

    def why_illegal(self, tree: SearchTree, node: int) -> str:
        """Why acting on ``node`` is illegal (the caller knows that it is)."""
        if node >= len(tree):
            return f"node {node} does not exist yet (the tree has {len(tree)} nodes)"
        if node == ROOT:
            return f"{self.name} needs a candidate node, not the root"
        return self._why(tree, node)

    def _why(self, tree: SearchTree, node: int) -> str:
        return f"{self.name} cannot act on node {node}"

    def choose_partners(self, tree: SearchTree, node: int, rng: np.random.Generator
                        ) -> tuple[int, ...]:
        """The partners the env picks when an agent gives none (none by default)."""
        return ()

    def design_parents(self, tree: SearchTree, node: int, partners: Sequence[int]
                       ) -> list[Node]:
        """The nodes the designer is shown, the acted-on node first."""
        return [tree[node], *(tree[p] for p in partners)]


@dataclasses.dataclass(frozen=True)
class Init(Operator):
    """A fresh candidate from the task alone; acts on the root only."""

    def legal_nodes(self, tree: SearchTree) -> list[int]:
        return [ROOT]

    def why_illegal(self, tree: SearchTree, node: int) -> str:
        if node >= len(tree):
            return super().why_illegal(tree, node)
        return "init acts on the root (node 0) only"


@dataclasses.dataclass(frozen=True)
class Mutation(Operator):
    """A changed copy of one node (its mechanism, or its parameters)."""


@dataclasses.dataclass(frozen=True)
class Crossover(Operator):
    """The node combined with 1-3 partners: by default, RF-Agent's draw from its elite set."""

    def legal_nodes(self, tree: SearchTree) -> list[int]:
        ids = super().legal_nodes(tree)
        return ids if len(ids) >= 2 else []

    def _why(self, tree: SearchTree, node: int) -> str:
        return "crossover needs at least two candidates"

    def choose_partners(self, tree: SearchTree, node: int, rng: np.random.Generator
                        ) -> tuple[int, ...]:
        """k uniform in {1, 2, 3}, drawn *with replacement* from the elite set (the node
        itself included) with weights ``1 / (rank + 2)``, as RF-Agent does."""
        pool = elite_set(tree)
        if not pool:
            return ()
        weights = 1.0 / (np.arange(len(pool)) + ELITE_RANK_OFFSET)
        k = int(rng.integers(1, MAX_PARTNERS + 1))
        picked = rng.choice(len(pool), size=k, replace=True, p=weights / weights.sum())
        return tuple(pool[i] for i in picked)


@dataclasses.dataclass(frozen=True)
class PathReasoning(Operator):
    """A new candidate from the trend along the node's path (it and its ancestors)."""

    def design_parents(self, tree: SearchTree, node: int, partners: Sequence[int]
                       ) -> list[Node]:
        path = [tree[node], *tree.ancestors(node)]
        return [n for n in path if n.id != ROOT][:PATH_LENGTH]


@dataclasses.dataclass(frozen=True)
class DifferentThought(Operator):
    """A new direction, away from 1-3 other subtrees of the root: by default RF-Agent's pick
    of a node at a random depth down each of them."""

    def legal_nodes(self, tree: SearchTree) -> list[int]:
        if len(tree.children(ROOT)) < 2:
            return []
        return super().legal_nodes(tree)

    def _why(self, tree: SearchTree, node: int) -> str:
        return "different_thought needs another subtree of the root"

    def choose_partners(self, tree: SearchTree, node: int, rng: np.random.Generator
                        ) -> tuple[int, ...]:
        """min(k, others) other root subtrees, k uniform in {1, 2, 3}, chosen uniformly
        without replacement; from each, the node at a uniformly random depth on the path that
        descends to the child with the best own score (failed ones count 0)."""
        mine = tree.top_ancestors()[node]
        others = [c.id for c in tree.children(ROOT) if c.id != mine]
        k = min(int(rng.integers(1, MAX_PARTNERS + 1)), len(others))
        if not others:
            return ()
        picked = rng.choice(len(others), size=k, replace=False)
        return tuple(_greedy_descent(tree, others[i], rng) for i in picked)


def own_score(node: Node) -> float:
    """A candidate's own score as RF-Agent counts it: its scaled score, 0 if it failed."""
    return node.scaled_score if node.ok else 0.0


def elite_set(tree: SearchTree, k: int = ELITE_SIZE) -> list[int]:
    """RF-Agent's elite set: the ``k`` best candidates by own score, failed ones included
    (at 0), the older first among ties."""
    return [n.id for n in sorted(tree.candidates, key=lambda n: (-own_score(n), n.id))[:k]]


def _height(tree: SearchTree, node: int) -> int:
    kids = tree.children(node)
    return 1 + max(_height(tree, c.id) for c in kids) if kids else 0


def _greedy_descent(tree: SearchTree, top: int, rng: np.random.Generator) -> int:
    node = top
    for _ in range(int(rng.integers(0, _height(tree, top) + 1))):
        kids = tree.children(node)
        if not kids:
            break
        node = max(kids, key=lambda c: (own_score(c), -c.id)).id
    return node


OPERATORS: tuple[Operator, ...] = (
    Init("init", 0, summary="a fresh candidate from the task description"),
    Mutation("mutation", 1, summary="change one candidate's mechanism or parameters"),
    Crossover("crossover", 2, 1, MAX_PARTNERS, "combine a candidate with 1-3 partners"),
    PathReasoning("path_reasoning", 3, summary="continue the trend along a candidate's path"),
    DifferentThought("different_thought", 4, 1, MAX_PARTNERS,
                     "move away from 1-3 other subtrees of the root"),
)
"""Every operator, in the order of the action space's ``operator`` index."""
OPERATOR_NAMES: tuple[str, ...] = tuple(op.name for op in OPERATORS)
OPERATOR_INDEX: dict[str, int] = {op.name: op.index for op in OPERATORS}
INIT, MUTATION, CROSSOVER, PATH_REASONING, DIFFERENT_THOUGHT = OPERATORS


def operator(key: str | int | Operator) -> Operator:
    """The operator named ``key``, or with index ``key``.

    Raises:
        ValueError: no such operator; the message lists them.
    """
    if isinstance(key, Operator):
        return key
    if isinstance(key, str) and key in OPERATOR_INDEX:
        return OPERATORS[OPERATOR_INDEX[key]]
    if not isinstance(key, (str, bool)) and isinstance(key, (int, np.integer)) \
            and 0 <= int(key) < len(OPERATORS):
        return OPERATORS[int(key)]
    choices = ", ".join(f"{op.index} {op.name}" for op in OPERATORS)
    raise ValueError(f"unknown operator {key!r}; the operators are {choices}")

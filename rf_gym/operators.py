"""The five operators: what each one does, how many partners it takes, when it is legal.

An action names an operator, the node it acts on and, optionally, partner nodes. Everything
that depends on *which* operator it is lives here, in one :class:`Operator` object per
operator (Optuna's crossover operators with their ``n_parents`` are the model):

- its name and its index in the action space's ``operator`` field;
- how many partners it takes (``min_partners``/``max_partners``);
- on which nodes it is legal on a given tree (the action mask, MCTS's legality check), and
  why it is not (the error an illegal action gets);
- which partners the env picks when an agent leaves ``partners`` empty (RF-Agent's rules);
- which nodes the designer is shown (``design_parents``).

>>> from rf_gym.operators import operator
>>> operator("crossover").max_partners, operator(2).name
(3, 'crossover')
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from rf_gym.tree import ROOT, Node, SearchTree, best_of

MAX_PARTNERS = 3
"""Most partners an operator takes (RF-Agent draws 1-3)."""
PATH_LENGTH = 4
"""Nodes path reasoning reads: the node and its nearest ancestors, root excluded."""
ELITE_RANK_OFFSET = 2
"""Crossover partners are drawn from the elites with weight ``1 / (rank + 2)``."""
MUTATION_VARIANTS = ("mechanism", "parameters")
"""The two kinds of mutation: change how a term works, or tune its numbers."""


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
        """Ids of the nodes it may act on now (the ``action_mask`` row)."""
        return [n.id for n in tree.ok_candidates()]

    def is_legal(self, tree: SearchTree, node: int) -> bool:
        return node in self.legal_nodes(tree)

    def why_illegal(self, tree: SearchTree, node: int) -> str:
        """Why acting on ``node`` is illegal (the caller knows that it is)."""
        if node >= len(tree):
            return f"node {node} does not exist yet (the tree has {len(tree)} nodes)"
        if node == ROOT:
            return f"{self.name} needs a candidate node, not the root"
        if not tree[node].ok:
            return f"node {node} failed ({tree[node].error}); only ok nodes can be used"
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
    """The node combined with 1-3 partners (by default elites drawn by rank weight)."""

    def legal_nodes(self, tree: SearchTree) -> list[int]:
        ok = super().legal_nodes(tree)
        return ok if len(ok) >= 2 else []

    def _why(self, tree: SearchTree, node: int) -> str:
        return "crossover needs at least two ok candidates"

    def choose_partners(self, tree: SearchTree, node: int, rng: np.random.Generator
                        ) -> tuple[int, ...]:
        pool = [n.id for n in tree.elites() if n.id != node]
        return _draw(pool, 1.0 / (np.arange(len(pool)) + ELITE_RANK_OFFSET), rng)


@dataclasses.dataclass(frozen=True)
class PathReasoning(Operator):
    """A new candidate from the trend along the node's path (it and its ancestors)."""

    def design_parents(self, tree: SearchTree, node: int, partners: Sequence[int]
                       ) -> list[Node]:
        path = [tree[node], *tree.ancestors(node)]
        return [n for n in path if n.id != ROOT][:PATH_LENGTH]


@dataclasses.dataclass(frozen=True)
class DifferentThought(Operator):
    """A new direction, away from 1-3 other subtrees of the root (by default their best)."""

    def legal_nodes(self, tree: SearchTree) -> list[int]:
        elsewhere = tree.with_other_ok_subtree()
        return [i for i in super().legal_nodes(tree) if i in elsewhere]

    def _why(self, tree: SearchTree, node: int) -> str:
        return "different_thought needs an ok candidate in another subtree of the root"

    def choose_partners(self, tree: SearchTree, node: int, rng: np.random.Generator
                        ) -> tuple[int, ...]:
        pool = other_subtree_bests(tree, node)
        return _draw(pool, np.ones(len(pool)), rng)


def other_subtree_bests(tree: SearchTree, node: int) -> list[int]:
    """Best ok node of each root subtree other than ``node``'s own."""
    mine = tree.top_ancestors()[node]
    best = (best_of(tree.subtree(c.id)) for c in tree.children(ROOT) if c.id != mine)
    return [b.id for b in best if b is not None]


def _draw(pool: list[int], weights: np.ndarray, rng: np.random.Generator) -> tuple[int, ...]:
    """1 to ``MAX_PARTNERS`` distinct ids from ``pool`` with probability ∝ ``weights``."""
    if not pool:
        return ()
    k = int(rng.integers(1, min(MAX_PARTNERS, len(pool)) + 1))
    picked = rng.choice(len(pool), size=k, replace=False, p=weights / weights.sum())
    return tuple(pool[i] for i in sorted(picked))


OPERATORS: tuple[Operator, ...] = (
    Init("init", 0, summary="a fresh candidate from the task description"),
    Mutation("mutation", 1, summary="change one candidate's mechanism or parameters"),
    Crossover("crossover", 2, 1, MAX_PARTNERS, "combine a candidate with 1-3 partners"),
    PathReasoning("path_reasoning", 3, summary="continue the trend along a candidate's path"),
    DifferentThought("different_thought", 4, 1, MAX_PARTNERS,
                     "move away from 1-3 other subtrees"),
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


def next_mutation_variant(tree: SearchTree, node: int, pending: Sequence[Node] = ()) -> str:
    """Mutations of one node alternate: mechanism, parameters, mechanism, ...

    ``pending`` are nodes designed in the same step but not yet in the tree.
    """
    siblings = [*tree.children(node), *pending]
    done = sum(1 for c in siblings if c.parent == node and c.operator == MUTATION.name)
    return MUTATION_VARIANTS[done % len(MUTATION_VARIANTS)]

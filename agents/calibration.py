"""Calibration searchers: a best-first climber, a worst-first climber and init-only sampling.

They are the ruler's test (``benchmarks/landscape.py``): a comparison on which refining the
best candidate does not beat refining the worst, or beat drawing fresh ones, cannot tell any
searcher from another. All three follow one rule that is easy to state:

* both climbers start with :data:`FIRST_INITS` ``init`` candidates (two: the fewest with
  which every operator is legal, different_thought needing a second subtree of the root);
  then each step refines one node, the operator taken from :data:`REFINEMENTS` in turn by
  step (mutation, crossover, path reasoning, different thought, mutation, ...), so a tree
  holds each operator's children in equal numbers; the env picks partners as RF-Agent does;
* ``init-only`` draws only ``init`` candidates.

Every ``init`` of the three is designed from the task alone (``context=1``: the designer is
shown the root only), so node *t* of an init-only search is the fresh candidate any of them
would have drawn at step *t* of a search with the same seed: the climbers' first nodes are
init-only's, and a child at step *t* can be set against a fresh init at the same point.

>>> agents.make("best-first", seed=0)                           # doctest: +SKIP
"""

from __future__ import annotations

from agents.base import Action, Agent, make_action
from rf_gym import ROOT, Node, SearchTree, best_of, operator

FIRST_INITS = 2
"""``init`` candidates a climber starts with."""
REFINEMENTS = ("mutation", "crossover", "path_reasoning", "different_thought")
"""The climbers' operators, in the order of their rotation by step."""
FRESH = 1
"""The ``context`` of every init: the designer sees the root alone."""


def refinement_at(step: int) -> str:
    """The operator a climber refines with at ``step`` (candidates so far, from
    :data:`FIRST_INITS` on)."""
    return REFINEMENTS[(step - FIRST_INITS) % len(REFINEMENTS)]


def worst_of(nodes) -> Node | None:
    """The fully trained node with the lowest scaled score (lowest id on ties), or None;
    failed and pruned nodes are left out, as :func:`~rf_gym.best_of` leaves them."""
    ok = [n for n in nodes if n.ok and not n.pruned]
    return min(ok, key=lambda n: (n.scaled_score, n.id)) if ok else None


def _inits(tree: SearchTree, count: int) -> list[Action]:
    return [make_action("init", ROOT, tree.capacity, context=FRESH) for _ in range(count)]


class _Climber(Agent):
    """Refines one node a step, chosen by :meth:`target`, with the operators in rotation."""

    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        step = len(tree) - 1
        if step < FIRST_INITS:  # decided without any result: sent together
            left = int(obs["budget_left"][0])
            return _inits(tree, max(1, min(slots, FIRST_INITS - step, left)))
        node = self.target(tree.candidates)
        if node is None:  # nothing trained yet: every candidate failed
            return _inits(tree, 1)
        op = refinement_at(step)
        if not operator(op).is_legal(tree, node.id):
            op = "mutation"
        return [make_action(op, node.id, tree.capacity)]

    def target(self, nodes: list[Node]) -> Node | None:
        raise NotImplementedError


class BestFirstAgent(_Climber):
    """Best-first hill climber: refines the best trained candidate so far, operators in
    rotation (a calibration searcher: it should beat worst-first and init-only).

    Two inits (designed from the task alone), then at each step the candidate with the
    highest score (failed ones left out) gets the next operator of mutation, crossover,
    path reasoning, different thought. One action a step after the inits: its choice waits
    for the last result. It follows no paper (``--profile paper`` runs ``controlled``).
    """

    name = "best-first"

    def target(self, nodes: list[Node]) -> Node | None:
        return best_of(nodes)


class WorstFirstAgent(_Climber):
    """Worst-first climber: refines the worst trained candidate so far, operators in
    rotation (a calibration searcher: the one every searcher should beat).

    The same two inits and rotation as ``best-first``; at each step the candidate with the
    lowest score that trained (failed ones left out) is refined. It follows no paper.
    """

    name = "worst-first"

    def target(self, nodes: list[Node]) -> Node | None:
        return worst_of(nodes)


class InitOnlyAgent(Agent):
    """Init-only sampling: every candidate a fresh ``init`` (a calibration searcher: the
    score of sampling without refinement).

    Each init is designed from the task alone, so node *t* is the fresh candidate a climber
    would have drawn at step *t*; a plan fills every slot. It follows no paper.
    """

    name = "init-only"

    def plan(self, obs, info, slots: int) -> list[Action]:
        left = int(obs["budget_left"][0])
        return _inits(info["tree"], max(1, min(slots, left)))

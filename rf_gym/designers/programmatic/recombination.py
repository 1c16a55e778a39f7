"""Operators that read several nodes: crossover, path reasoning and different thought.

Like :mod:`.mutation`, each returns new terms and notes for the design
thought, or ``None`` for the terms when the nodes give it nothing to work with (the designer
then falls back and says so).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic import sampling as sp
from rf_gym.designers.programmatic.diagnosis import credit, drawn_spread, spread_factor
from rf_gym.designers.programmatic.feedback_reading import (
    Notes,
    Signal,
    node_terms,
    signals_of,
)
from rf_gym.designers.programmatic.prose import component_name
from rf_gym.designers.programmatic.terms import (
    LOCATION_PARAMS,
    POSITIVE_PARAMS,
    Pair,
    Structure,
    Term,
    pair,
    params,
    round_sig,
    structure,
)
from rf_gym.designers.programmatic.tuning import tune_parameters

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node, SearchTree
    from rf_gym.training import FeedbackOptions

TREND_EPS = 1e-3
"""Smallest scaled-score change along a path that counts as a trend."""


def _with_terms(nodes: Sequence[Node], task: TaskSpec) -> list[tuple[Node, list[Term]]]:
    out = []
    for node in nodes:
        terms = node_terms(node, task)
        if terms:
            out.append((node, terms))
    return out


# ------------------------------------------------------------------------- crossover
def _blend(a: Term, b: Term) -> Term:
    """``a`` with each number averaged with ``b``'s (same structure), else ``b``."""
    if structure(a) != structure(b):
        return b.copy()
    out = a.copy()
    for key in params(a):
        out.set_param(key, round_sig((a.param(key) + b.param(key)) / 2))
    return out


def _trim(result: list[tuple[Term, int]], max_terms: int, credits: dict[int, float]) -> None:
    """Drops the terms that helped least (then the lowest-weight ones) past ``max_terms``,
    keeping every parent represented."""
    while len(result) > max_terms:
        count = Counter(origin for _, origin in result)
        removable = [i for i in range(1, len(result)) if count[result[i][1]] > 1] or list(
            range(1, len(result))
        )
        del result[min(removable, key=lambda i: (credits.get(id(result[i][0]), 0.0),
                                                  result[i][0].weight, i))]


def _signals(node: Node, terms: list[Term], shown: FeedbackOptions | None
             ) -> list[tuple[Term, Signal | None]]:
    signals = signals_of(node, terms, shown)
    return [(t, signals.get(i)) for i, t in enumerate(terms)]


def crossover(
    parents: Sequence[Node], task: TaskSpec, rng: np.random.Generator, max_terms: int,
    shown: FeedbackOptions | None = None,
) -> tuple[list[Term] | None, Notes]:
    """Keeps the main parent's terms and brings in 1-2 terms from each partner.

    A partner's term on a (variable, kind) pair the main parent already has is blended with
    it (numbers averaged); a better-scoring partner contributes two terms, others one. The
    partner gives the terms whose curves tracked its score best where its feedback shows
    them (``shown``; None: it is not read), and the main parent's terms that tracked its
    score worst are the first to go when there are too many.
    """
    pool = _with_terms(parents, task)
    if not pool:
        return None, []
    notes = []
    main, main_terms = pool[0]
    if main is not parents[0]:
        notes.append(
            f"node {parents[0].id} has no terms to combine, so node {main.id} "
            "served as the main parent"
        )
    if len(pool) == 1:
        terms, tuned = tune_parameters(main_terms, rng)
        notes += [f"no partner has terms to take, so I {note}" for note in tuned]
        return terms, notes
    credits = {id(t): credit(s) for node, terms in pool
               for t, s in _signals(node, terms, shown)}
    result = [(t, main.id) for t in main_terms]
    blended: list[Term] = []  # held, not their ids: a freed term's id can be reused
    for partner, terms in pool[1:]:
        _take_from(partner, terms, main, result, blended, rng, credits)
    _trim(result, max_terms, credits)
    for node, _ in pool:
        names = [
            component_name(t) + (" (blended with the main parent's)" if _among(t, blended) else "")
            for t, origin in result
            if origin == node.id
        ]
        if names:
            verb = "kept" if node is main else "took"
            notes.append(f"{verb} {', '.join(names)} from node {node.id}")
    return [t for t, _ in result], notes


def _take_from(
    partner: Node,
    terms: list[Term],
    main: Node,
    result: list[tuple[Term, int]],
    blended: list[Term],
    rng: np.random.Generator,
    credits: dict[int, float],
) -> None:
    have = [pair(t) for t, _ in result]
    fresh = [t for t in terms if pair(t) not in have] or terms
    k = min(len(fresh), 2 if partner.scaled_score > main.scaled_score else 1)
    ties = rng.random(len(fresh))
    best = sorted(range(len(fresh)), key=lambda i: (-credits.get(id(fresh[i]), 0.0), ties[i]))
    for i in sorted(best[:k]):
        term = fresh[int(i)]
        if pair(term) in have:
            j = have.index(pair(term))
            result[j] = (_blend(result[j][0], term), partner.id)
            blended.append(result[j][0])
        else:
            taken = term.copy()
            credits[id(taken)] = credits.get(id(term), 0.0)
            result.append((taken, partner.id))


def _among(term: Term, terms: list[Term]) -> bool:
    return any(term is t for t in terms)


# -------------------------------------------------------------------- path reasoning
def _find(terms: list[Term], like: Term) -> int | None:
    key = structure(like)
    return next((i for i, t in enumerate(terms) if structure(t) == key), None)


def _changed_params(older: list[Term], newer: list[Term]) -> list[tuple[Term, str, float, float]]:
    out = []
    for term in newer:
        j = _find(older, term)
        if j is None:
            continue
        for key in params(term):
            before = older[j].param(key)  # None if the older term lacks it
            if before is not None and before != term.param(key):
                out.append((term, key, float(before), float(term.param(key))))
    return out


def _continue(value: float, key: str, old: float, new: float, spread: float) -> float:
    """``value`` moved on as ``old -> new`` moved it (by their ratio, or their difference),
    by an amount drawn around that step's (``spread``, never turning it back)."""
    if key in POSITIVE_PARAMS and old > 0 and new > 0:
        return round_sig(value * spread_factor(float(np.clip(new / old, 0.5, 2.0)), spread))
    return round_sig(value + (new - old) * spread)


def _fix_band(term: Term) -> None:
    for t in (term, term.gate):
        if t and t.kind == "band" and t.lo is not None and t.hi is not None and t.lo >= t.hi:
            t.lo, t.hi = t.hi, t.lo + 0.05 * max(abs(t.lo), 1.0)


class _PathEdit:
    """Applies the lessons of one path step (``older`` -> ``newer``) to ``current``; a change
    that helped is pushed on by an amount drawn around the step's own, so two path reasonings
    over one path write two rewards, as two samples of a model would."""

    def __init__(self, current: list[Term], max_terms: int, rng: np.random.Generator) -> None:
        self.current = current
        self.rng = rng
        self.max_terms = max_terms
        self.done: set[tuple[Structure, str]] = set()
        self.notes: Notes = []

    def params(self, older: list[Term], newer: list[Term], improved: bool, nid: int) -> None:
        for term, key, old, new in _changed_params(older, newer):
            i = _find(self.current, term)
            tag = (structure(term), key)
            if i is None or tag in self.done or key not in LOCATION_PARAMS + POSITIVE_PARAMS:
                continue
            self.done.add(tag)
            cur, name = self.current[i], component_name(self.current[i])
            cur.set_param(key, _continue(cur.param(key), key, old, new, drawn_spread(self.rng))
                          if improved else old)
            _fix_band(cur)
            verb = "pushed further" if improved else "reverted"
            why = "raised" if improved else "lowered"
            self.notes.append(
                f"{verb} the {key} of {name} ({old:g} -> {new:g} at node "
                f"{nid} {why} the score; now {cur.param(key):g})"
            )

    def structure(self, older: list[Term], newer: list[Term], improved: bool, nid: int) -> None:
        added = [t for t in newer if _find(older, t) is None]
        removed = [t for t in older if _find(newer, t) is None]
        if improved:
            return
        for term in added:
            i = _find(self.current, term)
            if (
                i is not None
                and len(self.current) > 1
                and (structure(term), "add") not in self.done
            ):
                self.done.add((structure(term), "add"))
                del self.current[i]
                self.notes.append(
                    f"removed {component_name(term)}: adding it at node {nid} lowered the score"
                )
        for term in removed:
            if _find(self.current, term) is None and len(self.current) < self.max_terms:
                self.current.append(term.copy())
                self.notes.append(
                    f"restored {component_name(term)}: removing it at node {nid} lowered the score"
                )


def _trend(path: list[tuple[Node, list[Term]]]) -> str:
    steps = " -> ".join(f"#{n.id} {n.scaled_score:.3f}" for n, _ in reversed(path))
    return f"the scaled score along the path went {steps}"


def path_reasoning(
    parents: Sequence[Node], task: TaskSpec, rng: np.random.Generator, max_terms: int
) -> tuple[list[Term] | None, Notes]:
    """Continues the changes that raised the score along the path and reverts those that hurt.

    ``parents`` is the node and its ancestors, nearest first. Steps are read nearest first,
    so where two steps touched the same number the most recent lesson wins.
    """
    path = [(n, t) for n, t in _with_terms(parents, task) if n.ok]
    if len(path) < 2 or path[0][0] is not parents[0]:
        return None, []
    edit = _PathEdit([t.copy() for t in path[0][1]], max_terms, rng)
    for (newer, new_terms), (older, old_terms) in zip(path, path[1:], strict=False):
        delta = newer.scaled_score - older.scaled_score
        if abs(delta) < TREND_EPS:
            continue
        edit.params(old_terms, new_terms, delta > 0, newer.id)
        edit.structure(old_terms, new_terms, delta > 0, newer.id)
    if not edit.notes:
        return None, [_trend(path) + ", with no change to continue or revert"]
    return edit.current, [_trend(path)] + edit.notes


# ----------------------------------------------------------------- different thought
def different_thought(
    parents: Sequence[Node],
    task: TaskSpec,
    rng: np.random.Generator,
    max_terms: int,
    tree: SearchTree | None = None,
) -> tuple[list[Term], Notes]:
    """A fresh candidate built away from the given nodes' (variable, kind) pairs.

    Pairs the nodes use are avoided where the task leaves any other choice; variables used
    in their subtrees are drawn less often, the more they are used.
    """
    pool = _with_terms(parents, task)
    avoid: list[Pair] = sorted({pair(t) for _, terms in pool for t in terms}, key=str)
    usage: Counter[str] = Counter()
    for node in parents:
        for other in _subtree(tree, node):
            usage.update(t.var or sp.ACTION for t in node_terms(other, task) or [])
    downweight = {var: 1.0 / (1.0 + n) for var, n in usage.items()}
    terms = sp.fresh_terms(task, rng, max_terms, min_terms=2, avoid=avoid, downweight=downweight)
    ids = ", ".join(str(n.id) for n in parents) or "none"
    used = ", ".join(f"{k} of {v or 'the action'}" for v, k in avoid[:6])
    notes = [
        f"moved away from what node(s) {ids} tried ({used})"
        if used
        else f"node(s) {ids} have no terms to move away from, so this is a fresh design"
    ]
    return terms, notes


def _subtree(tree: SearchTree | None, node: Node) -> list[Node]:
    if tree is None or not 0 <= node.id < len(tree.nodes):
        return [node]
    return tree.subtree(node.id)

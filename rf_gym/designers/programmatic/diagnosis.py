"""What went wrong in a node's training, and the change that addresses it.

General rules of reward engineering applied to the feedback's data (the
:class:`~.feedback_reading.Signal` of each term and the task score's curve), the way a
designer reading the feedback reasons about it. Nothing here knows a task: the rules read
the terms' roles (from the variable table, :mod:`.variables`), their curves and the score.

Findings, most serious first:

- ``penalties_dominate``: the penalty terms together outweigh the rest while the goal is
  far from reached, so the policy learns to stand still; they are scaled down.
- ``goal_stalled``: a goal term stays low and does not rise: its signal is too sparse (a
  ``near`` or ``band`` term is widened) or too weak against the others (its weight grows).
- ``met_goal_dominates``: a goal the policy already meets outweighs the goals it has not
  met while one of those stalls: it pays for staying where the policy is, as an alive bonus
  does, and the policy stops there (a height held while the speed never rises); the met
  goal is scaled down until the unmet ones weigh as much.
- ``goal_outweighed``: while a goal is not yet met, the goal terms make up a small share of
  the reward: the shaping decides what is learned; the unmet goals' weights grow.
- ``opposes_goal``: a penalty grows as the task score improves and is a large share of the
  reward while the goal is not reached: it taxes what the task needs; its weight is cut to
  about half.
- ``exploited``: a shaping term keeps rising while the task score falls: the policy earns
  it without doing the task; its weight is cut to about half (a mechanism change removes
  it).
- ``plateaued``: the score stopped rising early while the goal terms are mostly met: the
  reward no longer tells good from better, so the goal is sharpened (narrower temperature
  or margin, or more weight).

Each fix's factor is drawn (seeded) around its rule's, :data:`FIX_SPREAD`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic.feedback_reading import Notes, Signal, near_zero_score
from rf_gym.designers.programmatic.terms import Term, round_sig

if TYPE_CHECKING:
    from rf_gym.search.tree import Node

PENALTY_SHARE = 0.5
"""Penalties together above this share of the reward's magnitude dominate it."""
PENALTY_TARGET = 0.25
"""The penalties' share a scaled-down reward aims at."""
GOAL_SHARE, GOAL_TARGET = 0.4, 0.6
"""Unmet goals below the first share of the reward are outweighed; their weights grow
toward the second share."""
OPPOSING_ALIGNMENT, OPPOSING_SHARE = -0.5, 0.2
"""A penalty of at least this share that grows as the score rises, correlating below this,
fights the goal."""
STALLED_PROGRESS, STALLED_RISE = 0.5, 0.1
"""A goal term below this progress that rose less than this over training has stalled."""
EXPLOITED_ALIGNMENT, EXPLOITED_RISE = -0.3, 0.1
"""A term rising by this much while correlating with the score below this is exploited."""
ALIGNED = 0.5
"""A term correlating with the score above this is working: refinements leave it be."""
PLATEAU_AT, PLATEAU_NEAR = 0.6, 0.97
"""The score plateaued: it came within this factor of its best before this fraction of
training, and ended there."""
MET_PROGRESS = 0.6
"""Goal terms at or above this progress are mostly met."""
WIDEN, SHARPEN, STRENGTHEN = 2.5, 0.6, 2.0
"""Factors for a stalled goal's temperature or margin, a plateaued goal's, and a weight."""
FIX_SPREAD = 0.2
"""The log-normal spread of a fix's factor, and of path reasoning's push (seeded): two
refinements of one node that read the same failure, or the same path, change it by different
amounts, as two samples of a model would, instead of writing the same reward twice. A fix
never flips direction (a scaling down stays one)."""


ORDER = ("penalties_dominate", "goal_stalled", "met_goal_dominates", "goal_outweighed",
         "opposes_goal", "exploited", "plateaued")
"""The findings, most serious first: a term is changed for the first that concerns it."""


@dataclasses.dataclass(frozen=True)
class Finding:
    """One thing the feedback shows went wrong.

    Attributes:
        kind: One of the findings of the module's docstring.
        terms: Indices of the terms it concerns.
        why: What the feedback showed, in prose (for the design thought).
        factor: The factor that brings the penalties' share to :data:`PENALTY_TARGET`, the
            goals' to :data:`GOAL_TARGET`, or a met goal's to the unmet goals'.
    """

    kind: str
    terms: tuple[int, ...]
    why: str
    factor: float = 1.0


def is_penalty(term: Term) -> bool:
    return term.role == "penalty" or term.kind == "action"


def is_goal(term: Term) -> bool:
    return term.role == "goal"


def goal_unmet(terms: list[Term], signals: Mapping[int, Signal], node: Node) -> bool:
    """The feedback shows a goal term short of mostly met, or a score near zero."""
    return near_zero_score(node) or any(
        is_goal(t) and i in signals and (signals[i].progress or 0.0) < MET_PROGRESS
        for i, t in enumerate(terms))


def credit(signal: Signal | None) -> float:
    """How much a term helped, as far as the feedback tells: its correlation with the score
    where shown, else 0 (unknown)."""
    if signal is None or signal.alignment is None:
        return 0.0
    return signal.alignment


def diagnose(terms: list[Term], signals: Mapping[int, Signal], node: Node) -> list[Finding]:
    """The findings the feedback of ``node`` (the training of ``terms``) supports."""
    found = []
    goals = [i for i, t in enumerate(terms) if is_goal(t) and i in signals]
    penalties = [i for i, t in enumerate(terms) if is_penalty(t) and i in signals]
    unmet = [i for i in goals if (signals[i].progress or 0.0) < MET_PROGRESS]
    shares = {i: s.share for i, s in signals.items()}
    penalty_share = sum(shares[i] for i in penalties)
    if penalties and penalty_share > PENALTY_SHARE and (unmet or near_zero_score(node)):
        rest = max(1.0 - penalty_share, 1e-3)
        factor = PENALTY_TARGET / (1 - PENALTY_TARGET) * rest / penalty_share
        found.append(Finding("penalties_dominate", tuple(penalties),
                             f"the penalties made up {penalty_share:.0%} of the reward while "
                             "the goal was not reached", float(np.clip(factor, 0.1, 0.7))))
    goal_share = sum(shares[i] for i in goals)
    if unmet and goal_share < GOAL_SHARE:
        rest = max(1.0 - goal_share, 1e-3)
        factor = GOAL_TARGET / (1 - GOAL_TARGET) * rest / max(goal_share, 1e-3)
        found.append(Finding("goal_outweighed", tuple(unmet),
                             f"the goal made up only {goal_share:.0%} of the reward and was "
                             "not reached", float(np.clip(factor, 1.5, 4.0))))
    stalled = tuple(i for i in goals if signals[i].progress is not None
                    and signals[i].progress < STALLED_PROGRESS
                    and (signals[i].rise is None or signals[i].rise < STALLED_RISE))
    if stalled:
        names = ", ".join(f"'{signals[i].name}'" for i in stalled)
        found.append(Finding("goal_stalled", stalled,
                             f"the goal {names} stayed low and did not rise"))
    met = [i for i in goals if (signals[i].progress or 0.0) >= MET_PROGRESS]
    met_share, unmet_share = sum(shares[i] for i in met), sum(shares[i] for i in unmet)
    if met and stalled and met_share > unmet_share:
        names = ", ".join(f"'{signals[i].name}'" for i in met)
        found.append(Finding("met_goal_dominates", tuple(met),
                             f"{names}, already met, made up {met_share:.0%} of the reward "
                             f"against {unmet_share:.0%} for the goals not reached: it paid "
                             "for staying put",
                             float(np.clip(unmet_share / max(met_share, 1e-3), 0.1, 0.7))))
    opposing = tuple(i for i, s in signals.items() if is_penalty(terms[i])
                     and s.alignment is not None and s.alignment < OPPOSING_ALIGNMENT
                     and s.rise is not None and s.rise < -EXPLOITED_RISE
                     and s.share > OPPOSING_SHARE and (unmet or near_zero_score(node)))
    if opposing:
        names = ", ".join(f"'{signals[i].name}'" for i in opposing)
        found.append(Finding("opposes_goal", opposing,
                             f"{names} grew as the task score rose: it taxes what the "
                             "task needs"))
    exploited = tuple(i for i, s in signals.items() if terms[i].role == "shaping"
                      and s.alignment is not None and s.alignment < EXPLOITED_ALIGNMENT
                      and s.rise is not None and s.rise > EXPLOITED_RISE)
    if exploited:
        names = ", ".join(f"'{signals[i].name}'" for i in exploited)
        found.append(Finding("exploited", exploited,
                             f"{names} kept rising while the task score fell"))
    if met and not unmet and plateaued(node, signals):
        names = ", ".join(f"'{signals[i].name}'" for i in met)
        found.append(Finding("plateaued", tuple(met),
                             f"the score stopped rising early while {names} was mostly met"))
    return sorted(found, key=lambda f: ORDER.index(f.kind))


def plateaued(node: Node, signals: Mapping[int, Signal]) -> bool:
    """The score's shown curve peaked early and stayed there (needs four points or more)."""
    from rf_gym.training.feedback_view import feedback_view

    if not any(s.alignment is not None or s.rise is not None for s in signals.values()):
        return False  # the points are hidden: no curve to read
    score = feedback_view({"score": (node.curves or {}).get("score", [])}, 0.0).score
    values = [v for _, v in score or ()]
    if len(values) < 4 or max(values) <= 0:
        return False
    near = next(i for i, v in enumerate(values) if v >= PLATEAU_NEAR * max(values))
    return near < PLATEAU_AT * (len(values) - 1) and values[-1] >= PLATEAU_NEAR * max(values)


def address(terms: list[Term], findings: list[Finding], signals: Mapping[int, Signal],
            rng: np.random.Generator, skip: set[int] = frozenset()) -> tuple[Notes, set[int]]:
    """Changes ``terms`` (in place) as each finding calls for, each term at most once and
    none in ``skip``, each fix's factor drawn around its rule's (:data:`FIX_SPREAD`).
    Returns notes and the indices it changed."""
    notes, touched = [], set()
    for finding in findings:
        changed = [i for i in finding.terms if i not in touched and i not in skip]
        if not changed:
            continue
        what = [_FIXES[finding.kind](terms, i, finding, drawn_spread(rng)) for i in changed]
        touched.update(changed)
        notes.append(f"{finding.why}, so I {'; '.join(what)}")
    return notes, touched


def drawn_spread(rng: np.random.Generator) -> float:
    """One draw of a refinement's spread around its rule's factor (:data:`FIX_SPREAD`)."""
    return float(np.exp(rng.normal(0.0, FIX_SPREAD)))


def spread_factor(factor: float, spread: float) -> float:
    """``factor`` times ``spread``, on the same side of 1."""
    return min(factor * spread, 0.95) if factor < 1 else max(factor * spread, 1.05)


def _scale(terms: list[Term], i: int, finding: Finding, spread: float) -> str:
    """Scales the term's weight by the finding's factor (below 1 for penalties, above 1
    for goals)."""
    terms[i].weight = round_sig(terms[i].weight * spread_factor(finding.factor, spread))
    if finding.factor < 1:
        return f"scaled '{_name(terms, i)}' down to {terms[i].weight:g}"
    return f"raised the weight of '{_name(terms, i)}' to {terms[i].weight:g}"


def _loosen_goal(terms: list[Term], i: int, finding: Finding, spread: float) -> str:
    return _reshape(terms, i, spread_factor(WIDEN, spread), spread_factor(STRENGTHEN, spread),
                    "widened")


def _damp(terms: list[Term], i: int, finding: Finding, spread: float) -> str:
    terms[i].weight = round_sig(terms[i].weight * spread_factor(0.5, spread))
    return f"cut the weight of '{_name(terms, i)}' to {terms[i].weight:g}"


def _sharpen(terms: list[Term], i: int, finding: Finding, spread: float) -> str:
    return _reshape(terms, i, spread_factor(SHARPEN, spread), spread_factor(1 / SHARPEN, spread),
                    "narrowed")


def _reshape(terms: list[Term], i: int, width: float, weight: float, verb: str) -> str:
    """Scales a ``near`` or ``band`` term's temperature or margin by ``width``, any other
    term's weight by ``weight``; says what it did."""
    term = terms[i]
    if term.kind in ("near", "band"):
        key = "temperature" if term.kind == "near" else "margin"
        term.set_param(key, round_sig(term.param(key) * width))
        return f"{verb} the {key} of '{_name(terms, i)}' to {term.param(key):g}"
    term.weight = round_sig(term.weight * weight)
    return f"raised the weight of '{_name(terms, i)}' to {term.weight:g}"


def _name(terms: list[Term], i: int) -> str:
    from rf_gym.designers.programmatic.prose import component_names

    return component_names(terms)[i]


_FIXES = {"penalties_dominate": _scale, "goal_stalled": _loosen_goal,
          "met_goal_dominates": _scale, "goal_outweighed": _scale, "opposes_goal": _damp,
          "exploited": _damp, "plateaued": _sharpen}

"""Reading a node: its terms, and what its feedback shows about each of them.

The designer reads a node's feedback as data, the :class:`~rf_gym.training.feedback_view.
FeedbackView` the feedback text is written from, so it knows only what an LLM reading the
text would (the ablation switches of :class:`~rf_gym.training.FeedbackOptions` hide the same
parts from both): a component's values at points of training and/or its max, mean and min,
the components the tips call flat or dominant, and the task score's curve. Where the tips
are shown they decide; where only numbers are, the designer applies the tips' own thresholds
(those of :mod:`rf_gym.training.feedback`) to them; where neither is, it has no signal.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic.prose import component_names
from rf_gym.designers.programmatic.terms import Term, load_terms, round_sig

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node
    from rf_gym.training import FeedbackOptions

Notes = list[str]
DOMINANT_FACTOR = 0.5
"""A dominant component's weight is multiplied by this."""
WIDEN, NARROW = 2.5, 0.4
"""Factors for a flat component's temperature, margin or scale."""


def node_terms(node: Node | None, task: TaskSpec) -> list[Term] | None:
    """The node's terms (new objects) if it has any that fit the task, else None."""
    stored = (node.designer_data or {}).get("terms") if node is not None else None
    if stored is None:
        return None
    hit = _READ.get(id(node))
    if hit is None or hit[0] is not node or hit[1] is not stored or hit[2] is not task:
        if len(_READ) >= _READ_MAX:
            _READ.clear()
        hit = _READ[id(node)] = (node, stored, task, tuple(load_terms(stored, task)))
    return [term.copy() for term in hit[3]] or None


_READ: dict[int, tuple[Node, object, TaskSpec, tuple[Term, ...]]] = {}
"""The terms read from each node (a node's stored terms are not edited once it is made),
so reading a large tree again costs a copy, not a parse."""
_READ_MAX = 16_384


@dataclasses.dataclass(frozen=True)
class Signal:
    """What a term's training curve says (as the feedback view shows it).

    Attributes:
        name: The component's name.
        flat: The component barely moved during training.
        dominant: It made up most of the total reward magnitude.
        share: Its share of the total reward magnitude.
        level: Its mean per-step value divided by the term's weight.
        progress: Where its last shown value sits in the range the term can take, from 0
            (its worst) to 1 (its best); None where the range is open (a linear term) or the
            points are hidden.
        rise: How far it moved, last third of training against the first, in the units
            of ``progress`` (an open range: of its largest magnitude); None: points hidden.
        alignment: Spearman correlation of the component with the task score over training
            (None: fewer than three shared points, or either curve constant).
    """

    name: str
    flat: bool
    dominant: bool
    share: float
    level: float
    progress: float | None = None
    rise: float | None = None
    alignment: float | None = None


MIN_ALIGNED_POINTS = 3
"""Fewest (component, score) pairs a correlation is read from."""


def read_feedback(node: Node, terms: list[Term],
                  options: FeedbackOptions | None = None) -> dict[int, Signal]:
    """Per-term signals from what ``node``'s feedback shows under ``options`` (the feedback
    of ``terms``' own training), read from the node's curves as data."""
    from rf_gym.training import feedback as fb
    from rf_gym.training.feedback_view import feedback_view

    view = feedback_view(node.curves or {}, node.scaled_score, options)
    names = component_names(terms)
    shown = {i: view.components[name] for i, name in enumerate(names)
             if name in view.components}
    means = {i: abs(m) for i, c in shown.items() if (m := _mean(c)) is not None}
    total = sum(means.values()) or 1.0
    signals = {}
    for i, c in shown.items():
        if view.has_tips:
            flat, dominant = bool(c.flat), bool(c.dominant)
            share = c.share if c.share is not None else means.get(i, 0.0) / total
        else:
            flat = _looks_flat(c)
            share = means.get(i, 0.0) / total
            dominant = len(means) > 1 and i in means and share > fb.DOMINANT_SHARE
        if i not in means and not view.has_tips:
            continue
        weight = max(abs(terms[i].weight), 1e-8)
        level = means[i] / weight if i in means else 0.5
        progress, rise = _progress(terms[i], c.points, weight)
        signals[i] = Signal(names[i], flat, dominant, share, level, progress, rise,
                            _alignment(c.points, view.score))
    return signals


def signals_of(node: Node, terms: list[Term], shown: FeedbackOptions | None
               ) -> dict[int, Signal]:
    """:func:`read_feedback` under ``shown``; nothing when ``shown`` is None (the designer
    reads no feedback)."""
    return read_feedback(node, terms, shown) if shown is not None else {}


def _mean(c) -> float | None:
    if c.mean is not None and math.isfinite(c.mean):
        return c.mean
    if c.points and all(math.isfinite(v) for _, v in c.points):
        return float(np.mean([v for _, v in c.points]))
    return None


def _looks_flat(c) -> bool:
    """The feedback's flatness rule, on the points if shown, else on max and min."""
    from rf_gym.training import feedback as fb

    if c.points is not None:
        return fb.is_flat([v for _, v in c.points])
    if c.max is None or c.min is None:
        return False
    scale = max(abs(c.max), abs(c.min), 1e-8)
    return (c.max - c.min) / scale < fb.FLAT_RELATIVE_RANGE


def unit_value(term: Term, value: float, weight: float) -> float | None:
    """A component's per-step ``value`` placed in the term's own range: 0 its worst, 1 its
    best; None where that range is open (linear terms, the action penalty)."""
    x = value / weight
    if term.kind in ("near", "band"):
        return float(np.clip(x, 0.0, 1.0))
    if term.transform == "tanh" and term.kind == "maximize":
        return float(np.clip((x + 1.0) / 2.0, 0.0, 1.0))
    if term.transform == "tanh" and term.kind == "minimize":
        return float(np.clip(1.0 + x, 0.0, 1.0))
    return None


def _progress(term: Term, points, weight: float) -> tuple[float | None, float | None]:
    if not points or not all(math.isfinite(v) for _, v in points):
        return None, None
    units = [unit_value(term, v, weight) for _, v in points]
    progress = units[-1]
    if progress is None:  # an open range: the rise is relative to the largest magnitude
        units = [v / max(max(abs(u) for _, u in points), 1e-8) for _, v in points]
    third = max(1, len(units) // 3)
    return progress, float(np.mean(units[-third:]) - np.mean(units[:third]))


def _alignment(points, score) -> float | None:
    """Spearman correlation of a component with the score, at the score's frames (the
    component's nearest shown point at or before each)."""
    if not points or not score:
        return None
    frames = np.array([f for f, _ in points])
    values = np.array([v for _, v in points])
    pairs = [(values[max(0, int(np.searchsorted(frames, f, side="right")) - 1)], s)
             for f, s in score if math.isfinite(s)]
    if len(pairs) < MIN_ALIGNED_POINTS:
        return None
    a, b = np.array(pairs).T
    if np.ptp(a) == 0 or np.ptp(b) == 0 or not np.isfinite(a).all():
        return None
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


def near_zero_score(node: Node) -> bool:
    """True when ``node`` trained but its policy did not learn the task (the tips' rule, on
    the final scaled score every feedback shows)."""
    from rf_gym.training.feedback import NEAR_ZERO_SCORE

    return bool(node.ok and math.isfinite(node.score) and node.scaled_score < NEAR_ZERO_SCORE)


def rescale_flat(term: Term, level: float) -> str:
    """Changes a flat term's temperature, margin or scale (or weight); returns what."""
    kind = term.kind
    if kind in ("near", "band"):
        key = "temperature" if kind == "near" else "margin"
        factor = WIDEN if level < 0.5 else NARROW
    elif term.transform == "tanh":
        key, factor = "scale", WIDEN if level > 0.8 else NARROW
    else:
        key, factor = "weight", 2.0
    term.set_param(key, round_sig(term.param(key) * factor))
    verb = "raised" if factor > 1 else "lowered"
    return f"{verb} its {key} to {term.param(key):g}"


def apply_feedback(
    terms: list[Term], signals: Mapping[int, Signal], rng: np.random.Generator, allow_drop: bool
) -> tuple[list[Term], Notes, set[int]]:
    """Scales down dominant terms and drops (if allowed) or rescales flat ones.

    Returns:
        The new terms, notes, and the indices (into the new list) of terms it changed.
    """
    flat = [i for i in sorted(signals) if signals[i].flat]
    drops = {i for i in flat if allow_drop and rng.random() < 0.5}
    if len(drops) >= len(terms):
        drops.discard(min(drops))
    out, notes, touched = [], [], set()
    for i, term in enumerate(terms):
        sig = signals.get(i)
        if sig is None or not (sig.flat or sig.dominant):
            out.append(term)
            continue
        if i in drops:
            notes.append(f"'{sig.name}' stayed flat during training, so it was dropped")
            continue
        term = term.copy()
        if sig.dominant:
            term.weight = round_sig(term.weight * DOMINANT_FACTOR)
            notes.append(
                f"'{sig.name}' made up {sig.share:.0%} of the reward and dominated "
                f"it, so its weight was halved to {term.weight:g}"
            )
        if sig.flat:
            notes.append(
                f"'{sig.name}' stayed flat during training, so I {rescale_flat(term, sig.level)}"
            )
        touched.add(len(out))
        out.append(term)
    return out, notes, touched

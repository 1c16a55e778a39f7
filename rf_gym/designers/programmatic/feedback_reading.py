"""Reading a node: its terms, and what its feedback text says about each of them.

The designer reads the node's feedback as an LLM would, so it knows only what the feedback
shows (the ablation switches of :class:`~rf_gym.training.FeedbackOptions` change what it
sees): a component's values at points of training and/or its max, mean and min, and the
components the tips call flat or dominant. Where the tips are shown they decide; where only
numbers are, the designer applies the tips' own thresholds (those of
:mod:`rf_gym.training.feedback`) to them; where neither is, it has no signal.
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
    """What a term's training curve says.

    Attributes:
        name: The component's name.
        flat: The component barely moved during training.
        dominant: It made up most of the total reward magnitude.
        share: Its share of the total reward magnitude.
        level: Its mean per-step value divided by the term's weight.
    """

    name: str
    flat: bool
    dominant: bool
    share: float
    level: float


def read_feedback(node: Node, terms: list[Term]) -> dict[int, Signal]:
    """Per-term signals from ``node.feedback`` (the feedback of ``terms``' own training)."""
    from rf_gym.training import feedback as fb

    report = fb.read_feedback_text(node.feedback or "")
    names = component_names(terms)
    shown = {i: report.components[name] for i, name in enumerate(names)
             if name in report.components}
    means = {i: abs(m) for i, c in shown.items() if (m := _mean(c)) is not None}
    total = sum(means.values()) or 1.0
    signals = {}
    for i, c in shown.items():
        if report.has_tips:
            flat, dominant = names[i] in report.flat, names[i] in report.dominant
            share = report.dominant.get(names[i], means.get(i, 0.0) / total)
        else:
            flat = _looks_flat(c)
            share = means.get(i, 0.0) / total
            dominant = len(means) > 1 and i in means and share > fb.DOMINANT_SHARE
        if i not in means and not report.has_tips:
            continue
        level = means[i] / max(abs(terms[i].weight), 1e-8) if i in means else 0.5
        signals[i] = Signal(names[i], flat, dominant, share, level)
    return signals


def _mean(c) -> float | None:
    if c.mean is not None and math.isfinite(c.mean):
        return c.mean
    if c.points and all(math.isfinite(x) for x in c.points):
        return float(np.mean(c.points))
    return None


def _looks_flat(c) -> bool:
    """The feedback's flatness rule, on the points if shown, else on max and min."""
    from rf_gym.training import feedback as fb

    if c.points is not None:
        return fb.is_flat(list(c.points))
    if c.max is None or c.min is None:
        return False
    scale = max(abs(c.max), abs(c.min), 1e-8)
    return (c.max - c.min) / scale < fb.FLAT_RELATIVE_RANGE


def near_zero_score(node: Node) -> bool:
    """True when ``node`` trained but its policy did not learn the task (feedback's rule)."""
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

"""Reading a node: its terms, and what its training curves say about each of them.

The curves are the ``component/<name>`` entries of ``Node.curves``; the thresholds for "flat"
and "dominant" are those of :mod:`rf_gym.training.feedback`, so the designer reacts to exactly
the components that the feedback text flags.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic.prose import component_names
from rf_gym.designers.programmatic.terms import Term, load_terms, round_sig

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.tree import Node

Notes = list[str]
DOMINANT_FACTOR = 0.5
"""A dominant component's weight is multiplied by this."""
WIDEN, NARROW = 2.5, 0.4
"""Factors for a flat component's temperature, margin or scale."""


def node_terms(node: Node | None, task: TaskSpec) -> list[Term] | None:
    """The node's terms (new objects) if it has any that fit the task, else None."""
    stored = (node.designer_data or {}).get("terms") if node is not None else None
    return load_terms(stored, task) or None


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
    """Per-term signals from ``node.curves`` (the curves of ``terms``' own training).

    Uses the thresholds of :mod:`rf_gym.training.feedback`, so the designer reacts to exactly
    the components the feedback text calls flat or dominant.
    """
    from rf_gym.training import feedback as fb

    curves = node.curves or {}
    values = {
        i: [float(v) for _, v in curves.get(f"component/{name}", [])]
        for i, name in enumerate(component_names(terms))
    }
    values = {i: v for i, v in values.items() if v and all(math.isfinite(x) for x in v)}
    means = {i: abs(float(np.mean(v))) for i, v in values.items()}
    total = sum(means.values()) or 1.0
    names = component_names(terms)
    return {
        i: Signal(
            names[i],
            fb.is_flat(v),
            len(means) > 1 and means[i] / total > fb.DOMINANT_SHARE,
            means[i] / total,
            means[i] / max(abs(terms[i].weight), 1e-8),
        )
        for i, v in values.items()
    }


def near_zero_score(node: Node) -> bool:
    """True when ``node`` trained but its policy did not learn the task (feedback's rule)."""
    from rf_gym.training.feedback import NEAR_ZERO_SCORE

    return bool(node.ok and math.isfinite(node.score) and node.scaled_score < NEAR_ZERO_SCORE)


def _rescale_flat(term: Term, level: float) -> str:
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
        term = copy.deepcopy(term)
        if sig.dominant:
            term.weight = round_sig(term.weight * DOMINANT_FACTOR)
            notes.append(
                f"'{sig.name}' made up {sig.share:.0%} of the reward and dominated "
                f"it, so its weight was halved to {term.weight:g}"
            )
        if sig.flat:
            notes.append(
                f"'{sig.name}' stayed flat during training, so I {_rescale_flat(term, sig.level)}"
            )
        touched.add(len(out))
        out.append(term)
    return out, notes, touched

"""Parameter tuning of terms: seeded tweaks of their numbers, their structure kept.

Pure given the ``rng``: :func:`perturb_term` returns a tweaked copy, :func:`tune_parameters`
tweaks some of a list and says what changed.
"""

from __future__ import annotations

import math

import numpy as np

from rf_gym.designers.programmatic.feedback_reading import Notes
from rf_gym.designers.programmatic.prose import component_names
from rf_gym.designers.programmatic.terms import (
    LOCATION_PARAMS,
    POSITIVE_PARAMS,
    Term,
    params,
    round_sig,
)

PARAM_SIGMA = 0.3
"""Log-normal spread of a multiplicative tweak; location tweaks use a tenth of it."""


def perturb_term(term: Term, rng: np.random.Generator, sigma: float = PARAM_SIGMA) -> Term:
    """A copy of ``term`` (gate included) with every number tweaked, structure kept."""
    term = term.copy()
    for t in (term, term.gate):
        if not t:
            continue
        for key in params(t):
            value = t.param(key)
            if key in POSITIVE_PARAMS:
                t.set_param(key, round_sig(value * math.exp(rng.normal(0.0, sigma))))
            elif key in LOCATION_PARAMS:
                step = rng.normal(0.0, sigma / 3) * max(abs(value), 0.5)
                t.set_param(key, round_sig(value + step))
        if t.kind == "band" and t.lo is not None and t.hi is not None and t.lo >= t.hi:
            t.lo, t.hi = min(t.lo, t.hi), max(t.lo, t.hi) + 0.1
            t.hi = round_sig(t.hi)
    return term


def tune_parameters(
    terms: list[Term], rng: np.random.Generator, skip: set[int] = frozenset()
) -> tuple[list[Term], Notes]:
    """Tweaks the numbers of a random subset of terms (at least one) not in ``skip``."""
    free = [i for i in range(len(terms)) if i not in skip]
    chosen = [i for i in free if rng.random() < 0.7] or ([int(rng.choice(free))] if free else [])
    out = [perturb_term(t, rng) if i in chosen else t for i, t in enumerate(terms)]
    for i in chosen:
        if out[i] == terms[i]:
            out[i].weight = round_sig(out[i].weight * 1.25)
    names = component_names(terms)
    notes = [f"retuned {names[i]} ({changes(terms[i], out[i])})" for i in chosen]
    return out, notes


def changes(old: Term, new: Term) -> str:
    """``"weight 1 -> 1.2, temperature 0.3 -> 0.25"`` for the numbers that changed."""
    parts = []
    for label, a, b in (("", old, new), ("gate ", old.gate, new.gate)):
        for key in params(a) if a and b else ():
            if a.param(key) != b.param(key):
                parts.append(f"{label}{key} {a.param(key):g} -> {b.param(key):g}")
    return ", ".join(parts)

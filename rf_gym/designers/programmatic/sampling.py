"""Drawing new terms and candidates from the variable readings, seeded.

Everything random in the programmatic designer's choice of *what* to reward happens here:
which (variable, kind) options to pick, how to reduce a vector, and the starting weights,
temperatures, scales, targets and margins (set from each variable's reading, so a spinner
that should turn at -15 rad/s gets temperatures of a few rad/s, an uprightness cosine gets
tenths).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic.terms import Pair, Term, round_sig
from rf_gym.designers.programmatic.variables import VariableReading, read_variables

if TYPE_CHECKING:
    from envs import TaskSpec

_WEIGHTS = {"goal": (0.5, 2.0), "shaping": (0.1, 0.6), "penalty": (0.005, 0.1)}
ACTION = "action"
"""Pseudo-variable name of the action penalty in option lists."""
Option = tuple[str, str, float]
"""A choice for a new term: ``(variable or ACTION, kind, weight)``."""


def _uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return round_sig(float(rng.uniform(lo, hi)))


def _reduce(term: Term, reading: VariableReading, rng: np.random.Generator) -> None:
    """Sets how ``term`` reduces the variable read (an element drawn for ``index``)."""
    term.reduce = str(rng.choice(reading.reduces))
    if term.reduce == "index":
        term.index = int(rng.integers(int(np.prod(reading.shape))))


def _band_bounds(p: VariableReading, rng: np.random.Generator) -> tuple[float | None, float | None]:
    if p.lo is not None or p.hi is not None:
        return p.lo, p.hi
    centre, half = p.target or 0.0, _uniform(rng, 0.05, 0.3) * p.scale
    return round_sig(centre - half), round_sig(centre + half)


def _near_target(p: VariableReading) -> float:
    """The stated target, else the middle of a two-sided band, else its one bound, else 0."""
    if p.target is not None:
        return float(p.target)
    if p.lo is not None and p.hi is not None:
        return round_sig((p.lo + p.hi) / 2)
    return float(next((b for b in (p.lo, p.hi) if b is not None), 0.0))


def shape_term(term: Term, p: VariableReading, rng: np.random.Generator) -> None:
    """Sets the fields of ``term``'s kind (transform, scale, target, temperature, bounds,
    margin) for the variable read, seeded."""
    s = p.scale
    if term.kind == "maximize":
        term.sign, term.transform = p.sign, str(rng.choice(["linear", "tanh"]))
        if term.transform == "tanh":
            term.scale = _uniform(rng, 0.5, 1.5) * (p.lo if p.lo and p.lo > 0 else s)
    elif term.kind == "minimize":
        term.transform = str(rng.choice(["linear", "tanh"], p=[0.6, 0.4]))
        if term.transform == "tanh":
            term.scale = _uniform(rng, 0.5, 2.0) * s
    elif term.kind == "near":
        term.target = _near_target(p)
        term.temperature = round_sig(_uniform(rng, 0.1, 0.5) * s)
    else:
        term.lo, term.hi = _band_bounds(p, rng)
        term.margin = round_sig(_uniform(rng, 0.2, 1.0) * s)


def make_term(
    p: VariableReading,
    kind: str,
    rng: np.random.Generator,
    role: str | None = None,
    weight: float | None = None,
) -> Term:
    """A new term of ``kind`` over the variable read, with seeded parameters."""
    role = role or p.role
    if weight is None:
        weight = _uniform(rng, *_WEIGHTS[role])
    term = Term(kind, p.name, role, weight)
    _reduce(term, p, rng)
    shape_term(term, p, rng)
    return term


def make_gate(p: VariableReading, rng: np.random.Generator) -> Term:
    """A ``near`` or ``band`` factor (no weight) over the variable read."""
    kind = "band" if p.kinds.get("band") and rng.random() < 0.5 else "near"
    gate = Term(kind, p.name)
    _reduce(gate, p, rng)
    shape_term(gate, p, rng)
    return gate


def action_term(rng: np.random.Generator, weight: float | None = None) -> Term:
    """The action penalty ``-weight * (action ** 2).sum(-1)``."""
    return Term(
        "action",
        role="penalty",
        weight=weight if weight is not None else _uniform(rng, 0.001, 0.05),
    )


def options(readings: Mapping[str, VariableReading], avoid: Collection[Pair] = ()) -> list[Option]:
    """``(variable, kind, weight)`` choices for new terms, the action penalty included.

    Pairs in ``avoid`` are left out (all are kept if that would leave none).
    """
    out = [
        (name, kind, p.priority * w) for name, p in readings.items() for kind, w in p.kinds.items()
    ]
    out.append((ACTION, "action", 0.8))
    kept = [o for o in out if (None if o[0] == ACTION else o[0], o[1]) not in avoid]
    return kept or out


def pick(choices: Sequence[Option], rng: np.random.Generator) -> tuple[str, str]:
    """One ``(variable, kind)`` drawn from ``choices`` with probability ∝ weight."""
    weights = np.array([c[2] for c in choices], dtype=float)
    i = int(rng.choice(len(choices), p=weights / weights.sum()))
    return choices[i][0], choices[i][1]


def build(
    readings: Mapping[str, VariableReading], var: str, kind: str, rng: np.random.Generator
) -> Term:
    """A new term for the chosen ``(variable, kind)`` option."""
    return action_term(rng) if var == ACTION else make_term(readings[var], kind, rng)


def fresh_terms(
    task: TaskSpec,
    rng: np.random.Generator,
    max_terms: int,
    min_terms: int = 1,
    avoid: Collection[Pair] = (),
    downweight: Mapping[str, float] | None = None,
) -> list[Term]:
    """A new candidate: one goal term, then other variables, sometimes a gate.

    Args:
        task: The task spec.
        rng: Source of all randomness.
        max_terms: Most terms to draw.
        min_terms: Fewest terms to draw.
        avoid: ``(variable, kind)`` pairs to stay away from where possible.
        downweight: Variable -> factor multiplying its options' weights.
    """
    readings = read_variables(task)
    choices = [(v, k, w * (downweight or {}).get(v, 1.0)) for v, k, w in options(readings, avoid)]
    n = int(rng.choice([1, 2, 3, 4], p=[0.15, 0.35, 0.3, 0.2]))
    n = max(min(n, max_terms), min(min_terms, max_terms))
    goals = [c for c in choices if c[0] != ACTION and readings[c[0]].role == "goal"]
    terms, used = [], set()
    for i in range(n):
        pool = [c for c in (goals if i == 0 and goals else choices) if c[0] not in used]
        if not pool:
            break
        var, kind = pick(pool, rng)
        terms.append(build(readings, var, kind, rng))
        used.add(var)
    if rng.random() < 0.3:
        add_gate(terms, readings, rng)
    return terms


def gate_candidates(term: Term, readings: Mapping[str, VariableReading]) -> list[VariableReading]:
    """Goal variables other than the term's own that suit a gate (strongly near/band)."""
    return [
        p
        for p in readings.values()
        if p.role == "goal"
        and p.name != term.var
        and (p.kinds.get("near", 0.0) >= 2.0 or p.kinds.get("band", 0.0) >= 3.0)
    ]


def add_gate(
    terms: list[Term], readings: Mapping[str, VariableReading], rng: np.random.Generator
) -> str | None:
    """Gates one ungated goal term by another goal variable; returns a note or None."""
    slots = [
        i
        for i, t in enumerate(terms)
        if t.kind in ("maximize", "near", "band") and not t.gate and gate_candidates(t, readings)
    ]
    if not slots:
        return None
    i = int(rng.choice(slots))
    cands = gate_candidates(terms[i], readings)
    gate_reading = cands[int(rng.integers(len(cands)))]
    terms[i].gate = make_gate(gate_reading, rng)
    return f"gated the {terms[i].var} term by {gate_reading.name}"

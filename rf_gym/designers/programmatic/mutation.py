"""Mutation on the term representation: parameter tuning and mechanism changes.

Every public function here is pure given its ``rng``: it takes terms (see
:mod:`.terms`), returns new ones and a list of short notes saying what it did, which the
designer turns into the design thought. The mechanism changes (``_swap_kind``,
``_add_term``, ...) edit the working copy in a :class:`_Ctx` in place.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.programmatic import sampling as sp
from rf_gym.designers.programmatic.diagnosis import (
    ALIGNED,
    address,
    credit,
    diagnose,
    goal_unmet,
)
from rf_gym.designers.programmatic.feedback_reading import (
    Notes,
    apply_feedback,
    near_zero_score,
    rescale_flat,
    signals_of,
)
from rf_gym.designers.programmatic.prose import component_names, describe_term
from rf_gym.designers.programmatic.terms import (
    Term,
    pair,
    round_sig,
    structure,
)
from rf_gym.designers.programmatic.tuning import changes, perturb_term, tune_parameters
from rf_gym.designers.programmatic.variables import VariableReading, read_variables

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node
    from rf_gym.training import FeedbackOptions

def mutate_parameters(
    terms: list[Term], parent: Node, rng: np.random.Generator,
    shown: FeedbackOptions | None = None,
) -> tuple[list[Term], Notes]:
    """Parameter mutation: same kinds, variables and gates; new weights, temperatures,
    targets, bounds and scales. Where the feedback shows a failure (:mod:`.diagnosis`, or a
    flat or dominant component) the numbers behind it change and nothing else does; where it
    shows none, one term is retuned: the one that tracked the score least (any one, when the
    feedback does not tell)."""
    signals = signals_of(parent, terms, shown)
    out = [t.copy() for t in terms]
    notes, touched = address(out, diagnose(terms, signals, parent), signals, rng)
    rest = {i: s for i, s in signals.items() if i not in touched}
    out, more, fixed = apply_feedback(out, rest, rng, allow_drop=False)
    if touched or fixed:
        return out, notes + more
    order = sorted(range(len(out)), key=lambda i: (credit(signals.get(i)), rng.random()))
    out, tuned = tune_parameters(out, rng, skip=set(order[1:]))
    return out, tuned


# ----------------------------------------------------------------------- mechanism
def _reading(readings: Mapping[str, VariableReading], task: TaskSpec, var: str) -> VariableReading:
    if var in readings:
        return readings[var]
    shape = tuple(task.state_variables[var].shape)
    reduces = ("norm", "mean", "index") if shape else ("value",)
    return VariableReading(var, shape, "shaping", 0.5, {"maximize": 1.0, "minimize": 1.0}, reduces)


def _weighted_index(weights: list[float], rng: np.random.Generator) -> int:
    w = np.asarray(weights, dtype=float)
    return int(rng.choice(len(w), p=w / w.sum()))


@dataclasses.dataclass
class _Ctx:
    terms: list[Term]
    readings: Mapping[str, VariableReading]
    task: TaskSpec
    rng: np.random.Generator
    max_terms: int
    banned: frozenset[str] = frozenset()
    """Variables feedback just dropped: not to be brought back in the same mutation."""
    added: list[Term] = dataclasses.field(default_factory=list)
    """Terms this mutation added: not to be removed again by its second change."""
    protected: list[Term] = dataclasses.field(default_factory=list)
    """Terms whose curve tracked the score, or that a finding just fixed: left alone."""
    no_penalties: bool = False
    """The goal is not reached yet: no cost (a penalty or a minimize term) is added; it would
    tax the exploration the goal needs."""

    def var_slots(self) -> list[int]:
        """The terms on a variable (all but the action penalty)."""
        return [i for i, t in enumerate(self.terms) if t.kind != "action"]

    def var_terms(self) -> list[int]:
        """The terms on a variable that are not protected."""
        return self.free(self.var_slots())

    def free(self, slots: list[int]) -> list[int]:
        """``slots`` without the protected terms'."""
        return [i for i in slots if not any(self.terms[i] is t for t in self.protected)]


def _swap_kind(c: _Ctx, at: int | None = None) -> str | None:
    """Gives a term (the one at ``at``, else a random one) another kind on its variable."""
    slots = c.var_terms() if at is None else c.var_slots()
    if not slots or (at is not None and at not in slots):
        return None
    i = int(c.rng.choice(slots)) if at is None else at
    old = c.terms[i]
    p = _reading(c.readings, c.task, old.var)
    kinds = [
        k
        for k in ("maximize", "minimize", "near", "band")
        if k != old.kind and not (k == "maximize" and _role(old) == "penalty")
    ]
    kind = kinds[_weighted_index([p.kinds.get(k, 0.3) for k in kinds], c.rng)]
    new = sp.make_term(p, kind, c.rng, role=_role(old), weight=old.weight)
    # The old reduction wins; an index the new term drew survives a non-index reduction.
    if old.reduce is not None:
        new.reduce = old.reduce
    if old.index is not None:
        new.index = old.index
    if old.gate and kind in ("maximize", "near", "band"):
        new.gate = old.gate
    c.terms[i] = new
    return f"turned the {old.var} term from '{old.kind}' into '{kind}' ({describe_term(new)})"


def _role(term: Term) -> str:
    return term.role if term.role is not None else "shaping"


def _add_term(c: _Ctx) -> str | None:
    used = {t.var or sp.ACTION for t in c.terms} | c.banned
    pool = [o for o in sp.options(c.readings) if o[0] not in used
            and not (c.no_penalties and _cost(c, o[0], o[1]))]
    if len(c.terms) >= c.max_terms or not pool:
        return None
    var, kind = sp.pick(pool, c.rng)
    term = sp.build(c.readings, var, kind, c.rng)
    c.terms.append(term)
    c.added.append(term)
    return f"added a term that {describe_term(term)}"


def _cost(c: _Ctx, var: str, kind: str) -> bool:
    """Whether a new (variable, kind) term would be a cost: a penalty, or a minimize term."""
    return var == sp.ACTION or kind == "minimize" or \
        _reading(c.readings, c.task, var).role == "penalty"


def _remove_term(c: _Ctx) -> str | None:
    slots = c.free([i for i in range(1, len(c.terms))
                    if all(c.terms[i] is not t for t in c.added)])
    if not slots:
        return None
    i = slots[_weighted_index([1.0 / (1e-3 + c.terms[j].weight) for j in slots], c.rng)]
    name = component_names(c.terms)[i]
    del c.terms[i]
    return f"removed the '{name}' term"


def _change_variable(c: _Ctx) -> str | None:
    slots = c.var_terms()
    used = {t.var for t in c.terms} | c.banned
    others = [p for p in c.readings.values() if p.name not in used]
    if not slots or not others:
        return None
    i = int(c.rng.choice(slots))
    old = c.terms[i]
    same_role = [p for p in others if p.role == _role(old)] or others
    p = same_role[_weighted_index([q.priority for q in same_role], c.rng)]
    kinds = list(p.kinds)
    kind = kinds[_weighted_index([p.kinds[k] for k in kinds], c.rng)]
    c.terms[i] = sp.make_term(p, kind, c.rng, role=_role(old), weight=old.weight)
    return f"replaced the {old.var} term by one that {describe_term(c.terms[i])}"


def _add_gate(c: _Ctx) -> str | None:
    return sp.add_gate(c.terms, c.readings, c.rng)


def _remove_gate(c: _Ctx) -> str | None:
    slots = [i for i, t in enumerate(c.terms) if t.gate]
    if not slots:
        return None
    i = int(c.rng.choice(slots))
    gate, c.terms[i].gate = c.terms[i].gate, None
    return f"removed the {gate.var} gate from the {c.terms[i].var} term"


def _toggle_transform(c: _Ctx) -> str | None:
    slots = c.free([i for i, t in enumerate(c.terms) if t.kind in ("maximize", "minimize")])
    if not slots:
        return None
    t = c.terms[int(c.rng.choice(slots))]
    if t.transform == "tanh":
        t.transform, t.scale = "linear", None
        return f"made the {t.var} term linear instead of saturating"
    t.transform = "tanh"
    t.scale = round_sig(_reading(c.readings, c.task, t.var).scale * float(c.rng.uniform(0.5, 1.5)))
    return f"made the {t.var} term saturate (tanh, scale {t.scale:g})"


def _change_reduce(c: _Ctx) -> str | None:
    slots = [i for i in c.var_terms() if c.terms[i].reduction != "value"]
    if not slots:
        return None
    t = c.terms[int(c.rng.choice(slots))]
    n = math.prod(c.task.state_variables[t.var].shape)
    reduces = [r for r in ("norm", "mean", "index") if r != t.reduce]
    reduce = str(c.rng.choice(reduces))
    t.reduce, t.index = reduce, None
    if reduce == "index":
        t.index = int(c.rng.integers(n))
    return f"now reduces {t.var} by its {reduce if reduce != 'index' else 'element'}"


_MECHANISMS: tuple[tuple[Callable[[_Ctx], str | None], float], ...] = (
    (_swap_kind, 3.0),
    (_add_term, 2.0),
    (_change_variable, 2.0),
    (_remove_term, 1.5),
    (_add_gate, 1.0),
    (_toggle_transform, 1.0),
    (_remove_gate, 0.5),
    (_change_reduce, 0.5),
)


def _one_mechanism(c: _Ctx) -> str | None:
    """Applies one structural change, trying the operations in a seeded weighted order."""
    weights = np.array([w for _, w in _MECHANISMS])
    order = c.rng.choice(
        len(_MECHANISMS), size=len(_MECHANISMS), replace=False, p=weights / weights.sum()
    )
    for k in order:
        note = _MECHANISMS[int(k)][0](c)
        if note:
            return note
    return None


def mutate_mechanism(
    terms: list[Term],
    parent: Node,
    task: TaskSpec,
    rng: np.random.Generator,
    max_terms: int,
    shown: FeedbackOptions | None = None,
) -> tuple[list[Term], Notes]:
    """Mechanism mutation: change how the reward works (kinds, variables, terms, gates).

    The failures the feedback shows are addressed first (:mod:`.diagnosis`; a term that is
    exploited is removed, flat components may be dropped and dominant ones are scaled
    down); a parent whose score is near zero gets its main term rethought. Then one
    structural change, which leaves the terms that tracked the score alone and adds no cost
    (a penalty or a minimize term) while the goal is not reached.
    """
    before = [structure(t) for t in terms]
    signals = signals_of(parent, terms, shown)
    findings = diagnose(terms, signals, parent)
    unmet = goal_unmet(terms, signals, parent)
    working = {structure(terms[i]) for i, sig in signals.items() if credit(sig) > ALIGNED}
    exploited = {i for f in findings if f.kind == "exploited" for i in f.terms}
    out = [t.copy() for t in terms]
    notes, touched = address(out, [f for f in findings if f.kind != "exploited"], signals,
                             rng, skip=exploited)
    if exploited and len(exploited) < len(out):
        names = component_names(terms)
        notes.append(f"{', '.join(repr(names[i]) for i in sorted(exploited))} kept rising "
                     "while the task score fell, so it was removed")
        keep = [i for i in range(len(out)) if i not in exploited]
        out, signals = [out[i] for i in keep], {
            k: signals[i] for k, i in enumerate(keep) if i in signals}
        touched = {keep.index(i) for i in touched if i in keep}
    rest = {i: s for i, s in signals.items() if i not in touched}
    fixed = [out[i] for i in touched]
    out, more, _ = apply_feedback(out, rest, rng, allow_drop=True)
    notes += more
    dropped = {t.var or sp.ACTION for t in terms} - {t.var or sp.ACTION for t in out}
    kept = [t for t in out if structure(t) in working or any(t is f for f in fixed)]
    c = _Ctx(out, read_variables(task), task, rng, max_terms, frozenset(dropped), protected=kept,
             no_penalties=unmet)
    if near_zero_score(parent) and (note := _change_variable(c) or _swap_kind(c)):
        notes.append(f"the score was near zero, so I rethought the main idea: {note}")
    note = _one_mechanism(c)
    notes += [note] if note else []
    if [structure(t) for t in c.terms] == before:
        note = _add_term(c) or _swap_kind(c) or _replace_term(c)
        notes += [note] if note else []
    return c.terms, notes


def _replace_term(c: _Ctx, at: int | None = None) -> str | None:
    """Last resort: swaps one term (the one at ``at``, else a random one) for a new one on
    another (variable, kind) pair."""
    free = c.free(list(range(len(c.terms)))) or list(range(len(c.terms)))
    i = int(c.rng.choice(free)) if at is None else at
    old = c.terms[i]
    pool = [
        o
        for o in sp.options(c.readings, avoid=[pair(t) for t in c.terms])
        if (None if o[0] == sp.ACTION else o[0], o[1]) != pair(old) and o[0] not in c.banned
    ]
    if not pool:
        return None
    var, kind = sp.pick(pool, c.rng)
    c.terms[i] = sp.build(c.readings, var, kind, c.rng)
    return f"replaced '{component_names([old])[0]}' by a term that {describe_term(c.terms[i])}"


def mutate_component(
    terms: list[Term],
    parent: Node,
    task: TaskSpec,
    rng: np.random.Generator,
    shown: FeedbackOptions | None = None,
) -> tuple[list[Term], Notes]:
    """REvolve's mutation: exactly one component changes. Where the feedback shows a
    failure (:mod:`.diagnosis`) it is the component behind the most serious one, changed as
    the failure calls for; else one whose curve stayed flat if there is one, else any: it is
    rescaled (its temperature, margin, scale or weight), rewritten (another form, or another
    variable) or, when flat and not the only one, dropped."""
    signals = signals_of(parent, terms, shown)
    findings = diagnose(terms, signals, parent)
    if findings:
        first = dataclasses.replace(findings[0], terms=findings[0].terms[:1])
        out = [t.copy() for t in terms]
        return out, address(out, [first], signals, rng)[0]
    flat = [i for i in sorted(signals) if signals[i].flat]
    i = int(rng.choice(flat)) if flat else int(rng.integers(len(terms)))
    name = component_names(terms)[i]
    out = [t.copy() for t in terms]
    choice = rng.random()
    if i in flat and len(terms) > 1 and choice < 1 / 3:
        del out[i]
        return out, [f"'{name}' stayed flat during training, so it was dropped"]
    if choice < 2 / 3:
        if i in flat:
            return out, [f"'{name}' stayed flat during training, so I "
                         f"{rescale_flat(out[i], signals[i].level)}"]
        out[i] = perturb_term(out[i], rng)
        if out[i] == terms[i]:
            out[i].weight = round_sig(out[i].weight * 1.25)
        return out, [f"rescaled '{name}' ({changes(terms[i], out[i])})"]
    c = _Ctx(out, read_variables(task), task, rng, len(out))
    note = _swap_kind(c, at=i) or _replace_term(c, at=i)
    return c.terms, [f"rewrote '{name}': {note}"] if note else []

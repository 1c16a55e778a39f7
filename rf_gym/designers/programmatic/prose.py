"""Names and prose of terms: component names for code and curves, phrases for thoughts.

A term's component name (``"torso_upright_near_1"``) names its block in the generated code
and its ``component/<name>`` training curve; its description (``"keeps torso_upright near 1
(temperature 0.3) [weight 1]"``) goes into the design thought.
"""

from __future__ import annotations

from collections.abc import Sequence

from rf_gym.designers.programmatic.terms import Term, round_sig


# ------------------------------------------------------------------------------- names
def _num_label(x: float) -> str:
    return f"{round_sig(x, 2):g}".replace("-", "m").replace(".", "p").replace("+", "")


def var_label(term: Term) -> str:
    """Identifier-friendly name of the reduced quantity, e.g. ``feet_height_mean``."""
    reduce = term.reduction
    if reduce == "value":
        return term.var
    if reduce == "index":
        return f"{term.var}_{term.index}"
    return f"{term.var}_{reduce}"


def _base_name(term: Term) -> str:
    kind = term.kind
    if kind == "action":
        return "action_penalty"
    label = var_label(term)
    if kind == "maximize":
        return f"{label}_max" if term.increasing else f"negative_{label}_max"
    if kind == "minimize":
        return f"{label}_min"
    if kind == "near":
        return f"{label}_near_{_num_label(term.target)}"
    lo, hi = term.lo, term.hi
    if hi is None:
        return f"{label}_above_{_num_label(lo)}"
    if lo is None:
        return f"{label}_below_{_num_label(hi)}"
    return f"{label}_in_{_num_label(lo)}_to_{_num_label(hi)}"


def component_name(term: Term) -> str:
    """The descriptive component name of one term, e.g. ``"torso_upright_near_1"``."""
    name = _base_name(term)
    gate = term.gate
    if gate:
        name += f"_if_{var_label(gate)}_" + (
            "in_band" if gate.kind == "band" else f"near_{_num_label(gate.target)}"
        )
    return name


def component_names(terms: Sequence[Term]) -> list[str]:
    """Component names of the terms, in order, made unique with ``_2``, ``_3`` suffixes."""
    out: list[str] = []
    for term in terms:
        name, k = component_name(term), 2
        while name in out:
            name, k = f"{component_name(term)}_{k}", k + 1
        out.append(name)
    return out


# ------------------------------------------------------------------------------ prose
def _fmt(x: float) -> str:
    return f"{round_sig(x):g}"


def _quantity(term: Term) -> str:
    reduce, var = term.reduction, term.var
    if reduce == "norm":
        return f"the norm of {var}"
    if reduce == "mean":
        return f"the mean of {var}"
    if reduce == "index":
        return f"{var}[{term.index}]"
    return var


def _shape_phrase(term: Term) -> str:
    kind = term.kind
    if kind == "action":
        return "penalizes large actions (squared action norm)"
    q = _quantity(term)
    if kind == "maximize":
        verb = f"maximizes {q}" if term.increasing else f"drives {q} negative"
        tanh = term.transform == "tanh"
        return f"{verb}, saturating at a scale of {_fmt(term.scale)}" if tanh else verb
    if kind == "minimize":
        small = f"keeps |{q}| small" if term.reduce != "norm" else f"keeps {q} small"
        tanh = term.transform == "tanh"
        return f"{small} (saturating at {_fmt(term.scale)})" if tanh else small
    if kind == "near":
        return f"keeps {q} near {_fmt(term.target)} (temperature {_fmt(term.temperature)})"
    lo, hi = term.lo, term.hi
    where = (
        f"above {_fmt(lo)}"
        if hi is None
        else f"below {_fmt(hi)}"
        if lo is None
        else f"between {_fmt(lo)} and {_fmt(hi)}"
    )
    return f"keeps {q} {where} (margin {_fmt(term.margin)})"


def describe_term(term: Term) -> str:
    """One phrase saying what a term rewards, e.g. ``"keeps torso_upright near 1 (...)"``."""
    text = _shape_phrase(term)
    if term.gate:
        gate = _shape_phrase(term.gate).replace("keeps ", "", 1)
        q = _quantity(term.gate)
        text += f", counted only while {q} is{gate[len(q) :]}"
    if term.weight is not None:
        text += f" [weight {_fmt(term.weight)}]"
    return text


def _join(phrases: list[str]) -> str:
    if len(phrases) <= 1:
        return "".join(phrases)
    return ", ".join(phrases[:-1]) + " and " + phrases[-1]


def describe_terms(terms: Sequence[Term]) -> str:
    """Prose saying what the whole reward encourages and why each group of terms is there."""
    groups: dict[str, list[str]] = {"goal": [], "shaping": [], "penalty": []}
    for term in terms:
        groups[term.role if term.role is not None else "shaping"].append(describe_term(term))
    goal, shaping, penalty = groups["goal"], groups["shaping"], groups["penalty"]
    if not goal:
        goal, shaping = shaping[:1], shaping[1:]
    parts = []
    if goal:
        parts.append(f"The reward {_join(goal)}, which tracks the task's main objective.")
    if shaping:
        parts.append(f"As shaping it {_join(shaping)}, to guide learning towards the goal.")
    if penalty:
        lead = "It" if goal or shaping else "The reward"
        parts.append(f"{lead} {_join(penalty)}, to keep the motion smooth and efficient.")
    return " ".join(parts)

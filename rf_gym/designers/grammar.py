"""The programmatic designer's reward grammar: weighted terms, their names and their prose.

A candidate is a list of *terms*, each a JSON-serializable dict stored in a node's
``meta["terms"]`` so that later operators can work on it. Every term reads one state variable
(reduced to one number per environment), shapes it, and carries a positive ``weight``:

- ``maximize``: ``sign * x`` (``transform="linear"``) or ``tanh(sign * x / scale)``
  (``"tanh"``, saturating);
- ``minimize``: ``-|x|`` (the norm for vectors), linear or ``-tanh(|x| / scale)``;
- ``near``: ``exp(-|x - target| / temperature)``, 1 at the target;
- ``band``: 1 inside ``[lo, hi]`` (either side may be open, ``None``), falling off as
  ``exp(-(distance / margin) ** 2)`` outside;
- ``action``: ``-(action ** 2).sum(-1)``, no variable.

A term may carry a ``gate``: a ``near`` or ``band`` factor (no weight) that multiplies it, so
``forward_velocity`` can count only while ``torso_upright`` is near 1. Vectors are reduced by
``reduce``: ``"norm"``, ``"mean"`` or ``"index"`` (with ``index``); scalars use ``"value"``.
Each term also records its ``role`` (``"goal"``, ``"shaping"`` or ``"penalty"``), which only
the design thought reads. :mod:`rf_gym.designers.codegen` turns terms into reward code.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Sequence
from typing import Any

Term = dict[str, Any]

KINDS = ("maximize", "minimize", "near", "band", "action")
GATE_KINDS = ("near", "band")
GATEABLE_KINDS = ("maximize", "near", "band")
REDUCTIONS = ("value", "norm", "mean", "index")
POSITIVE_PARAMS = ("weight", "scale", "temperature", "margin")
"""Numbers that must stay positive; they are tuned multiplicatively."""
LOCATION_PARAMS = ("target", "lo", "hi")
"""Numbers that locate a target or a band; they are tuned additively."""
NEGATIVE_KINDS = ("minimize", "action")


def round_sig(x: float, digits: int = 3) -> float:
    """``x`` rounded to ``digits`` significant digits, so generated code stays readable."""
    return 0.0 if x == 0 else float(f"{x:.{digits}g}")


def params(term: Term) -> list[str]:
    """The numeric parameters ``term`` uses (``weight`` first; ``None`` bounds excluded)."""
    kind = term["kind"]
    out = ["weight"] if "weight" in term else []
    if kind in ("maximize", "minimize") and term.get("transform") == "tanh":
        out.append("scale")
    elif kind == "near":
        out += ["target", "temperature"]
    elif kind == "band":
        out += [k for k in ("lo", "hi") if term.get(k) is not None] + ["margin"]
    return out


def structure(term: Term) -> tuple:
    """What a term *is*, ignoring its numbers: kind, variable, reduction, transform, gate."""
    bounds = tuple(term.get(k) is None for k in ("lo", "hi")) if term["kind"] == "band" else ()
    gate = structure(term["gate"]) if term.get("gate") else None
    return (
        term["kind"],
        term.get("var"),
        term.get("reduce"),
        term.get("index"),
        term.get("transform"),
        term.get("sign"),
        bounds,
        gate,
    )


def pair(term: Term) -> tuple[str | None, str]:
    """The ``(variable, kind)`` pair of a term, e.g. ``("torso_upright", "near")``."""
    return term.get("var"), term["kind"]


def variables_of(terms: Iterable[Term]) -> list[str]:
    """State variables the terms read, gates included, in order of first use."""
    out: list[str] = []
    for term in terms:
        for t in (term, term.get("gate")):
            if t and t.get("var") and t["var"] not in out:
                out.append(t["var"])
    return out


# ------------------------------------------------------------------------------- names
def _num_label(x: float) -> str:
    return f"{round_sig(x, 2):g}".replace("-", "m").replace(".", "p").replace("+", "")


def var_label(term: Term) -> str:
    """Identifier-friendly name of the reduced quantity, e.g. ``feet_height_mean``."""
    reduce = term.get("reduce", "value")
    if reduce == "value":
        return term["var"]
    if reduce == "index":
        return f"{term['var']}_{term['index']}"
    return f"{term['var']}_{reduce}"


def _base_name(term: Term) -> str:
    kind = term["kind"]
    if kind == "action":
        return "action_penalty"
    label = var_label(term)
    if kind == "maximize":
        return f"{label}_max" if term.get("sign", 1) > 0 else f"negative_{label}_max"
    if kind == "minimize":
        return f"{label}_min"
    if kind == "near":
        return f"{label}_near_{_num_label(term['target'])}"
    lo, hi = term.get("lo"), term.get("hi")
    if hi is None:
        return f"{label}_above_{_num_label(lo)}"
    if lo is None:
        return f"{label}_below_{_num_label(hi)}"
    return f"{label}_in_{_num_label(lo)}_to_{_num_label(hi)}"


def component_name(term: Term) -> str:
    """The descriptive component name of one term, e.g. ``"torso_upright_near_1"``."""
    name = _base_name(term)
    gate = term.get("gate")
    if gate:
        name += f"_if_{var_label(gate)}_" + (
            "in_band" if gate["kind"] == "band" else f"near_{_num_label(gate['target'])}"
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
    reduce, var = term.get("reduce", "value"), term["var"]
    if reduce == "norm":
        return f"the norm of {var}"
    if reduce == "mean":
        return f"the mean of {var}"
    if reduce == "index":
        return f"{var}[{term['index']}]"
    return var


def _shape_phrase(term: Term) -> str:
    kind = term["kind"]
    if kind == "action":
        return "penalizes large actions (squared action norm)"
    q = _quantity(term)
    if kind == "maximize":
        verb = f"maximizes {q}" if term.get("sign", 1) > 0 else f"drives {q} negative"
        tanh = term.get("transform") == "tanh"
        return f"{verb}, saturating at a scale of {_fmt(term['scale'])}" if tanh else verb
    if kind == "minimize":
        small = f"keeps |{q}| small" if term.get("reduce") != "norm" else f"keeps {q} small"
        tanh = term.get("transform") == "tanh"
        return f"{small} (saturating at {_fmt(term['scale'])})" if tanh else small
    if kind == "near":
        return f"keeps {q} near {_fmt(term['target'])} (temperature {_fmt(term['temperature'])})"
    lo, hi = term.get("lo"), term.get("hi")
    where = (
        f"above {_fmt(lo)}"
        if hi is None
        else f"below {_fmt(hi)}"
        if lo is None
        else f"between {_fmt(lo)} and {_fmt(hi)}"
    )
    return f"keeps {q} {where} (margin {_fmt(term['margin'])})"


def describe_term(term: Term) -> str:
    """One phrase saying what a term rewards, e.g. ``"keeps torso_upright near 1 (...)"``."""
    text = _shape_phrase(term)
    if term.get("gate"):
        gate = _shape_phrase(term["gate"]).replace("keeps ", "", 1)
        q = _quantity(term["gate"])
        text += f", counted only while {q} is{gate[len(q) :]}"
    if "weight" in term:
        text += f" [weight {_fmt(term['weight'])}]"
    return text


def _join(phrases: list[str]) -> str:
    if len(phrases) <= 1:
        return "".join(phrases)
    return ", ".join(phrases[:-1]) + " and " + phrases[-1]


def describe_terms(terms: Sequence[Term]) -> str:
    """Prose saying what the whole reward encourages and why each group of terms is there."""
    groups: dict[str, list[str]] = {"goal": [], "shaping": [], "penalty": []}
    for term in terms:
        groups[term.get("role", "shaping")].append(describe_term(term))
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


def check_terms(terms: Sequence[Term], task: Any) -> list[Term]:
    """Deep copies of the well-formed terms that fit ``task`` (others are dropped)."""
    out = []
    for term in terms:
        if (
            isinstance(term, dict)
            and "weight" in term
            and _fits(term, task)
            and _gate_fits(term, task)
        ):
            out.append(_rounded(copy.deepcopy(term)))
    return out


def _rounded(term: Term) -> Term:
    term.setdefault("role", "penalty" if term["kind"] == "action" else "shaping")
    for t in (term, term.get("gate")):
        for key in params(t) if t else ():
            t[key] = round_sig(float(t[key]))
    return term


def _gate_fits(term: Term, task: Any) -> bool:
    gate = term.get("gate")
    if not gate:
        return True
    return term["kind"] in GATEABLE_KINDS and gate.get("kind") in GATE_KINDS and _fits(gate, task)


def _fits(term: Term, task: Any) -> bool:
    kind = term.get("kind")
    if kind == "action":
        weight = term.get("weight")
        return isinstance(weight, (int, float)) and math.isfinite(weight) and weight > 0
    variables = task.state_variables
    if kind not in KINDS or term.get("var") not in variables:
        return False
    shape = tuple(variables[term["var"]].shape)
    reduce = term.get("reduce", "value")
    if reduce not in REDUCTIONS or (reduce == "value") != (shape == ()):
        return False
    index = term.get("index")
    if reduce == "index" and not (isinstance(index, int) and 0 <= index < math.prod(shape)):
        return False
    if not all(
        isinstance(term.get(p), (int, float)) and math.isfinite(term[p]) for p in params(term)
    ):
        return False
    if any(term.get(p, 1.0) <= 0 for p in POSITIVE_PARAMS if p in params(term)):
        return False
    if kind == "band":
        lo, hi = term.get("lo"), term.get("hi")
        return (lo is not None or hi is not None) and (lo is None or hi is None or lo < hi)
    return True

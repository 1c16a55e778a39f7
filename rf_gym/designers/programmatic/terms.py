"""The programmatic designer's reward grammar: the :class:`Term` and what can be read off it.

A candidate is a list of terms. Every term reads one state variable (reduced to one number
per environment), shapes it, and carries a positive ``weight``:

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
the design thought reads.

A node stores its terms as plain JSON, ``designer_data["terms"]`` (:meth:`Term.to_dict`);
:func:`load_terms` reads them back, keeping the well-formed ones that fit the task.
:mod:`.prose` names and describes terms, :mod:`.codegen` turns them into reward code.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from envs import TaskSpec

KINDS = ("maximize", "minimize", "near", "band", "action")
GATE_KINDS = ("near", "band")
GATEABLE_KINDS = ("maximize", "near", "band")
REDUCTIONS = ("value", "norm", "mean", "index")
POSITIVE_PARAMS = ("weight", "scale", "temperature", "margin")
"""Numbers that must stay positive; they are tuned multiplicatively."""
LOCATION_PARAMS = ("target", "lo", "hi")
"""Numbers that locate a target or a band; they are tuned additively."""
NEGATIVE_KINDS = ("minimize", "action")

Pair = tuple[str | None, str]
"""A term's ``(variable, kind)``; the action penalty's variable is None."""
Structure = tuple[object, ...]
"""What a term is, ignoring its numbers (see :func:`structure`); compared, never unpacked."""


@dataclasses.dataclass
class Term:
    """One weighted term of a reward, or a gate (a ``near``/``band`` factor with no weight).

    Fields a term does not use are None: only ``maximize`` has a ``sign``, only ``tanh``
    terms a ``scale``, only ``index`` reductions an ``index``, and so on (see the module
    docstring). Operators edit terms in place, so copy one (:meth:`copy`) before
    changing a term you do not own.

    Attributes:
        kind: ``"maximize"``, ``"minimize"``, ``"near"``, ``"band"`` or ``"action"``.
        var: The state variable it reads (None for the action penalty).
        role: ``"goal"``, ``"shaping"`` or ``"penalty"`` (None for a gate).
        weight: Its positive weight (None for a gate).
        reduce: How a vector becomes one number: ``"norm"``, ``"mean"``, ``"index"``;
            ``"value"`` for a scalar. None reads as ``"value"``.
        index: The element an ``"index"`` reduction takes.
        sign: Direction a ``maximize`` term pushes (+1 or -1); None reads as +1.
        transform: ``"linear"`` or ``"tanh"`` (saturating), for ``maximize``/``minimize``.
        scale: Saturation scale of a ``tanh`` term.
        target: Where a ``near`` term peaks.
        temperature: How fast a ``near`` term falls off.
        lo: Lower bound of a ``band`` (None: open below).
        hi: Upper bound of a ``band`` (None: open above).
        margin: How fast a ``band`` falls off outside.
        gate: A gate multiplying the term, or None.

    >>> Term("near", "torso_upright", weight=1.0, target=1.0, temperature=0.3).to_dict()
    {'kind': 'near', 'var': 'torso_upright', 'weight': 1.0, 'target': 1.0, 'temperature': 0.3}
    """

    kind: str
    var: str | None = None
    role: str | None = None
    weight: float | None = None
    reduce: str | None = None
    index: int | None = None
    sign: int | None = None
    transform: str | None = None
    scale: float | None = None
    target: float | None = None
    temperature: float | None = None
    lo: float | None = None
    hi: float | None = None
    margin: float | None = None
    gate: Term | None = None

    @property
    def reduction(self) -> str:
        """``reduce``, with ``"value"`` when it is unset."""
        return "value" if self.reduce is None else self.reduce

    @property
    def increasing(self) -> bool:
        """True unless ``sign`` says to push the variable down."""
        return self.sign is None or self.sign > 0

    def param(self, key: str) -> float | None:
        """The number ``key``, e.g. ``term.param("temperature")`` (None where it is unset)."""
        return getattr(self, _number_field(key))

    def set_param(self, key: str, value: float) -> None:
        """Sets the number ``key`` (one of :data:`POSITIVE_PARAMS`, :data:`LOCATION_PARAMS`)."""
        setattr(self, _number_field(key), value)

    def copy(self) -> Term:
        """A copy to edit, gate included (what ``copy.deepcopy`` gives: every other field is
        a number or a string)."""
        out = copy.copy(self)
        if self.gate is not None:
            out.gate = self.gate.copy()
        return out

    def to_dict(self) -> dict[str, object]:
        """The plain-JSON form stored in ``designer_data["terms"]`` (None fields left out)."""
        out: dict[str, object] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if value is not None:
                out[field.name] = value.to_dict() if isinstance(value, Term) else value
        return out

    @classmethod
    def from_dict(cls, data: object) -> Term | None:
        """The term a stored dict describes, or None if it cannot be one.

        Unknown keys are ignored and absent ones are None. The numbers are not checked here:
        :func:`check_terms` drops terms whose numbers do not fit. A ``weight`` (or, but for
        the action penalty, a ``reduce``) stored as null is malformed, not absent.
        """
        if not isinstance(data, dict) or not isinstance(data.get("kind"), str):
            return None
        if not isinstance(data.get("var"), (str, type(None))):
            return None
        if _null(data, "weight") or (_null(data, "reduce") and data["kind"] != "action"):
            return None
        gate = None
        if data.get("gate"):  # an empty gate is no gate
            gate = cls.from_dict(data["gate"])
            if gate is None:
                return None
        names = [f.name for f in dataclasses.fields(cls) if f.name != "gate"]
        return cls(**{name: data.get(name) for name in names}, gate=gate)


def _null(data: dict, key: str) -> bool:
    return key in data and data[key] is None


def _number_field(key: str) -> str:
    if key not in POSITIVE_PARAMS and key not in LOCATION_PARAMS:
        raise KeyError(f"{key!r} is not a number of a term")
    return key


def round_sig(x: float, digits: int = 3) -> float:
    """``x`` rounded to ``digits`` significant digits, so generated code stays readable."""
    return 0.0 if x == 0 else float(f"{x:.{digits}g}")


def params(term: Term) -> list[str]:
    """The numeric parameters ``term`` uses (``weight`` first; ``None`` bounds excluded)."""
    kind = term.kind
    out = ["weight"] if term.weight is not None else []
    if kind in ("maximize", "minimize") and term.transform == "tanh":
        out.append("scale")
    elif kind == "near":
        out += ["target", "temperature"]
    elif kind == "band":
        out += [k for k, v in (("lo", term.lo), ("hi", term.hi)) if v is not None] + ["margin"]
    return out


def structure(term: Term) -> Structure:
    """What a term *is*, ignoring its numbers: kind, variable, reduction, transform, gate."""
    bounds = (term.lo is None, term.hi is None) if term.kind == "band" else ()
    gate = structure(term.gate) if term.gate else None
    return (
        term.kind,
        term.var,
        term.reduce,
        term.index,
        term.transform,
        term.sign,
        bounds,
        gate,
    )


def pair(term: Term) -> Pair:
    """The ``(variable, kind)`` pair of a term, e.g. ``("torso_upright", "near")``."""
    return term.var, term.kind


def variables_of(terms: Iterable[Term]) -> list[str]:
    """State variables the terms read, gates included, in order of first use."""
    out: list[str] = []
    for term in terms:
        for t in (term, term.gate):
            if t and t.var and t.var not in out:
                out.append(t.var)
    return out


# ---------------------------------------------------------------------------- checking
def load_terms(stored: object, task: TaskSpec) -> list[Term]:
    """The well-formed terms of a stored list (``designer_data["terms"]``) that fit ``task``.

    Anything but a list of term dicts gives no terms; malformed entries are dropped.
    """
    if not isinstance(stored, list):
        return []
    fresh = [t for t in map(Term.from_dict, stored) if t is not None]
    return _checked(fresh, task, copies=False)  # from_dict made new terms already


def check_terms(terms: Sequence[Term], task: TaskSpec) -> list[Term]:
    """Copies of the well-formed terms that fit ``task`` (others are dropped), with their
    numbers rounded and a default ``role`` filled in."""
    return _checked(terms, task, copies=True)


def _checked(terms: Sequence[Term], task: TaskSpec, copies: bool) -> list[Term]:
    return [_rounded(t.copy() if copies else t) for t in terms
            if t.weight is not None and _fits(t, task) and _gate_fits(t, task)]


def _rounded(term: Term) -> Term:
    if term.role is None:
        term.role = "penalty" if term.kind == "action" else "shaping"
    for t in (term, term.gate):
        for key in params(t) if t else ():
            t.set_param(key, round_sig(float(t.param(key))))
    return term


def _gate_fits(term: Term, task: TaskSpec) -> bool:
    gate = term.gate
    if not gate:
        return True
    return term.kind in GATEABLE_KINDS and gate.kind in GATE_KINDS and _fits(gate, task)


def _fits(term: Term, task: TaskSpec) -> bool:
    kind = term.kind
    if kind == "action":
        weight = term.weight
        return isinstance(weight, (int, float)) and math.isfinite(weight) and weight > 0
    variables = task.state_variables
    if kind not in KINDS or term.var not in variables:
        return False
    shape = tuple(variables[term.var].shape)
    reduce = term.reduction
    if reduce not in REDUCTIONS or (reduce == "value") != (shape == ()):
        return False
    index = term.index
    if reduce == "index" and not (isinstance(index, int) and 0 <= index < math.prod(shape)):
        return False
    numbers = [term.param(p) for p in params(term)]
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in numbers):
        return False
    if any(term.param(p) <= 0 for p in POSITIVE_PARAMS if p in params(term)):
        return False
    if kind == "band":
        lo, hi = term.lo, term.hi
        return (lo is not None or hi is not None) and (lo is None or hi is None or lo < hi)
    return True

"""Code generation: the Python source of ``compute_reward`` for a list of terms.

The source is meant to be read: one commented block per term, its temperature, scale, target
and bounds as named local variables (Eureka's rule, so that a mutation or a person can tune
them), one component per term under its descriptive name, and ``reward`` as their sum. It uses
only ``torch`` and ``math``, as the reward sandbox requires.
"""

from __future__ import annotations

import json
import keyword
import re
import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING

from rf_gym.designers.programmatic.prose import component_names, describe_term, var_label
from rf_gym.designers.programmatic.terms import Term, variables_of

if TYPE_CHECKING:
    from envs import TaskSpec

_RESERVED = frozenset(
    {"state", "action", "reward", "components", "torch", "math", "compute_reward"}
)
_WIDTH = 96


def _identifier(text: str) -> str:
    ident = re.sub(r"\W", "_", text)
    if not ident or ident[0].isdigit():
        ident = f"v_{ident}"
    return f"{ident}_value" if ident in _RESERVED or keyword.iskeyword(ident) else ident


class _Emitter:
    """Collects the body lines of ``compute_reward`` and hands out unique local names."""

    def __init__(self, shapes: dict[str, tuple[int, ...]]) -> None:
        self.shapes = shapes
        self.lines: list[str] = []
        self.used: set[str] = set(_RESERVED)
        self.state_names: dict[str, str] = {}
        self.reduced: dict[tuple[str, str, int | None], str] = {}

    def local(self, base: str) -> str:
        name, k = _identifier(base), 2
        while name in self.used:
            name, k = f"{_identifier(base)}_{k}", k + 1
        self.used.add(name)
        return name

    def emit(self, line: str = "") -> None:
        self.lines.append(f"    {line}" if line else "")

    def comment(self, text: str) -> None:
        for line in textwrap.wrap(text, _WIDTH - 6):
            self.emit(f"# {line}")

    def assign(self, name: str, expr: str) -> None:
        """Emits ``name = expr``, wrapped in parentheses when the line would be too long."""
        if len(name) + len(expr) + 7 <= _WIDTH:
            self.emit(f"{name} = {expr}")
        else:
            self.emit(f"{name} = (")
            self.emit(f"    {expr}")
            self.emit(")")

    def constant(self, base: str, value: float) -> str:
        name = self.local(base)
        self.emit(f"{name} = {float(value)!r}")
        return name

    def quantity(self, term: Term) -> str:
        """The term's variable reduced to ``[B]``, emitted once per (variable, reduction)."""
        var, reduce = term.var, term.reduction
        key = (var, reduce, term.index)
        if key in self.reduced:
            return self.reduced[key]
        src = self.state_names[var]
        if len(self.shapes.get(var, ())) > 1:
            src = f"{src}.flatten(1)"
        if reduce == "value":
            self.reduced[key] = src
            return src
        expr = {
            "norm": f"torch.norm({src}, dim=-1)",
            "mean": f"{src}.mean(dim=-1)",
            "index": f"{src}[:, {term.index}]",
        }[reduce]
        name = self.local(var_label(term))
        self.assign(name, expr)
        self.reduced[key] = name
        return name


def _emit_value(em: _Emitter, term: Term) -> tuple[str, str]:
    """Emits one term's helper lines; returns ``(sign, expression)`` of its unweighted value."""
    kind = term.kind
    if kind == "action":
        return "-", "torch.sum(action ** 2, dim=-1)"
    x, stem = em.quantity(term), term.var
    if kind == "maximize":
        sign = "" if term.increasing else "-"
        if term.transform != "tanh":
            return sign, x
        scale = em.constant(f"{stem}_scale", term.scale)
        return sign, f"torch.tanh({x} / {scale})"
    if kind == "minimize":
        mag = x if term.reduce == "norm" else f"torch.abs({x})"
        if term.transform != "tanh":
            return "-", mag
        scale = em.constant(f"{stem}_scale", term.scale)
        return "-", f"torch.tanh({mag} / {scale})"
    if kind == "near":
        target = em.constant(f"{stem}_target", term.target)
        temperature = em.constant(f"{stem}_temperature", term.temperature)
        error = em.local(f"{stem}_error")
        em.assign(error, f"torch.abs({x} - {target})")
        return "", f"torch.exp(-{error} / {temperature})"
    return "", _emit_band(em, term, x, stem)


def _emit_band(em: _Emitter, term: Term, x: str, stem: str) -> str:
    parts = []
    if term.lo is not None:
        lo = em.constant(f"{stem}_lower", term.lo)
        parts.append(f"torch.clamp({lo} - {x}, min=0.0)")
    if term.hi is not None:
        hi = em.constant(f"{stem}_upper", term.hi)
        parts.append(f"torch.clamp({x} - {hi}, min=0.0)")
    margin = em.constant(f"{stem}_margin", term.margin)
    outside = em.local(f"{stem}_outside")
    line = f"{outside} = {' + '.join(parts)}"
    if len(line) + 4 <= _WIDTH:
        em.emit(line)
    else:
        em.emit(f"{outside} = (")
        for i, part in enumerate(parts):
            em.emit(f"    {'+ ' if i else ''}{part}")
        em.emit(")")
    return f"torch.exp(-(({outside} / {margin}) ** 2))"


def _emit_term(em: _Emitter, term: Term, name: str) -> str:
    em.emit()
    em.comment(f"{name}: {describe_term(term)}.")
    sign, expr = _emit_value(em, term)
    if term.gate:
        gate_sign, gate_expr = _emit_value(em, term.gate)
        gate = em.local(f"{term.gate.var}_gate")
        em.assign(gate, f"{gate_sign}{gate_expr}")
        expr = f"{expr} * {gate}"
    local = em.local(name)
    em.assign(local, f"{sign}{float(term.weight)!r} * {expr}")
    return local


def _emit_total(em: _Emitter, locals_: list[str], names: list[str]) -> None:
    em.emit()
    total = " + ".join(locals_)
    if len(total) + 13 <= _WIDTH:
        em.emit(f"reward = {total}")
    else:
        em.emit("reward = (")
        for i, name in enumerate(locals_):
            em.emit(f"    {'+ ' if i else ''}{name}")
        em.emit(")")
    em.emit("components = {")
    for local, name in zip(locals_, names, strict=True):
        em.emit(f"    {json.dumps(name)}: {local},")
    em.emit("}")
    em.emit("return reward, components")


def generate_code(terms: Sequence[Term], task: TaskSpec) -> str:
    """Python source of ``compute_reward(state, action)`` for ``terms`` on ``task``.

    Args:
        terms: The candidate's terms (at least one).
        task: The :class:`~envs.TaskSpec` whose state variables the terms read.

    Returns:
        Readable, self-contained source: ``import math``/``import torch``, named
        temperatures, scales, targets and bounds, one component per term, and
        ``reward`` as the sum of the weighted components.
    """
    if not terms:
        raise ValueError("a reward needs at least one term")
    shapes = {name: tuple(v.shape) for name, v in task.state_variables.items()}
    em = _Emitter(shapes)
    for var in variables_of(terms):
        em.state_names[var] = em.local(var)
        em.emit(f"{em.state_names[var]} = state[{json.dumps(var)}]")
    names = component_names(terms)
    locals_ = [_emit_term(em, term, name) for term, name in zip(terms, names, strict=True)]
    _emit_total(em, locals_, names)
    count = f"{len(terms)} weighted term{'s' if len(terms) > 1 else ''}"
    doc = f'    """Reward for {task.name}: {count}, one component each."""'
    head = ["import math", "", "import torch", "", "", "def compute_reward(state, action):", doc]
    return "\n".join(head + em.lines) + "\n"

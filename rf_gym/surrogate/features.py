"""Features of reward code that a surrogate model reads: counts from its syntax tree.

They need neither a training nor the designer that wrote the code, so they work the same on
the programmatic designer's code and on an LLM's: which of the task's state variables the
code reads and how often, which shaping functions it calls, its numeric constants (weights
and temperatures, in decades), its size, and how many reward components it returns.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Sequence

import numpy as np

SHAPING_CALLS = ("exp", "tanh", "clamp", "clip", "abs", "square", "sqrt", "norm", "sum",
                 "mean", "where", "sigmoid", "log", "minimum", "maximum", "cos", "sin",
                 "relu", "softplus", "pow")
"""Function names counted one by one (as ``torch.exp(...)``, ``x.exp()`` or ``exp(...)``)."""
GENERAL = ("lines", "log_chars", "assignments", "calls", "comparisons", "branches",
           "functions", "power_ops", "action_reads", "constants", "negative_constants",
           "log_constant_min", "log_constant_max", "log_constant_mean", "components")


def feature_names(variables: Sequence[str]) -> list[str]:
    """The names of :func:`code_features`' entries, for a task's state variables."""
    return [*GENERAL, *(f"call/{c}" for c in SHAPING_CALLS), *(f"reads/{v}" for v in variables)]


def code_features(code: str, variables: Sequence[str], components: int = 0) -> np.ndarray:
    """``float64 [len(feature_names(variables))]`` for one candidate's code.

    Args:
        code: The reward code (it must parse: the sandbox has checked it).
        variables: The task's state-variable names, in the task's order.
        components: The number of components its smoke test returned.
    """
    tree = ast.parse(code)
    counts = dict.fromkeys(SHAPING_CALLS, 0)
    reads = dict.fromkeys(variables, 0)
    general = dict.fromkeys(GENERAL, 0.0)
    decades: list[float] = []
    for node in ast.walk(tree):
        kind = type(node)
        if kind not in _COUNTED:  # most nodes (contexts, attributes, ...): one set lookup
            continue
        if kind is ast.Call:
            general["calls"] += 1
            name = _call_name(node.func)
            if name in counts:
                counts[name] += 1
        elif kind is ast.Constant:
            if isinstance(node.value, str) and node.value in reads:
                reads[node.value] += 1
            elif isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
                general["constants"] += 1
                if node.value:
                    decades.append(math.log10(abs(node.value)))
        elif kind is ast.UnaryOp:
            if isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant):
                general["negative_constants"] += 1
        elif kind is ast.BinOp:
            if isinstance(node.op, ast.Pow):
                general["power_ops"] += 1
        elif kind is ast.Name:
            if node.id == "action":
                general["action_reads"] += 1
        else:
            general[_COUNTED[kind]] += 1
    general["lines"] = len(code.splitlines())
    general["log_chars"] = math.log10(max(len(code), 1))
    if decades:
        general["log_constant_min"] = min(decades)
        general["log_constant_max"] = max(decades)
        general["log_constant_mean"] = sum(decades) / len(decades)
    general["components"] = components
    return np.array([*general.values(), *counts.values(), *reads.values()], np.float64)


_COUNTED: dict[type, str | None] = {
    ast.Call: None, ast.Constant: None, ast.UnaryOp: None, ast.BinOp: None, ast.Name: None,
    ast.Assign: "assignments", ast.AugAssign: "assignments", ast.AnnAssign: "assignments",
    ast.Compare: "comparisons", ast.If: "branches", ast.IfExp: "branches",
    ast.FunctionDef: "functions",
}
"""The node types :func:`code_features` looks at (the counted ones with their entry)."""


def _call_name(func: ast.expr) -> str | None:
    if isinstance(func, ast.Attribute):
        return func.attr
    if isinstance(func, ast.Name):
        return func.id
    return None

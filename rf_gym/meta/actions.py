"""Checking an action of the meta-environment against the tree and its action mask."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from rf_gym.search import operators as ops
from rf_gym.search.tree import ROOT, SearchTree


class IllegalActionError(ValueError):
    """An action the mask forbids; the message says which part and why."""


@dataclasses.dataclass(frozen=True)
class CheckedAction:
    """An action that passed :meth:`SearchCore.check`: operator, node, partners (possibly
    empty: the env then picks them), the mutation variant (None for other operators) and the
    number of tree nodes the designer sees (0: all)."""

    operator: ops.Operator
    node: int
    partners: tuple[int, ...] = ()
    variant: str | None = None
    context: int = 0


def check_action(action: Any, tree: SearchTree, capacity: int, budget_left: int,
                 mask: np.ndarray) -> CheckedAction:
    """Validates an action dict against the tree and its mask; raises
    :class:`IllegalActionError` naming the part that is wrong and what is allowed."""
    if not isinstance(action, Mapping):
        raise IllegalActionError(
            f"action must be a dict with 'operator' and 'node' (and optionally 'partners', "
            f"'variant', 'context'), got a {type(action).__name__}: {action!r}")
    try:
        index, node = int(np.asarray(action["operator"])), int(np.asarray(action["node"]))
        partners = np.asarray(action.get("partners", np.zeros(capacity)), dtype=int)
        variant = int(np.asarray(action.get("variant", 0)))
        context = int(np.asarray(action.get("context", 0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise IllegalActionError(
            f"action must be a dict with 'operator' and 'node' (and optionally 'partners', "
            f"'variant', 'context'), got {action!r}") from exc
    if not 0 <= index < len(ops.OPERATORS):
        names = ", ".join(ops.OPERATOR_NAMES)
        raise IllegalActionError(f"operator {index} is out of range "
                                 f"0..{len(ops.OPERATORS) - 1} ({names})")
    op = ops.OPERATORS[index]
    if budget_left <= 0:
        raise IllegalActionError("the budget is spent; no operator is legal")
    if not 0 <= node < capacity:
        raise IllegalActionError(f"node {node} is out of range 0..{capacity - 1}")
    if not mask[index, node]:
        raise IllegalActionError(f"{op.name} on node {node} is illegal: "
                                 f"{op.why_illegal(tree, node)}")
    if not 0 <= variant < len(ops.MUTATION_VARIANTS):
        raise IllegalActionError(f"variant {variant} is out of range "
                                 f"0..{len(ops.MUTATION_VARIANTS) - 1} "
                                 f"({', '.join(ops.MUTATION_VARIANTS)})")
    if context and not node < context <= len(tree):
        raise IllegalActionError(f"context {context} must be 0 (the whole tree) or a node "
                                 f"count from {node + 1} (the acted-on node included) to "
                                 f"{len(tree)} (the tree's size)")
    return CheckedAction(op, node, _check_partners(op, node, partners, tree, capacity),
                         ops.MUTATION_VARIANTS[variant] if op is ops.MUTATION else None,
                         context)


def _check_partners(op: ops.Operator, node: int, partners: np.ndarray, tree: SearchTree,
                    capacity: int) -> tuple[int, ...]:
    if not op.takes_partners:
        return ()
    if partners.shape != (capacity,):
        raise IllegalActionError(f"partners must have shape ({capacity},), "
                                 f"got {partners.shape}")
    chosen = tuple(int(i) for i in np.flatnonzero(partners))
    if len(chosen) > op.max_partners:
        raise IllegalActionError(f"{op.name} takes at most {op.max_partners} partners, "
                                 f"got {len(chosen)}")
    for pid in chosen:
        if pid == node or pid >= len(tree) or pid == ROOT:
            raise IllegalActionError(f"partner {pid} must be a finished candidate other "
                                     f"than node {node}")
    return chosen

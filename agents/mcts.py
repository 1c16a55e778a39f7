"""``MCTSAgent``: RF-Agent's Monte Carlo Tree Search over reward candidates."""

from __future__ import annotations

import math

import numpy as np

from agents.base import Action, Agent, make_action, softmax
from rf_gym import OPERATOR_NAMES, ROOT, SearchTree, operator

INIT_CHILDREN = 6
EXPANSION_OPERATORS = ("mutation", "mutation", "crossover", "crossover", "path_reasoning",
                       "different_thought", "mutation", "mutation")
"""The operators of one expansion (the children MCTS adds to a selected leaf), in order."""
MAX_DEPTH = 16
C_START, C_END = 0.4, 0.1


def exploration_constant(used: int, budget: int) -> float:
    """c falls linearly from 0.4 to 0.1 over the budget."""
    frac = min(1.0, used / max(budget, 1))
    return C_START + (C_END - C_START) * frac


def backup_values(tree: SearchTree, budget: int) -> dict[int, float]:
    """Q of every ok candidate, replaying RF-Agent's backup in node order.

    A new leaf's Q is its scaled score; each ancestor's Q then becomes
    ``(0.3 - 0.15 d) Q + 0.7 max_child_Q + 0.15 d mean_child_Q`` with ``d = 1 - used/budget``,
    over its ok children. Replaying from the tree keeps the agent stateless.
    """
    q: dict[int, float] = {}
    for node in tree.candidates:
        if not node.ok:
            continue
        q[node.id] = node.scaled_score
        d = 1.0 - node.id / max(budget, 1)
        for anc in tree.ancestors(node.id):
            if anc.id == ROOT:
                break
            kids = [q[c.id] for c in tree.children(anc.id) if c.id in q]
            q[anc.id] = ((0.3 - 0.15 * d) * q[anc.id] + 0.7 * max(kids)
                         + 0.15 * d * float(np.mean(kids)))
    return q


def uct_scores(tree: SearchTree, parent: int, q: dict[int, float], c: float) -> dict[int, float]:
    """UCT of each ok child: normalized Q + c·sqrt(2 ln(N+1)/n) + c·softmax(self_verify)."""
    kids = [k for k in tree.children(parent) if k.id in q]
    if not kids:
        return {}
    q_min, q_max = min(q.values()), max(q.values())
    span = q_max - q_min
    soft = softmax([k.self_verify for k in kids])
    n_parent = tree.visits(parent)
    out = {}
    for kid, prior in zip(kids, soft, strict=True):
        norm_q = (q[kid.id] - q_min) / span if span > 0 else 0.0
        explore = math.sqrt(2.0 * math.log(n_parent + 1) / tree.visits(kid.id))
        out[kid.id] = norm_q + c * explore + c * float(prior)
    return out


def select_leaf(tree: SearchTree, budget: int, max_depth: int = MAX_DEPTH) -> int:
    """Descends from the root by UCT until a node with no ok child or ``max_depth``."""
    q = backup_values(tree, budget)
    c = exploration_constant(len(tree) - 1, budget)
    node = ROOT
    while tree[node].depth < max_depth:
        scores = uct_scores(tree, node, q, c)
        if not scores:
            break
        node = max(scores, key=lambda i: (scores[i], -i))
    return node


def trailing_children(tree: SearchTree) -> tuple[int, int]:
    """(parent, count) of the run of newest nodes sharing one parent: the open expansion."""
    if len(tree) == 1:
        return ROOT, 0
    parent = tree[len(tree) - 1].parent
    count = 0
    for node in reversed(tree.candidates):
        if node.parent != parent:
            break
        count += 1
    return parent, count


class MCTSAgent(Agent):
    """RF-Agent (MCTS over LLM decisions) as an agent.

    Paper settings (RF-Agent, DESIGN §7): the root gets 6 ``init`` children; selection by
    UCT with a self-verify prior and c decaying linearly 0.4 → 0.1 over the budget; 8-way
    expansion; the depth-weighted backup; depth limit 16. The expansion's operators, in
    order, are mutation ×4 (the env alternates the mechanism and parameter kinds, so 2 of
    each), crossover ×2 with elites, path-reasoning ×1 and different-thought ×1 — DESIGN
    lists "mutation ×2" but also 8 children; we read "×2 of each kind" so both hold.
    An operator not yet legal when the expansion starts (crossover before two ok nodes
    exist, different-thought before another subtree does) becomes a mutation.

    The open expansion is read from the tree (the newest nodes sharing a parent), so the
    agent is stateless, and the Gymnasium env (one child per step) and ``parallel_env``
    (the children together) take the same decisions.

    Args:
        seed: Kept for the common API; the decisions are deterministic given the tree.
        operators: Operators the expansion may use (ablation); others become mutation.
        init_children: Children of the root.
        max_depth: Depth limit of selection.
    """

    name = "mcts"

    def __init__(self, seed: int | None = 0, operators: tuple[str, ...] = OPERATOR_NAMES,
                 init_children: int = INIT_CHILDREN, max_depth: int = MAX_DEPTH) -> None:
        super().__init__(seed)
        unknown = set(operators) - set(OPERATOR_NAMES)
        if unknown or "mutation" not in operators:
            raise ValueError(f"operators must be a subset of {OPERATOR_NAMES} containing "
                             f"'mutation', got {operators}")
        self.operators = tuple(operators)
        self.init_children = init_children
        self.max_depth = max_depth


    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        budget = tree.capacity - 1
        parent, done = trailing_children(tree)
        width = self._width(parent)
        if done % width == 0:
            parent, done = select_leaf(tree, budget, self.max_depth), 0
            width = self._width(parent)
        else:
            done %= width
        ops = self.expansion_ops(tree, parent, len(tree) - done)
        count = min(slots, width - done, int(obs["budget_left"][0]))
        return [make_action(op, parent, tree.capacity) for op in ops[done:done + count]]

    def _width(self, parent: int) -> int:
        return self.init_children if parent == ROOT else len(EXPANSION_OPERATORS)

    def expansion_ops(self, tree: SearchTree, parent: int, start: int) -> list[str]:
        """The expansion's operators, judged on the tree as it was when it began."""
        if parent == ROOT:
            return ["init"] * self.init_children
        prefix = tree.prefix(start)
        return [op if op in self.operators and operator(op).is_legal(prefix, parent)
                else "mutation" for op in EXPANSION_OPERATORS]

    def _params(self):
        return {"seed": self.seed, "operators": self.operators,
                "init_children": self.init_children, "max_depth": self.max_depth}

"""``MCTSAgent``: RF-Agent's Monte Carlo Tree Search over reward candidates.

The rules follow RF-Agent's official code (``deng-ai-lab/RF-Agent``,
``RF_Agent/rf_agent_algo/rfagent_algo.py``: ``uct_select_with_verify``, ``MCTSNode.update``,
``backpropagation``, ``run``); ``rule="rf-gym-0.1"`` keeps rf_gym 0.1's variant for
comparison. Q values, visits and the normalization range are replayed from the tree in node
order, so the agent keeps no state.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from agents.base import Action, Agent, make_action, softmax
from rf_gym import OPERATOR_NAMES, ROOT, SearchTree, operator
from rf_gym.search.operators import own_score

INIT_CHILDREN = 6
MAX_DEPTH = 16
C_START, C_END = 0.4, 0.1
BEST_CHILD_WEIGHT, MEAN_WEIGHT = 0.7, 0.15
NORM_EPS = 1e-8
FAILED_VERIFY = -1.0
"""The self-verify score of a failed node in the sibling softmax (RF-Agent's default)."""

RF_AGENT_EXPANSION = (("mutation", "mechanism"), ("mutation", "mechanism"),
                      ("mutation", "parameters"), ("mutation", "parameters"),
                      ("crossover", "open"), ("crossover", "open"),
                      ("path_reasoning", "open"), ("different_thought", "open"))
"""RF-Agent's 8 children of an expansion, in its order (``1m 1m 2m 2m 3e 3e 4r 5d``)."""
V01_EXPANSION = (("mutation", "mechanism"), ("mutation", "parameters"),
                 ("crossover", "open"), ("crossover", "open"), ("path_reasoning", "open"),
                 ("different_thought", "open"), ("mutation", "mechanism"),
                 ("mutation", "parameters"))


@dataclasses.dataclass(frozen=True)
class Rules:
    """One variant of the search's statistics and expansion.

    Attributes:
        name: Its name (the agent's ``rule``).
        anchored: Normalize Q by the running min/max of every leaf's own score, anchored at
            0 (official), rather than by the min/max of the current Q values of ok nodes.
        failed_as_zero: Back failed children up with score 0 and let them compete in UCT
            (official), rather than skipping them.
        subtree_mean: The backup's mean term is the mean own score over the node's subtree,
            itself included (official), rather than the mean of its children's Q.
        root_visits_are_sims: The root's visit count is the number of finished candidates
            (official), rather than its subtree size (one more).
        expansion: The operators and mutation variants of an 8-child expansion, in order.
    """

    name: str
    anchored: bool
    failed_as_zero: bool
    subtree_mean: bool
    root_visits_are_sims: bool
    expansion: tuple[tuple[str, str], ...]


RULES = {
    "rf-agent": Rules("rf-agent", True, True, True, True, RF_AGENT_EXPANSION),
    "rf-gym-0.1": Rules("rf-gym-0.1", False, False, False, False, V01_EXPANSION),
}


@dataclasses.dataclass
class Statistics:
    """Q values, visit counts and the normalization range, replayed from a tree."""

    q: dict[int, float]
    visits: dict[int, int]
    q_min: float
    q_max: float


def exploration_constant(used: int, budget: int) -> float:
    """c falls linearly from 0.4 to 0.1 over the budget (computed once per expansion)."""
    frac = min(1.0, used / max(budget, 1))
    return C_START + (C_END - C_START) * frac


def batch_ends(tree: SearchTree, init_children: int = INIT_CHILDREN) -> dict[int, int]:
    """For every candidate, the id of the last node of its expansion (the children of one
    expansion are made together, so all exist when the first of them is backed up)."""
    ends: dict[int, int] = {}
    run: list[int] = []
    for node in tree.candidates:
        width = init_children if node.parent == ROOT else len(RF_AGENT_EXPANSION)
        if run and (tree[run[0]].parent != node.parent or len(run) == width):
            ends.update(dict.fromkeys(run, run[-1]))
            run = []
        run.append(node.id)
    ends.update(dict.fromkeys(run, run[-1] if run else 0))
    return ends


def replay(tree: SearchTree, budget: int, rules: Rules = RULES["rf-agent"],
           init_children: int = INIT_CHILDREN) -> Statistics:
    """Q, visits and the Q range after backing up every candidate in node order.

    A new leaf's Q is its own score; each ancestor below the root then gets
    ``Q ← (0.3 − 0.15 d) Q + 0.7 max_child_Q + 0.15 d mean`` with ``d = 1 − s/budget`` and
    ``s`` the candidates finished so far, this one included.
    """
    q: dict[int, float] = {}
    visits: dict[int, int] = {}
    total: dict[int, float] = {}
    q_min = q_max = 0.0
    ends = batch_ends(tree, init_children)
    for node in tree.candidates:
        if not node.ok and not rules.failed_as_zero:
            continue
        r = own_score(node)
        q[node.id], visits[node.id], total[node.id] = r, 1, r
        q_min, q_max = min(q_min, r), max(q_max, r)
        d = 1.0 - node.id / max(budget, 1)
        for anc in tree.ancestors(node.id)[:-1]:  # the root is not updated
            visits[anc.id] += 1
            total[anc.id] += r
            kids = [c for c in tree.children(anc.id) if c.id <= ends[node.id]
                    and (rules.failed_as_zero or c.ok)]
            best = max(q.get(c.id, 0.0) for c in kids)
            if rules.subtree_mean:
                mean = total[anc.id] / visits[anc.id]
            else:
                mean = float(np.mean([q[c.id] for c in kids if c.id in q]))
            w = MEAN_WEIGHT * d
            q[anc.id] = (1 - BEST_CHILD_WEIGHT - w) * q[anc.id] + BEST_CHILD_WEIGHT * best \
                + w * mean
    if not rules.anchored and q:
        q_min, q_max = min(q.values()), max(q.values())
    if not rules.failed_as_zero:  # rf_gym 0.1 counted visits as subtree sizes, failures too
        visits = {i: tree.visits(i) for i in q}
    visits[ROOT] = len(tree) - 1 if rules.root_visits_are_sims else len(tree)
    return Statistics(q, visits, q_min, q_max)


def uct_scores(tree: SearchTree, parent: int, stats: Statistics, c: float,
               rules: Rules = RULES["rf-agent"]) -> dict[int, float]:
    """``(Q − Q_min)/(Q_max − Q_min) + c·sqrt(2 ln(N+1)/n) + c·softmax(self_verify)`` of the
    children that take part (failed ones too under the official rules, at self-verify −1)."""
    kids = [k for k in tree.children(parent) if k.id in stats.q]
    if not kids:
        return {}
    prior = softmax([k.self_verify if k.ok else FAILED_VERIFY for k in kids])
    span = stats.q_max - stats.q_min
    out = {}
    for kid, p in zip(kids, prior, strict=True):
        if rules.anchored:
            norm = (stats.q[kid.id] - stats.q_min) / (span + NORM_EPS)
        else:
            norm = (stats.q[kid.id] - stats.q_min) / span if span > 0 else 0.0
        explore = math.sqrt(2.0 * math.log(stats.visits[parent] + 1) / stats.visits[kid.id])
        out[kid.id] = norm + c * explore + c * float(p)
    return out


def select_leaf(tree: SearchTree, budget: int, max_depth: int = MAX_DEPTH,
                rules: Rules = RULES["rf-agent"], init_children: int = INIT_CHILDREN) -> int:
    """Descends from the root by UCT while the node has children and is above ``max_depth``
    (first child on ties)."""
    stats = replay(tree, budget, rules, init_children)
    c = exploration_constant(len(tree) - 1, budget)
    node = ROOT
    while tree[node].depth < max_depth:
        scores = uct_scores(tree, node, stats, c, rules)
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
    """RF-Agent (MCTS over LLM decisions) as an agent, following its official code.

    The root gets 6 ``init`` children; then each expansion selects a leaf by UCT (Q
    normalized by the running min/max of leaf scores anchored at 0, an exploration term with
    c falling linearly from 0.4 to 0.1 over the budget, and c times the softmax of the
    children's self-verify scores), descending while a node has children and is above depth
    16, and gives it 8 children: mutation of its mechanism ×2, of its parameters ×2,
    crossover ×2, path reasoning, different thought. Each child is backed up with its score
    (0 if it failed): ``Q ← (0.3 − 0.15 d) Q + 0.7 max child Q + 0.15 d mean`` up to the
    root, the mean being over the node's subtree. Failed children keep their place in UCT
    with self-verify −1, so a failed node can be selected and expanded (its code and error
    are what its children fix). The env picks crossover and different-thought partners with
    RF-Agent's rules. All children of an expansion are designed against the tree as it was
    when the expansion began (``context``), so the Gymnasium env (one child a step) and
    ``parallel_env`` (the children together) take the same decisions.

    Under its paper profile (``--profile paper``, :data:`rf_gym.search.profiles.PROFILES`
    ``rf-agent``) the meta-env retries as RF-Agent does (9 tries a node, the original prompt
    at tries 1, 4 and 7 and a fix prompt with the last failed code and its error in between,
    a crashed training retried too), aligns each trained thought and then self-verifies it
    after training against an imagined expert, and the LLM designer uses RF-Agent's prompt
    structure (numbered idea/code/result blocks, partners first and the acted-on node last,
    the path oldest first, the different-thought advice); a candidate is scored by the
    highest point of its training curve (``peak``).

    Remaining differences from the official code, all deliberate:

    - backups are replayed in node order; the official code backs a batch up in completion
      order, which is not reproducible;
    - the budget is exact: the last expansion is cut to the budget left, where the official
      loop finishes the batch (86 trainings for ``simulations: 80``);
    - self-verify rates the candidate's own code and aligned thought; the official call
      (a bug) reads the node before they are set, so a first success is rated on no code;
    - the score (the paper profile's ``peak``, as the official ``max(consecutive_successes)``)
      is read in the task's scaled range; a
      run's final best is re-evaluated by the lab on fresh seeds, as RF-Agent's ``num_eval``,
      at the task's default frames, as its ``test_max_iterations`` (the benchmark's length,
      whatever ``--frames-per-candidate`` the search used);
    - a training that hangs is stopped by the executor's time limit and not retried (the
      official code waits about 1000 s for a training to start, then gives the node up);
    - a reply without any code fails that attempt (the official code crashes the run);
    - when fewer than 2 candidates (crossover) or root subtrees (different thought) exist,
      those children become mechanism mutations (the official code never meets that case
      with 6 init children).

    Args:
        seed: Kept for the common API; the decisions are deterministic given the tree.
        operators: Operators the expansion may use (ablation); others become mechanism
            mutations.
        init_children: Children of the root.
        max_depth: Depth limit of selection.
        rule: ``"rf-agent"`` (the official rules, default) or ``"rf-gym-0.1"`` (rf_gym
            0.1's: Q normalized over the current ok Q values, failed children skipped, a
            children-mean backup, and another expansion order).
    """

    name = "mcts"
    paper_profile = "rf-agent"

    def __init__(self, seed: int | None = 0, operators: tuple[str, ...] = OPERATOR_NAMES,
                 init_children: int = INIT_CHILDREN, max_depth: int = MAX_DEPTH,
                 rule: str = "rf-agent") -> None:
        super().__init__(seed)
        unknown = set(operators) - set(OPERATOR_NAMES)
        if unknown or "mutation" not in operators:
            raise ValueError(f"operators must be a subset of {OPERATOR_NAMES} containing "
                             f"'mutation', got {operators}")
        if rule not in RULES:
            raise ValueError(f"rule must be one of {', '.join(RULES)}, got {rule!r}")
        self.operators = tuple(operators)
        self.init_children = init_children
        self.max_depth = max_depth
        self.rules = RULES[rule]

    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        budget = tree.capacity - 1
        parent, done = trailing_children(tree)
        width = self._width(parent)
        if done % width == 0:
            parent, done = select_leaf(tree, budget, self.max_depth, self.rules,
                                       self.init_children), 0
            width = self._width(parent)
        else:
            done %= width
        start = len(tree) - done
        ops = self.expansion_ops(tree, parent, start)
        count = min(slots, width - done, int(obs["budget_left"][0]))
        return [make_action(op, parent, tree.capacity, variant=variant, context=start)
                for op, variant in ops[done:done + count]]

    def _width(self, parent: int) -> int:
        return self.init_children if parent == ROOT else len(self.rules.expansion)

    def expansion_ops(self, tree: SearchTree, parent: int, start: int
                      ) -> list[tuple[str, str]]:
        """The expansion's (operator, variant) pairs, judged on the tree as it began."""
        if parent == ROOT:
            return [("init", "open")] * self.init_children
        prefix = tree.prefix(start)
        return [(op, variant) if op in self.operators and operator(op).is_legal(prefix, parent)
                else ("mutation", "mechanism") for op, variant in self.rules.expansion]

    def _params(self):
        return {"seed": self.seed, "operators": self.operators,
                "init_children": self.init_children, "max_depth": self.max_depth,
                "rule": self.rules.name}

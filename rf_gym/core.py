"""The search core shared by the Gymnasium and PettingZoo front ends.

It owns the tree, the designer and the executor; checks actions against the mask; resolves
partners the way RF-Agent does when an agent leaves them empty; asks the designer for
proposals one by one (deterministic order), sends the trainings to the executor together, and
adds the finished nodes in order.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

import envs
from rf_gym.designers.base import (
    MUTATION_VARIANTS,
    OPERATORS,
    Designer,
    DesignRequest,
    Proposal,
)
from rf_gym.executors import Executor, InlineExecutor, ProcessExecutor, TrainJob
from rf_gym.reward import RewardCodeError, compile_reward
from rf_gym.training import FeedbackOptions, PPOConfig, TrainingResult, build_feedback
from rf_gym.tree import DB_NAME, ROOT, Node, SearchTree, best_of

INIT, MUTATION, CROSSOVER, PATH_REASONING, DIFFERENT_THOUGHT = range(len(OPERATORS))
MAX_PARTNERS = 3
PATH_LENGTH = 4
ELITE_RANK_OFFSET = 2


class IllegalActionError(ValueError):
    """An action the mask forbids; the message says which part and why."""


@dataclasses.dataclass(frozen=True)
class Expansion:
    """A checked action: operator index, node id and the partner ids (possibly empty)."""

    operator: int
    node: int
    partners: tuple[int, ...] = ()


@dataclasses.dataclass
class _Draft:
    """A designed node waiting for its training (``job`` is None when it already failed)."""

    node: Node
    proposal: Proposal
    error: str | None
    job: TrainJob | None
    context: SearchTree
    start: float


def derive_seed(run_seed: int, node_id: int, stream: int) -> int:
    """A 32-bit seed for one node and one purpose, independent of evaluation order."""
    return int(np.random.SeedSequence([run_seed, node_id, stream]).generate_state(1)[0])


def make_designer(designer: str | Designer, **kwargs: Any) -> Designer:
    """A designer from a name (``"programmatic"``, ``"llm"``) or an instance."""
    if isinstance(designer, Designer):
        return designer
    from rf_gym import designers

    factories = {"programmatic": designers.ProgrammaticDesigner, "llm": designers.LLMDesigner}
    if designer not in factories:
        raise ValueError(f"unknown designer {designer!r}; choose one of {sorted(factories)} "
                         "or pass a Designer instance")
    return factories[designer](**kwargs)


def make_executor(executor: str | Executor | None, workers: int) -> Executor:
    """An executor from ``"process"``, ``"inline"``, an instance, or None (process)."""
    if isinstance(executor, Executor):
        return executor
    if executor in (None, "process"):
        return ProcessExecutor(workers=workers)
    if executor == "inline":
        return InlineExecutor()
    raise ValueError(f"unknown executor {executor!r}; choose 'process', 'inline' or pass an "
                     "Executor instance")


class SearchCore:
    """The meta-environment's state and transition, without any front-end API."""

    def __init__(self, task: str | envs.TaskSpec, designer: Designer, executor: Executor, *,
                 budget: int, frames_per_candidate: int | None = None,
                 run_dir: str | Path | None = None, ppo_config: PPOConfig | None = None,
                 self_verify: bool = True, thought_align: bool = True,
                 feedback: FeedbackOptions | None = None) -> None:
        if budget < 1:
            raise ValueError(f"budget must be >= 1, got {budget}")
        self.task = envs.make_task(task)
        self.designer = designer
        self.executor = executor
        self.budget = budget
        self.capacity = budget + 1
        self.frames = int(frames_per_candidate or self.task.default_frames)
        if frames_per_candidate is not None and frames_per_candidate < 1:
            raise ValueError(f"frames_per_candidate must be >= 1, got {frames_per_candidate}")
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.ppo_config = ppo_config
        self.use_self_verify = self_verify
        self.use_thought_align = thought_align
        self.feedback_options = feedback or FeedbackOptions()
        self.seed = 0
        self.tree = SearchTree(self.task.name, self.capacity)

    @classmethod
    def build(cls, task: str | envs.TaskSpec, designer: str | Designer,
              executor: str | Executor | None, workers: int,
              designer_kwargs: dict[str, Any] | None = None, **kwargs: Any) -> SearchCore:
        """A core from designer and executor names or instances (what the front ends take)."""
        return cls(task, make_designer(designer, **(designer_kwargs or {})),
                   make_executor(executor, workers), **kwargs)

    # ---------------------------------------------------------------- state
    def reset(self, seed: int, resume: bool = False) -> None:
        """Starts a new tree, or reloads the run folder's tree when ``resume`` is set."""
        self.seed = seed
        self.tree.close()
        path = None if self.run_dir is None else self.run_dir / DB_NAME
        if resume and path is not None and path.exists():
            self.tree = SearchTree.load(path)
            self._check_resume()
            return
        if path is not None and path.exists():
            path.unlink()
        meta = {"seed": seed, "budget": self.budget, "frames": self.frames,
                "designer": repr(self.designer)}
        self.tree = SearchTree(self.task.name, self.capacity, path, meta)

    def _check_resume(self) -> None:
        stored = self.tree.meta
        for key, mine in (("seed", self.seed), ("budget", self.budget), ("frames", self.frames)):
            if stored.get(key) != mine:
                raise ValueError(f"cannot resume {self.run_dir}: it was run with {key}="
                                 f"{stored.get(key)!r}, this run asks for {key}={mine!r}")

    def info(self, steps: int) -> dict[str, Any]:
        """The ``info`` entries both front ends share."""
        return {"tree": self.tree, "budget_left": self.budget_left,
                "best_scaled_score": self.tree.best_scaled_score(), "steps": steps}

    def render(self) -> str:
        return self.tree.render()

    def close(self) -> None:
        self.tree.close()
        self.executor.close()

    @property
    def budget_left(self) -> int:
        return self.capacity - len(self.tree)

    def action_mask(self) -> np.ndarray:
        """``int8 [5, N]``: which (operator, node) pairs are legal now."""
        mask = np.zeros((len(OPERATORS), self.capacity), np.int8)
        if self.budget_left <= 0:
            return mask
        mask[INIT, ROOT] = 1
        ok = [n.id for n in self.tree.ok_candidates()]
        mask[MUTATION, ok] = 1
        mask[PATH_REASONING, ok] = 1
        if len(ok) >= 2:
            mask[CROSSOVER, ok] = 1
        elsewhere = self.tree.with_other_ok_subtree()
        mask[DIFFERENT_THOUGHT, [i for i in ok if i in elsewhere]] = 1
        return mask

    def observation(self, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
        obs = self.tree.arrays()
        obs["budget_left"] = np.array([self.budget_left], np.int64)
        obs["action_mask"] = self.action_mask() if mask is None else mask
        return obs

    # --------------------------------------------------------------- checks
    def check(self, action: Any, mask: np.ndarray | None = None) -> Expansion:
        """Validates an action dict; raises :class:`IllegalActionError` naming the problem."""
        mask = self.action_mask() if mask is None else mask
        try:
            op, node = int(np.asarray(action["operator"])), int(np.asarray(action["node"]))
            partners = np.asarray(action.get("partners", np.zeros(self.capacity)), dtype=int)
        except (KeyError, TypeError, ValueError) as exc:
            raise IllegalActionError(
                f"action must be a dict with 'operator', 'node' and 'partners', got {action!r}"
            ) from exc
        if not 0 <= op < len(OPERATORS):
            raise IllegalActionError(f"operator {op} is out of range 0..{len(OPERATORS) - 1} "
                                     f"({', '.join(OPERATORS)})")
        name = OPERATORS[op]
        if self.budget_left <= 0:
            raise IllegalActionError("the budget is spent; no operator is legal")
        if not 0 <= node < self.capacity:
            raise IllegalActionError(f"node {node} is out of range 0..{self.capacity - 1}")
        if not mask[op, node]:
            raise IllegalActionError(f"{name} on node {node} is illegal: {self._why(op, node)}")
        return Expansion(op, node, self._check_partners(op, node, partners))

    def _why(self, op: int, node: int) -> str:
        if node >= len(self.tree):
            return f"node {node} does not exist yet (the tree has {len(self.tree)} nodes)"
        if op == INIT:
            return "init acts on the root (node 0) only"
        if node == ROOT:
            return f"{OPERATORS[op]} needs a candidate node, not the root"
        if not self.tree[node].ok:
            return f"node {node} failed ({self.tree[node].error}); only ok nodes can be used"
        if op == CROSSOVER:
            return "crossover needs at least two ok candidates"
        return "different_thought needs an ok candidate in another subtree of the root"

    def _check_partners(self, op: int, node: int, partners: np.ndarray) -> tuple[int, ...]:
        if op not in (CROSSOVER, DIFFERENT_THOUGHT):
            return ()
        if partners.shape != (self.capacity,):
            raise IllegalActionError(f"partners must have shape ({self.capacity},), "
                                     f"got {partners.shape}")
        chosen = tuple(int(i) for i in np.flatnonzero(partners))
        if len(chosen) > MAX_PARTNERS:
            raise IllegalActionError(f"{OPERATORS[op]} takes at most {MAX_PARTNERS} partners, "
                                     f"got {len(chosen)}")
        for pid in chosen:
            if pid == node or pid >= len(self.tree) or pid == ROOT or not self.tree[pid].ok:
                raise IllegalActionError(f"partner {pid} must be a finished, ok candidate "
                                         f"other than node {node}")
        return chosen

    # ------------------------------------------------------------- partners
    @staticmethod
    def _other_subtrees(node_id: int, tree: SearchTree) -> list[int]:
        """Best ok node of each root subtree other than the node's own."""
        mine = tree.top_ancestors()[node_id]
        best = (best_of(tree.subtree(c.id)) for c in tree.children(ROOT) if c.id != mine)
        return [b.id for b in best if b is not None]

    def choose_partners(self, exp: Expansion, new_id: int, context: SearchTree
                        ) -> tuple[int, ...]:
        """RF-Agent's partner choice for an empty ``partners``, seeded by the new node id."""
        if exp.partners or exp.operator not in (CROSSOVER, DIFFERENT_THOUGHT):
            return exp.partners
        rng = np.random.default_rng(derive_seed(self.seed, new_id, 1))
        if exp.operator == CROSSOVER:
            pool = [n.id for n in context.elites() if n.id != exp.node]
            weights = 1.0 / (np.arange(len(pool)) + ELITE_RANK_OFFSET)
        else:
            pool = self._other_subtrees(exp.node, context)
            weights = np.ones(len(pool))
        if not pool:
            return ()
        k = int(rng.integers(1, min(MAX_PARTNERS, len(pool)) + 1))
        picked = rng.choice(len(pool), size=k, replace=False, p=weights / weights.sum())
        return tuple(pool[i] for i in sorted(picked))

    def context_start(self, parent: int) -> int:
        """Nodes a new child of ``parent`` is designed against.

        The newest nodes that are already children of ``parent`` belong to the same open
        expansion, so they are left out: the children of one expansion then see the same
        tree whether they are made one per step or all at once.
        """
        start = len(self.tree)
        while start > 1 and self.tree[start - 1].parent == parent:
            start -= 1
        return start

    def parents_for(self, exp: Expansion, partners: tuple[int, ...]) -> list[Node]:
        node = self.tree[exp.node]
        if exp.operator == PATH_REASONING:
            path = [node, *self.tree.ancestors(exp.node)]
            return [n for n in path if n.id != ROOT][:PATH_LENGTH]
        return [node, *(self.tree[p] for p in partners)]

    def _variant(self, exp: Expansion, pending: list[dict[str, Any]]) -> str | None:
        """Mutations of one node alternate: mechanism, parameters, mechanism, ..."""
        if exp.operator != MUTATION:
            return None
        siblings = [*self.tree.children(exp.node), *(d.node for d in pending)]
        done = sum(1 for c in siblings if c.parent == exp.node and c.operator == "mutation")
        return MUTATION_VARIANTS[done % len(MUTATION_VARIANTS)]

    # ------------------------------------------------------------ expansion
    def expand(self, expansions: list[Expansion]) -> list[Node]:
        """Designs, trains (concurrently) and adds one node per expansion, in order."""
        drafts: list[_Draft] = []
        for exp in expansions:
            drafts.append(self._design(exp, len(self.tree) + len(drafts), drafts))
        return self._add_in_order(drafts)

    def _add_in_order(self, drafts: list[_Draft]) -> list[Node]:
        """Adds (and commits) each node as soon as it and every earlier one are finished."""
        trained = [i for i, d in enumerate(drafts) if d.job is not None]
        results: dict[int, TrainingResult] = {}
        nodes: list[Node] = []

        def flush() -> None:
            while len(nodes) < len(drafts):
                i = len(nodes)
                if drafts[i].job is not None and i not in results:
                    return
                nodes.append(self.tree.add(self._finish(drafts[i], results.get(i))))

        flush()
        for index, result in self.executor.run_iter([drafts[i].job for i in trained]):
            results[trained[index]] = result
            flush()
        return nodes

    def _design(self, exp: Expansion, node_id: int, pending: list[_Draft]) -> _Draft:
        start = time.perf_counter()
        context = self.tree.prefix(self.context_start(exp.node))
        partners = self.choose_partners(exp, node_id, context)
        request = DesignRequest(OPERATORS[exp.operator], self.parents_for(exp, partners),
                                self.task, derive_seed(self.seed, node_id, 0),
                                self._variant(exp, pending), node_id)
        proposal = self.designer.propose(request, context)
        components, error = self._compile(proposal)
        verify = 0.0
        if error is None and self.use_self_verify:
            verify, usage = self.designer.verify(proposal, request, context)
            proposal.usage = proposal.usage + usage
        node = Node(node_id, exp.node if exp.operator != INIT else ROOT, request.operator,
                    partners, thought=proposal.thought, code=proposal.code,
                    self_verify=float(np.clip(verify, -1, 1)), meta=dict(proposal.meta),
                    seed=derive_seed(self.seed, node_id, 2))
        if exp.operator == MUTATION:
            node.meta["variant"] = request.variant
        job = None if error else TrainJob(self.task.name, proposal.code, self.frames, node.seed,
                                          config=self.ppo_config, job_id=node_id,
                                          components=components)
        return _Draft(node, proposal, error, job, context, start)

    def _compile(self, proposal: Proposal) -> tuple[tuple[str, ...], str | None]:
        """Smoke-tests the code here, so invalid code never reaches a worker."""
        if proposal.error:
            return (), proposal.error
        try:
            program = compile_reward(proposal.code, self.task)
        except RewardCodeError as exc:
            return (), f"reward code rejected: {exc}"
        return program.component_names, None

    def _finish(self, draft: _Draft, result: TrainingResult | None) -> Node:
        node, usage = draft.node, draft.proposal.usage
        if result is None or not result.ok:
            node.status = "failed"
            node.error = draft.error or (result.error if result else "no result")
            node.feedback = f"The reward function failed, so no policy was scored.\n" \
                            f"Error: {node.error}"
        else:
            node.score, node.scaled_score = result.score, result.scaled_score
            node.frames = result.frames
            node.curves = {k: [list(p) for p in v] for k, v in result.curves.items()}
            node.feedback = build_feedback(result, self.feedback_options)
            if self.use_thought_align:
                node.thought, extra = self.designer.align(node, self.task, draft.context)
                usage = usage + extra
        node.prompt_tokens, node.completion_tokens = usage.prompt_tokens, usage.completion_tokens
        node.cost = usage.cost
        node.wall_time = time.perf_counter() - draft.start
        return node


def node_record(node: Node) -> dict[str, Any]:
    """The ``info`` record of a new node (its wall time stays on the node: info is
    deterministic for a seed)."""
    return {"id": node.id, "operator": node.operator, "parent": node.parent,
            "partners": list(node.partners), "thought": node.thought, "code": node.code,
            "score": node.score, "scaled_score": node.scaled_score, "status": node.status,
            "feedback": node.feedback, "error": node.error, "tokens": node.tokens,
            "cost": node.cost, "frames": node.frames}

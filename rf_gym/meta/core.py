"""The search core shared by the Gymnasium and PettingZoo front ends.

It owns the tree, the designer and the executor; checks actions against the mask; resolves
partners the way RF-Agent does when an agent leaves them empty; asks the designer for
proposals one by one (deterministic order), sends the trainings to the executor together, and
adds the finished nodes in order, each as soon as it and every earlier one are done.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import envs
from rf_gym.designers import Attempt, Designer, DesignRequest, Proposal, Usage
from rf_gym.executors.base import Executor, TrainJob
from rf_gym.meta.actions import CheckedAction, check_action
from rf_gym.meta.config import ConfigError, SearchConfig
from rf_gym.meta.intensify import race_challengers
from rf_gym.meta.parts import check_picklable, make_designer, make_executor, make_task, name_of
from rf_gym.reward import RewardCodeError, start_compile
from rf_gym.search import operators as ops
from rf_gym.search.profiles import describe_difference, stored_profile
from rf_gym.search.scoring import rescore
from rf_gym.search.seeding import derive_seed, training_seeds
from rf_gym.search.tree import DB_NAME, ROOT, Node, SearchTree, UnwrittenTree
from rf_gym.training import TrainingResult, build_feedback, failure_feedback, numerics
from rf_gym.training.pruning import checkpoint_scores
from rf_gym.training.trainer import fit_config


@dataclasses.dataclass
class _Draft:
    """A designed node waiting for its training (``job`` is None when it already failed),
    with what a retry of it needs: its request and its attempts so far."""

    node: Node
    proposal: Proposal
    error: str | None
    failure: str | None
    job: TrainJob | None
    context: SearchTree
    start: float
    request: DesignRequest
    usage: Usage = dataclasses.field(default_factory=Usage)


TRAINING_RETRIED = ("reward_runtime", "training", "memory", "worker")
"""Failures of a training that a profile with ``retry_training`` designs again: whatever
crashed it, as RF-Agent retries (a training past its time limit is not retried)."""

OBJECT_OPTIONS: dict[str, type] = {"task": envs.TaskSpec, "designer": Designer,
                                   "executor": Executor}
"""Options a front end also takes as objects: a task spec, a designer, an executor."""


class SearchCore:
    """The meta-environment's state and transition, without any front-end API.

    Build it with :meth:`build`, from a :class:`~rf_gym.meta.config.SearchConfig` and/or its
    fields as keyword arguments.
    """

    def __init__(self, config: SearchConfig, task: envs.TaskSpec, designer: Designer,
                 executor: Executor) -> None:
        self.config, self.task, self.designer, self.executor = config, task, designer, executor
        self.budget = config.budget
        self.capacity = config.budget + 1
        self.frames_per_candidate = task.frames(config.frames_per_candidate)
        self.run_dir = config.run_dir
        self.seed = 0
        self.profile = config.search_profile
        self.tree = SearchTree(task.name, self.capacity)
        self._mask: tuple[SearchTree, int, np.ndarray] | None = None
        if executor.needs_pickling:
            check_picklable(task)

    @classmethod
    def build(cls, config: SearchConfig | None = None, *, default_workers: int = 1,
              **options: Any) -> SearchCore:
        """A core from a config and/or options; ``task``, ``designer`` and ``executor`` may
        be names or objects (a :class:`~envs.TaskSpec`, a Designer, an Executor).

        Raises:
            ConfigError: an unknown option, or a value that is not allowed.
        """
        objects = {}
        for key, kind in OBJECT_OPTIONS.items():
            value = options.get(key)
            if value is None or isinstance(value, str):
                continue
            if not isinstance(value, kind):
                raise ConfigError(f"invalid option {key}={value!r}: must be a name or a "
                                  f"{kind.__name__}")
            objects[key] = value
            options[key] = name_of(value)
        config = config or SearchConfig()
        if options:
            config = config.replace(**options)
        task = objects.get("task") or make_task(config.task)
        designer = objects.get("designer") or make_designer(config)
        executor = objects.get("executor") or make_executor(config, default_workers)
        return cls(config, task, designer, executor)

    # ---------------------------------------------------------------- state
    def reset(self, seed: int, resume: bool = False) -> None:
        """Starts a new tree, or reloads the run folder's tree when ``resume`` is set."""
        self.seed = seed
        self.tree.close()
        self._mask = None  # it holds the closed tree
        path = None if self.run_dir is None else self.run_dir / DB_NAME
        if resume and path is not None and path.exists():
            try:
                self.tree = SearchTree.load(path)
            except UnwrittenTree:
                pass  # killed before its root was written: nothing to continue, start afresh
            else:
                self._check_resume()
                return
        if path is not None and path.exists():
            path.unlink()
        settings = {"seed": seed, "budget": self.budget,
                    "frames_per_candidate": self.frames_per_candidate,
                    "seeds_per_candidate": self.config.seeds_per_candidate,
                    "intensify": self.config.intensify,
                    "profile": self.profile.to_dict(), "score": self.config.score_kind,
                    "score_range": list(self.task.score_range),
                    "designer": repr(self.designer), "numerics": self.numerics}
        if self.executor.simulated:
            settings["simulated"] = self.executor.simulated
        self.tree = SearchTree(self.task.name, self.capacity, path, settings)

    def seeds_for(self, n: int) -> list[int]:
        """The run's first ``n`` training seeds (:func:`training_seeds`)."""
        return training_seeds(self.seed, n)

    @property
    def numerics(self) -> dict[str, str]:
        """How float kernels are chosen in the trainings and in this (the search's)
        process: ``pinned`` (the same on any x86-64 machine) or ``native``."""
        return {"trainings": self.executor.numerics, "search": numerics.mode()}

    def _check_resume(self) -> None:
        stored = self.tree.settings
        if "frames" in stored:  # the key's name before frames_per_candidate
            stored.setdefault("frames_per_candidate", stored.pop("frames"))
        stored.setdefault("seeds_per_candidate", 1)  # trees written before seeds were kept
        stored.setdefault("intensify", False)
        stored.setdefault("score", "final")  # trees written before scores had a kind
        stored["profile"] = stored_profile(stored.get("profile"))  # and before profiles
        for key, mine in (("seed", self.seed), ("budget", self.budget),
                          ("frames_per_candidate", self.frames_per_candidate),
                          ("seeds_per_candidate", self.config.seeds_per_candidate),
                          ("intensify", self.config.intensify), ("score", self.config.score_kind),
                          ("profile", self.profile.to_dict())):
            if stored.get(key) != mine:
                if key == "profile":
                    was, now = describe_difference(stored[key], mine)
                    raise ValueError(f"cannot resume {self.run_dir}: it was run with the "
                                     f"profile {was}, this run asks for {now}")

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
        """``int8 [5, N]``: which (operator, node) pairs are legal now (a fresh array).

        Legality depends only on the nodes, which are only ever appended, so the mask is
        kept per tree and size (a step reads it before acting and again to observe)."""
        kept = self._mask
        if kept is None or kept[0] is not self.tree or kept[1] != len(self.tree):
            mask = np.zeros((len(ops.OPERATORS), self.capacity), np.int8)
            if self.budget_left > 0:
                for op in ops.OPERATORS:
                    mask[op.index, op.legal_nodes(self.tree)] = 1
            kept = self._mask = (self.tree, len(self.tree), mask)
        return kept[2].copy()

    def observation(self, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
        obs = self.tree.arrays(ops.OPERATOR_INDEX)
        obs["budget_left"] = np.array([self.budget_left], np.int64)
        obs["action_mask"] = self.action_mask() if mask is None else mask
        return obs

    # --------------------------------------------------------------- checks
    def check(self, action: Any, mask: np.ndarray | None = None) -> CheckedAction:
        """Validates an action dict; raises :class:`IllegalActionError` naming the problem."""
        return check_action(action, self.tree, self.capacity, self.budget_left,
                            self.action_mask() if mask is None else mask)

    # ------------------------------------------------------------- partners
    def choose_partners(self, action: CheckedAction, new_id: int, context: SearchTree
                        ) -> tuple[int, ...]:
        """RF-Agent's partner choice for an empty ``partners``, seeded by the new node id."""
        if action.partners or not action.operator.takes_partners:
            return action.partners
        rng = np.random.default_rng(derive_seed(self.seed, new_id, 1))
        return action.operator.choose_partners(context, action.node, rng)

    # ---------------------------------------------------------- transition
    def apply(self, actions: list[CheckedAction]) -> list[Node]:
        """Designs, trains (concurrently) and adds one node per action, in order."""
        drafts: list[_Draft] = []
        for action in actions:
            drafts.append(self._design(action, len(self.tree) + len(drafts)))
        nodes = self._add_in_order(drafts)
        if self.config.intensify:
            race_challengers(self, nodes)
        return nodes

    def _add_in_order(self, drafts: list[_Draft]) -> list[Node]:
        """Adds (and commits) each node as soon as it and every earlier one are finished.
        A training that fails is designed and trained again, in rounds, while the profile's
        retry policy allows it (each round trains its retries together)."""
        results: dict[int, TrainingResult] = {}
        nodes: list[Node] = []

        def flush() -> None:
            while len(nodes) < len(drafts):
                i = len(nodes)
                if drafts[i].job is not None and i not in results:
                    return
                nodes.append(self.tree.add(self._finish(drafts[i], results.get(i))))

        flush()
        pending = [i for i, d in enumerate(drafts) if d.job is not None]
        while pending:
            retries: dict[int, TrainingResult] = {}
            for index, result in self.executor.run_iter([drafts[i].job for i in pending]):
                i = pending[index]
                if self._retry_training(drafts[i], result):
                    retries[i] = result
                else:
                    results[i] = result
                flush()
            for i in sorted(retries):
                drafts[i] = self._retry(drafts[i], retries[i])
            pending = [i for i in sorted(retries) if drafts[i].job is not None]
            flush()
        return nodes

    def _retry_training(self, draft: _Draft, result: TrainingResult) -> bool:
        """The training failed on the reward and the policy allows another attempt."""
        used = draft.request.attempt + draft.proposal.attempts
        return (not result.ok and self.profile.retry.retry_training
                and result.failure in TRAINING_RETRIED and used < self.profile.retry.attempts)

    def _retry(self, draft: _Draft, result: TrainingResult) -> _Draft:
        """The draft designed again after its training failed with ``result``."""
        failed = draft.request.failed + draft.proposal.failed + (
            Attempt(draft.proposal.reply, draft.proposal.code, f"the training failed: "
                    f"{result.error}"),)
        request = dataclasses.replace(draft.request, failed=failed)
        return self._attempt(request, draft.node, draft.context, draft.start,
                             draft.usage + draft.proposal.usage)

    def _design(self, action: CheckedAction, node_id: int) -> _Draft:
        start = time.perf_counter()
        op, variant = action.operator, action.variant
        context = self.tree.prefix(action.context or len(self.tree))
        partners = self.choose_partners(action, node_id, context)
        parents = op.design_parents(self.tree, action.node, partners)
        request = DesignRequest(op.name, parents, self.task, derive_seed(self.seed, node_id, 0),
                                variant, node_id, self.profile, feedback=self.config.feedback)
        seeds = self.seeds_for(self.config.seeds_per_candidate)
        return self._attempt(request, Node(node_id, action.node if op is not ops.INIT else ROOT,
                                           op.name, partners, variant=variant, seed=seeds[0],
                                           seeds=seeds), context, start, Usage())

    def _attempt(self, request: DesignRequest, node: Node, context: SearchTree,
                 start: float, spent: Usage) -> _Draft:
        """Designs the node from ``request`` (the attempts so far in it), compiling and
        smoke-testing the code, and designs again on a rejected code while the policy
        allows; ``spent`` is the usage of the earlier attempts."""
        while True:
            proposal = self.designer.propose(request, context)
            compiled, testing = self._start_compile(proposal)
            verify, usage = 0.0, Usage()
            before = self.profile.self_verify == "before"
            early = testing and before and self.designer.verify_is_local
            try:
                if early:  # while the smoke test runs in its child
                    verify, usage = self.designer.verify(proposal, request, context)
            finally:
                components, error, failure = compiled()
            used = request.attempt + proposal.attempts
            if error is None or proposal.error or used >= self.profile.retry.attempts:
                break
            spent = spent + proposal.usage + usage
            request = dataclasses.replace(request, failed=request.failed + proposal.failed + (
                Attempt(proposal.reply, proposal.code, error),))
        if error is None and before and not early:
            verify, usage = self.designer.verify(proposal, request, context)
        spent = spent + usage  # a rating of code that then failed is spent, and dropped
        if error is not None:
            verify = 0.0
        node = dataclasses.replace(node, thought=proposal.thought, code=proposal.code,
                                   self_verify=float(np.clip(verify, -1, 1)),
                                   designer_data={**proposal.designer_data,
                                                  "attempts": used})
        seeds = node.seeds
        job = None if error else TrainJob(
            self.task, proposal.code, self.frames_per_candidate, seeds[0],
            config=self.config.ppo, job_id=node.id, components=components,
            seeds=tuple(seeds) if len(seeds) > 1 else (), **self._pruning())
        return _Draft(node, proposal, error, failure, job, context, start, request, spent)

    def _pruning(self) -> dict[str, tuple]:
        """The pruner's checkpoints, and the thresholds the committed candidates set."""
        pruner = self.config.make_pruner()
        if pruner is None:
            return {}
        batch = fit_config(self.config.ppo, self.frames_per_candidate).frames_per_batch
        checkpoints = pruner.checkpoint_frames(self.frames_per_candidate, batch)
        history = (checkpoint_scores(n.curves) for n in self.tree.candidates if n.ok)
        return {"checkpoint_frames": checkpoints,
                "prune_below": pruner.thresholds(checkpoints, history)}

    def _start_compile(self, proposal: Proposal
                       ) -> tuple[Callable[[], tuple[tuple[str, ...], str | None, str | None]],
                                  bool]:
        """Compiles the code and starts its smoke test here, so invalid code never reaches a
        worker. Returns a function that waits for the test and gives the component names,
        or the error and what failed; and whether a test is under way (False when the code
        was refused before one)."""
        if proposal.error:
            return (lambda: ((), proposal.error, "designer")), False
        try:
            finish = start_compile(proposal.code, self.task)
        except RewardCodeError as exc:
            rejected = f"reward code rejected: {exc}"
            return (lambda: ((), rejected, "reward_code")), False
        except Exception as exc:  # noqa: BLE001 - the sandbox's own fault must not end a search
            rejected = f"reward code rejected: the sandbox failed on it ({exc!r})"
            return (lambda: ((), rejected, "reward_code")), False
        self.executor.prepare(self.task.name, proposal.code)

        def wait() -> tuple[tuple[str, ...], str | None, str | None]:
            try:
                return finish().component_names, None, None
            except RewardCodeError as exc:
                return (), f"reward code rejected: {exc}", "reward_code"

        return wait, True

    def _finish(self, draft: _Draft, result: TrainingResult | None) -> Node:
        """The finished node: the draft's design with its training's outcome, built once
        (then its thought aligned and its rating made, where the profile runs them)."""
        usage = draft.usage + draft.proposal.usage
        if result is None or not result.ok:
            error = draft.error or (result.error if result else "no result")
            failure = draft.failure or (result.failure if result else "training")
            node = dataclasses.replace(
                draft.node, status="failed", error=error, failure=failure,
                feedback=failure_feedback(failure, error),  # RF-Agent rates it -1:
                self_verify=-1.0 if self.profile.self_verify == "after" else draft.node.self_verify)
        else:
            result = rescore(result, self.config.score_kind, self.task.scale_score)
            feedback = build_feedback(result, self.config.feedback)
            node = dataclasses.replace(
                draft.node, status="pruned" if result.pruned is not None else "ok",
                score=result.score, scaled_score=result.scaled_score, seeds=list(result.seeds),
                seed_scores=result.scores_by_seed(), score_se=result.score_se,
                score_kind=self.config.score_kind, frames=result.frames,
                curves={k: [list(p) for p in v] for k, v in result.curves.items()},
                feedback=f"{self.executor.simulated}\n{feedback}" if self.executor.simulated
                else feedback)
            if self.profile.thought_align:
                thought, extra = self.designer.align(node, self.task, draft.context,
                                                     draft.request)
                node, usage = dataclasses.replace(node, thought=thought), usage + extra
            if self.profile.self_verify == "after":  # RF-Agent: after training and align
                verify, extra = self.designer.verify(draft.proposal, draft.request,
                                                     draft.context, trained=node)
                node = dataclasses.replace(node, self_verify=float(np.clip(verify, -1, 1)))
                usage = usage + extra
        return dataclasses.replace(node, prompt_tokens=usage.prompt_tokens,
                                   completion_tokens=usage.completion_tokens, cost=usage.cost,
                                   wall_time=time.perf_counter() - draft.start)

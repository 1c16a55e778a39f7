"""A candidate's lifecycle: design → compile → train → finish, each one step of its own.

This is the body of RF-Agent's loop (its Figure 2) for the nodes of one meta-step:

1. :meth:`Lifecycle.design` asks the designer for a thought and a reward code, starts the
   code's compile and smoke test (a :class:`Compilation`, so a local self-verify can rate the
   code meanwhile) and asks again while the code is rejected and the profile's
   :class:`~rf_gym.search.profiles.RetryPolicy` allows it;
2. :meth:`Lifecycle.train` sends the trainings of all the step's candidates to the executor
   together, designs again (in rounds) those whose training failed where the policy retries
   trainings, and commits each finished node as soon as it and every earlier one are done;
3. :meth:`Lifecycle.finish` builds the node once from its design and its training's outcome,
   then aligns its thought and rates it where the profile runs those features;
4. with intensification, :func:`~rf_gym.meta.intensify.race_challengers` then races the new
   nodes, training more seeds through :meth:`Lifecycle.train_more_seeds`.

Nodes are immutable: every step returns a new one (``dataclasses.replace``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

import envs
from rf_gym.designers import Designer, DesignRequest, Proposal, Usage
from rf_gym.executors.base import Executor, TrainJob
from rf_gym.meta.config import SearchConfig
from rf_gym.reward import PendingCompile, RewardCodeError, start_compile
from rf_gym.search.scoring import rescore
from rf_gym.search.tree import Node, SearchTree
from rf_gym.training import TrainingResult, build_feedback, failure_feedback
from rf_gym.training.plan import TrainingPlan
from rf_gym.training.pruning import checkpoint_scores
from rf_gym.training.result import standard_error


@dataclasses.dataclass(frozen=True)
class Compiled:
    """A code's compile and smoke test, finished: the reward's component names, or the error
    and what failed (``designer``: no code came; ``reward_code``: the code was refused)."""

    components: tuple[str, ...] = ()
    error: str | None = None
    failure: str | None = None


class Compilation:
    """A reward code's compile, done here, and its smoke test, under way in the sandbox's
    child: a handle whose :meth:`result` waits for the test (and may be called again)."""

    def __init__(self, outcome: Compiled | None = None,
                 pending: PendingCompile | None = None) -> None:
        self._outcome, self._pending = outcome, pending

    @classmethod
    def start(cls, proposal: Proposal, task: envs.TaskSpec, executor: Executor) -> Compilation:
        """Compiles the proposal's code and starts its smoke test, so that invalid code never
        reaches a worker; a code refused at once gives a finished handle."""
        if proposal.error:
            return cls(Compiled(error=proposal.error, failure="designer"))
        try:
            pending = start_compile(proposal.code, task)
        except RewardCodeError as exc:
            return cls(Compiled(error=f"reward code rejected: {exc}", failure="reward_code"))
        except Exception as exc:  # noqa: BLE001 - the sandbox's own fault must not end a search
            return cls(Compiled(error=f"reward code rejected: the sandbox failed on it "
                                      f"({exc!r})", failure="reward_code"))
        executor.prepare(task.name, proposal.code)
        return cls(pending=pending)

    @property
    def testing(self) -> bool:
        """A smoke test is under way (False when the code was refused before one)."""
        return self._outcome is None

    def result(self) -> Compiled:
        if self._outcome is None:
            try:
                self._outcome = Compiled(self._pending.result().component_names)
            except RewardCodeError as exc:
                self._outcome = Compiled(error=f"reward code rejected: {exc}",
                                         failure="reward_code")
        return self._outcome


@dataclasses.dataclass(frozen=True)
class Candidate:
    """A designed node on its way into the tree.

    Attributes:
        node: The node as designed (thought, code, self-verify, seeds), without an outcome.
        request: The request its last attempt answered (with the failed attempts before it).
        proposal: The designer's last proposal.
        compiled: Its code's compile and smoke test.
        job: Its training, or None when it failed before one.
        view: The tree prefix it was designed from.
        start: When its design began (``time.perf_counter``).
        usage: Tokens and cost of its earlier attempts and ratings.
    """

    node: Node
    request: DesignRequest
    proposal: Proposal
    compiled: Compiled
    job: TrainJob | None
    view: SearchTree
    start: float
    usage: Usage = dataclasses.field(default_factory=Usage)


class Lifecycle:
    """The steps of one search's candidates: its task, designer, executor and settings."""

    def __init__(self, config: SearchConfig, task: envs.TaskSpec, designer: Designer,
                 executor: Executor) -> None:
        self.config, self.task, self.designer, self.executor = config, task, designer, executor
        self.profile = config.search_profile
        self.frames_per_candidate = task.frames(config.frames_per_candidate)
        """The frames a candidate asks for (the tree's setting)."""
        self.plan = TrainingPlan(self.frames_per_candidate, ppo=config.ppo).for_task(task)
        """Every candidate's training, resolved once (its seeds are the node's)."""

    # ---------------------------------------------------------------- design
    def design(self, request: DesignRequest, node: Node, view: SearchTree,
               history: Iterable[Node], usage: Usage | None = None,
               start: float | None = None) -> Candidate:
        """Designs ``node`` from ``request``, compiling and smoke-testing the code, and designs
        again on a rejected code while the retry policy allows. ``history``: the committed
        nodes (the pruner's thresholds); ``usage``: what earlier attempts spent."""
        start = time.perf_counter() if start is None else start
        spent, before = usage or Usage(), self.profile.self_verify == "before"
        while True:
            proposal = self.designer.propose(request, view)
            compilation = Compilation.start(proposal, self.task, self.executor)
            early = compilation.testing and before and self.designer.verify_is_local
            verify, rating = 0.0, Usage()
            try:
                if early:  # while the smoke test runs in its child
                    verify, rating = self.designer.verify(proposal, request, view)
            finally:
                compiled = compilation.result()
            used = request.attempt + proposal.attempts
            if compiled.error is None or proposal.error or not self.profile.retry.redesigns(used):
                break
            spent = spent + proposal.usage + rating
            request = request.after_failure(proposal, compiled.error)
        if compiled.error is None and before and not early:
            verify, rating = self.designer.verify(proposal, request, view)
        spent = spent + rating  # a rating of code that then failed is spent, and dropped
        node = dataclasses.replace(
            node, thought=proposal.thought, code=proposal.code,
            self_verify=0.0 if compiled.error else float(np.clip(verify, -1, 1)),
            designer_data={**proposal.designer_data, "attempts": used})
        job = None if compiled.error else self._job(node, compiled.components, history)
        return Candidate(node, request, proposal, compiled, job, view, start, spent)

    def _job(self, node: Node, components: tuple[str, ...], history: Iterable[Node]
             ) -> TrainJob:
        plan = self._pruning(self.plan.with_seeds(node.seeds), history)
        return TrainJob(self.task, node.code, plan, job_id=node.id, components=components)

    def _pruning(self, plan: TrainingPlan, history: Iterable[Node]) -> TrainingPlan:
        """``plan`` with the pruner's checkpoints, and the thresholds the committed
        candidates set."""
        pruner = self.config.make_pruner()
        if pruner is None:
            return plan
        checkpoints = pruner.checkpoint_frames(self.frames_per_candidate, plan.frames_per_batch)
        scores = (checkpoint_scores(n.curves) for n in history if n.ok)
        return dataclasses.replace(plan, checkpoint_frames=checkpoints,
                                   prune_below=pruner.thresholds(checkpoints, scores))

    # ----------------------------------------------------------------- train
    def train(self, candidates: Sequence[Candidate], commit: Callable[[Node], Node],
              history: Iterable[Node]) -> list[Node]:
        """Trains the candidates together and commits each finished node, in order, as soon
        as it and every earlier one are done; returns the committed nodes. A training that
        fails is designed and trained again, in rounds, while the retry policy allows it
        (each round trains its retries together)."""
        candidates = list(candidates)
        results: dict[int, TrainingResult] = {}
        nodes: list[Node] = []

        def commit_ready() -> None:
            while len(nodes) < len(candidates):
                i = len(nodes)
                if candidates[i].job is not None and i not in results:
                    return
                nodes.append(commit(self.finish(candidates[i], results.get(i))))

        commit_ready()
        pending = [i for i, c in enumerate(candidates) if c.job is not None]
        while pending:
            failed: dict[int, TrainingResult] = {}
            for index, result in self.executor.run_iter([candidates[i].job for i in pending]):
                i = pending[index]
                if self._retrains(candidates[i], result):
                    failed[i] = result
                else:
                    results[i] = result
                commit_ready()
            for i in sorted(failed):
                candidates[i] = self.redesign(candidates[i], failed[i], history)
            pending = [i for i in sorted(failed) if candidates[i].job is not None]
            commit_ready()
        return nodes

    def _retrains(self, candidate: Candidate, result: TrainingResult) -> bool:
        used = candidate.request.attempt + candidate.proposal.attempts
        return not result.ok and self.profile.retry.retrains(result.failure, used)

    def redesign(self, candidate: Candidate, result: TrainingResult, history: Iterable[Node]
                 ) -> Candidate:
        """The candidate designed again after its training failed with ``result``."""
        request = candidate.request.after_failure(candidate.proposal,
                                                  f"the training failed: {result.error}")
        return self.design(request, candidate.node, candidate.view, history,
                           candidate.usage + candidate.proposal.usage, candidate.start)

    # ---------------------------------------------------------------- finish
    def finish(self, candidate: Candidate, result: TrainingResult | None) -> Node:
        """The finished node: the design with its training's outcome, built once (then its
        thought aligned and its rating made, where the profile runs them)."""
        usage = candidate.usage + candidate.proposal.usage
        if result is None or not result.ok:
            node = self._failed(candidate, result)
        else:
            node = self._trained(candidate, rescore(result, self.config.score_kind,
                                                    self.task.scale_score))
            if self.profile.thought_align:
                thought, extra = self.designer.align(node, self.task, candidate.view,
                                                     candidate.request)
                node, usage = dataclasses.replace(node, thought=thought), usage + extra
            if self.profile.self_verify == "after":  # RF-Agent: after training and align
                verify, extra = self.designer.verify(candidate.proposal, candidate.request,
                                                     candidate.view, trained=node)
                node = dataclasses.replace(node, self_verify=float(np.clip(verify, -1, 1)))
                usage = usage + extra
        return dataclasses.replace(node, prompt_tokens=usage.prompt_tokens,
                                   completion_tokens=usage.completion_tokens, cost=usage.cost,
                                   wall_time=time.perf_counter() - candidate.start)

    def _failed(self, candidate: Candidate, result: TrainingResult | None) -> Node:
        compiled = candidate.compiled
        error = compiled.error or (result.error if result else "no result")
        failure = compiled.failure or (result.failure if result else "training")
        verify = -1.0 if self.profile.self_verify == "after" else candidate.node.self_verify
        return dataclasses.replace(  # RF-Agent rates a failed candidate -1
            candidate.node, status="failed", error=error, failure=failure,
            feedback=failure_feedback(failure, error), self_verify=verify)

    def _trained(self, candidate: Candidate, result: TrainingResult) -> Node:
        feedback = build_feedback(result, self.config.feedback)
        simulated = self.executor.simulated
        return dataclasses.replace(
            candidate.node, status="pruned" if result.pruned is not None else "ok",
            score=result.score, scaled_score=result.scaled_score, seeds=list(result.seeds),
            seed_scores=result.scores_by_seed(), score_se=result.score_se,
            score_kind=self.config.score_kind, frames=result.frames,
            curves={k: [list(p) for p in v] for k, v in result.curves.items()},
            feedback=f"{simulated}\n{feedback}" if simulated else feedback)

    # ------------------------------------------------------------------ race
    def train_more_seeds(self, node: Node, seeds: Sequence[int]) -> Node | None:
        """``node`` trained on ``seeds`` too, their scores folded into its score (a new
        node); None when the training failed."""
        components = tuple(name.split("/", 1)[1] for name in node.curves
                           if name.startswith("component/"))
        job = TrainJob(self.task, node.code, self.plan.with_seeds(seeds), job_id=node.id,
                       components=components)
        result = rescore(self.executor.run([job])[0], self.config.score_kind,
                         self.task.scale_score)
        if not result.ok:
            return None
        seed_scores = list(node.seed_scores) + [r.score for r in result.per_seed()]
        score = float(np.mean(seed_scores))
        return dataclasses.replace(
            node, seeds=list(node.seeds) + [r.seed for r in result.per_seed()],
            seed_scores=seed_scores, score=score, scaled_score=self.task.scale_score(score),
            score_se=standard_error(seed_scores), wall_time=node.wall_time + result.wall_time)

"""The search core shared by the Gymnasium and PettingZoo front ends: one meta-step.

:meth:`SearchCore.step` is the whole of it, RF-Agent's loop (its Figure 2) for one step:

1. check each slot's action against the action mask (an illegal one trains nothing, or
   raises with ``strict``) and fill in empty partners the way RF-Agent chooses them;
2. design, compile, train and finish one candidate per legal action
   (:class:`~rf_gym.meta.lifecycle.Lifecycle`: proposals one by one in slot order, the
   trainings together, each node committed as soon as it and every earlier one are done);
3. race the new nodes against the incumbent, with intensification
   (:mod:`~rf_gym.meta.intensify`);
4. pay each slot the gain in the best scaled score its node brought, and end the episode
   when the budget is spent (terminated) or after ``max_steps`` steps (truncated).

The front ends deliver its :class:`StepOutcome` in their own API's shapes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

import envs
from rf_gym.designers import Designer, DesignRequest
from rf_gym.executors.base import Executor
from rf_gym.meta.actions import CheckedAction, IllegalActionError, check_action
from rf_gym.meta.config import ConfigError, EpisodeConfig, RuntimeConfig, SearchConfig, parts_of
from rf_gym.meta.factories import check_picklable, make_designer, make_executor, make_task, name_of
from rf_gym.meta.intensify import race_challengers
from rf_gym.meta.lifecycle import Lifecycle
from rf_gym.search import operators as ops
from rf_gym.search.profiles import describe_difference
from rf_gym.search.seeding import derive_seed, training_seeds
from rf_gym.search.tree import DB_NAME, ROOT, Node, SearchTree, UnwrittenTree, best_of
from rf_gym.training import numerics


@dataclasses.dataclass(frozen=True)
class StepOutcome:
    """One meta-step's result, per slot (agent name): the node each legal action added, the
    slot's reward, why an action was illegal; and whether the episode ended."""

    nodes: dict[str, Node]
    rewards: dict[str, float]
    illegal: dict[str, str]
    terminated: bool
    truncated: bool


OBJECT_OPTIONS: dict[str, type] = {"task": envs.TaskSpec, "designer": Designer,
                                   "executor": Executor}
"""Options a front end also takes as objects: a task spec, a designer, an executor."""


class SearchCore:
    """The meta-environment's state and transition, without any front-end API.

    Build it with :meth:`build`, from the option parts (:mod:`rf_gym.meta.config`) and/or
    their fields as keyword arguments.
    """

    def __init__(self, config: SearchConfig, runtime: RuntimeConfig, episode: EpisodeConfig,
                 task: envs.TaskSpec, designer: Designer, executor: Executor) -> None:
        self.config, self.runtime, self.episode = config, runtime, episode
        self.task, self.designer, self.executor = task, designer, executor
        self.lifecycle = Lifecycle(config, task, designer, executor)
        self.budget = config.budget
        self.capacity = config.budget + 1
        self.frames_per_candidate = self.lifecycle.frames_per_candidate
        self.max_steps = episode.steps_limit(config.budget)
        self.steps = 0
        self.run_dir = runtime.run_dir
        self.seed = 0
        self.profile = config.search_profile
        self.tree = SearchTree(task.name, self.capacity)
        self._mask: tuple[SearchTree, int, np.ndarray] | None = None
        if executor.needs_pickling:
            check_picklable(task)

    @classmethod
    def build(cls, config: SearchConfig | None = None, *, runtime: RuntimeConfig | None = None,
              episode: EpisodeConfig | None = None, default_workers: int = 1,
              **options: Any) -> SearchCore:
        """A core from the option parts and/or their fields as keyword arguments (each sent
        to the part that declares it); ``task``, ``designer`` and ``executor`` may be names
        or objects (a :class:`~envs.TaskSpec`, a Designer, an Executor).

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
        config, runtime, episode = parts_of(
            {SearchConfig: config, RuntimeConfig: runtime, EpisodeConfig: episode}, options)
        task = objects.get("task") or make_task(config.task)
        designer = objects.get("designer") or make_designer(config, runtime)
        executor = objects.get("executor") or make_executor(runtime, config.task,
                                                            default_workers)
        return cls(config, runtime, episode, task, designer, executor)

    # ---------------------------------------------------------------- state
    def reset(self, seed: int, resume: bool = False) -> None:
        """Starts a new tree, or reloads the run folder's tree when ``resume`` is set."""
        self.seed, self.steps = seed, 0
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
                if self.tree.upgraded:  # the folder goes on in the current schema
                    self.tree.rewrite()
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
        stored = self.tree.settings  # as the current schema has them (SearchTree.load)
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

    def info(self) -> dict[str, Any]:
        """The ``info`` entries both front ends share."""
        return {"tree": self.tree, "budget_left": self.budget_left,
                "best_scaled_score": self.tree.best_scaled_score(), "steps": self.steps}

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
    def step(self, actions: Mapping[str, Any], name_slots: bool = True) -> StepOutcome:
        """One meta-step: each slot's action (slot order is the order of ``actions``)
        checked, its candidate designed, trained and added, the rewards paid.

        Raises:
            ValueError: with ``strict``, on the first illegal action (naming its slot when
                ``name_slots``).
        """
        self.steps += 1
        mask = self.action_mask()
        accepted: dict[str, CheckedAction] = {}
        illegal: dict[str, str] = {}
        room = self.budget_left
        for agent, action in actions.items():
            try:
                checked = self.check(action, mask)
                if len(accepted) >= room:
                    raise IllegalActionError(f"the budget left ({room}) is used by earlier "
                                             "slots this step")
            except IllegalActionError as exc:
                if self.episode.strict:
                    raise ValueError(f"{agent}: {exc}" if name_slots else str(exc)) from None
                illegal[agent] = str(exc)
                continue
            accepted[agent] = checked
        before = self.tree.best_scaled_score()
        nodes = dict(zip(accepted, self.apply(list(accepted.values())), strict=True))
        terminated = self.budget_left <= 0
        truncated = not terminated and self.steps >= self.max_steps
        return StepOutcome(nodes, self._rewards(nodes, before), illegal, terminated, truncated)

    def _rewards(self, nodes: dict[str, Node], before: float) -> dict[str, float]:
        """Each slot's share of the step's gain in the best scaled score (they add up to it).

        Without intensification a slot earns the gain its node brings over the best of the
        earlier nodes, in slot order. With it the gain is the change in the incumbent's
        mean: it goes to the slot whose node became the incumbent, else (the incumbent
        re-scored on a new seed) it is shared by the step's slots."""
        rewards = dict.fromkeys(nodes, 0.0)
        if not nodes:
            return rewards
        if self.config.intensify:
            change = self.tree.best_scaled_score() - before
            winner = [a for a, node in nodes.items() if node.id == self.tree.incumbent]
            for agent in winner or nodes:
                rewards[agent] = change / (1 if winner else len(nodes))
            return rewards
        best = before
        for agent, node in nodes.items():
            if best_of([node]) is not None and node.scaled_score > best:
                rewards[agent], best = node.scaled_score - best, node.scaled_score
        return rewards

    def apply(self, actions: list[CheckedAction]) -> list[Node]:
        """Designs, trains (concurrently) and adds one node per action, in order, then races
        them with intensification; returns the nodes as the tree holds them."""
        candidates = []
        for action in actions:
            node_id = len(self.tree) + len(candidates)
            view = self.tree.prefix(action.context or len(self.tree))
            request, node = self._request(action, node_id, view)
            candidates.append(self.lifecycle.design(request, node, view, self.tree.candidates))
        nodes = self.lifecycle.train(candidates, self.tree.add, self.tree.candidates)
        if self.config.intensify:
            race_challengers(self.tree, nodes, self.lifecycle, self.seeds_for)
        return [self.tree[n.id] for n in nodes]

    def _request(self, action: CheckedAction, node_id: int, view: SearchTree
                 ) -> tuple[DesignRequest, Node]:
        """What the designer is asked for the action's new node, and the node so far."""
        op = action.operator
        partners = self.choose_partners(action, node_id, view)
        parents = op.design_parents(self.tree, action.node, partners)
        request = DesignRequest(op.name, parents, self.task, derive_seed(self.seed, node_id, 0),
                                action.variant, node_id, self.profile,
                                feedback=self.config.feedback)
        seeds = self.seeds_for(self.config.seeds_per_candidate)
        node = Node(node_id, action.node if op is not ops.INIT else ROOT, op.name, partners,
                    variant=action.variant, seed=seeds[0], seeds=seeds)
        return request, node

"""The offline programmatic designer: reward code from a grammar of terms, no LLM.

It is deterministic for a seed (every choice comes from ``numpy.random.default_rng`` seeded by
the request), works on any task from its state-variable table alone, implements every
operator on its :class:`~.terms.Term` representation (stored as plain JSON in
``Proposal.designer_data["terms"]``), reads the training curves of the nodes it builds on,
and rates candidates before training with a surrogate built from the already-trained nodes.
It is the default designer in tests and teaching, and a search baseline.

>>> import envs
>>> from rf_gym.designers import DesignRequest, ProgrammaticDesigner
>>> from rf_gym.search.tree import SearchTree
>>> task, tree = envs.make_task("cartpole-swingup"), SearchTree("cartpole-swingup", 4)
>>> proposal = ProgrammaticDesigner().propose(DesignRequest("init", [tree[0]], task, 0), tree)
>>> proposal.code.startswith("import math")
True
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from rf_gym.designers.base import Designer, DesignRequest, Proposal, Usage
from rf_gym.designers.programmatic import mutation as mut
from rf_gym.designers.programmatic import recombination as rec
from rf_gym.designers.programmatic import sampling as sp
from rf_gym.designers.programmatic.codegen import generate_code
from rf_gym.designers.programmatic.feedback_reading import Notes, node_terms
from rf_gym.designers.programmatic.prose import describe_terms
from rf_gym.designers.programmatic.self_verify import self_verify_rating
from rf_gym.designers.programmatic.terms import Term, check_terms, load_terms
from rf_gym.designers.programmatic.tuning import tune_parameters
from rf_gym.search.operators import MUTATION_VARIANTS
from rf_gym.search.seeding import RETRY_STREAM, derive_seed

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node, SearchTree
    from rf_gym.training import FeedbackOptions

Plan = tuple[list[Term], str, Notes]
"""What an operator handler returns: terms, the thought's opening, and notes."""
REDRAWS = 3
"""Times a refinement identical to one of its parents (a crossover of a node with itself,
say) has its numbers retuned, so that it differs."""
INIT_TERMS = 4
"""Most terms of a fresh (init) candidate."""


class ProgrammaticDesigner(Designer):
    """Writes reward candidates from a grammar of weighted terms, deterministically.

    Args:
        seed_offset: Added to every request's seed, so two designers with different offsets
            make different candidates from the same run seed.
        max_terms: Most terms a candidate may have (fresh ones have at most
            ``min(4, max_terms)``).
        min_init_terms: Fewest terms of a fresh candidate.
        use_feedback: Let the refinements read their parents' feedback (what the search
            shows of it, the request's ``feedback``): mutations address the failures it
            shows, crossover takes the terms that tracked the score; False for an ablation.
    """

    name = "programmatic"
    verify_is_local = True

    def __init__(
        self,
        seed_offset: int = 0,
        max_terms: int = 5,
        min_init_terms: int = 1,
        use_feedback: bool = True,
    ) -> None:
        if max_terms < 1:
            raise ValueError(f"max_terms must be at least 1, got {max_terms}")
        if not 1 <= min_init_terms <= max_terms:
            raise ValueError(f"min_init_terms must be in [1, max_terms], got {min_init_terms}")
        self.seed_offset = int(seed_offset)
        self.max_terms = int(max_terms)
        self.min_init_terms = int(min_init_terms)
        self.use_feedback = bool(use_feedback)
        self._handlers: dict[
            str, Callable[[DesignRequest, SearchTree, np.random.Generator], Plan]
        ] = {
            "init": self._init,
            "mutation": self._mutation,
            "crossover": self._crossover,
            "path_reasoning": self._path_reasoning,
            "different_thought": self._different_thought,
        }

    # ------------------------------------------------------------------ interface
    def propose(self, request: DesignRequest, tree: SearchTree) -> Proposal:
        """Builds the candidate for ``request``: terms, their code and a design thought.

        Raises:
            ValueError: unknown operator or mutation variant.
        """
        handler = self._handlers.get(request.operator)
        if handler is None:
            raise ValueError(
                f"unknown operator {request.operator!r}; expected one of "
                f"{', '.join(self._handlers)}"
            )
        rng = np.random.default_rng(self._seed(request))
        terms, opening, notes = handler(request, tree, rng)
        terms = self._finish(terms, request.task, rng)
        code = generate_code(terms, request.task)
        for _ in range(REDRAWS):  # a refinement that gives back a parent teaches nothing
            copied = next((p.id for p in request.parents if p.code == code), None)
            if request.operator == "init" or copied is None:
                break
            terms, tuned = tune_parameters(terms, rng)
            terms = self._finish(terms, request.task, rng)
            code = generate_code(terms, request.task)
            notes = [*notes, f"that gave back node {copied}'s reward unchanged, so I "
                             f"{'; '.join(tuned)}"]
        stored = [term.to_dict() for term in terms]
        return Proposal(
            thought=_thought(opening, notes, terms),
            code=code,
            designer_data={"designer": self.name, "operator": request.operator, "terms": stored},
        )

    def verify(
        self, proposal: Proposal, request: DesignRequest, tree: SearchTree,
        trained: Node | None = None,
    ) -> tuple[float, Usage]:
        """Surrogate self-verify in ``[-1, 1]`` from the tree's trained nodes (0 with none):
        a forecast from the code, before or after its own training alike."""
        terms = load_terms(proposal.designer_data.get("terms"), request.task)
        return self_verify_rating(terms, tree, request.task), Usage()

    def align(self, node: Node, task: TaskSpec, tree: SearchTree,
              request: DesignRequest | None = None) -> tuple[str, Usage]:
        """Rewrites the thought from the node's terms, so it says what the code does."""
        terms = node_terms(node, task)
        return (describe_terms(terms) if terms else node.thought), Usage()

    def __repr__(self) -> str:
        return (
            f"ProgrammaticDesigner(seed_offset={self.seed_offset}, "
            f"max_terms={self.max_terms}, min_init_terms={self.min_init_terms}, "
            f"use_feedback={self.use_feedback})"
        )

    def _seed(self, request: DesignRequest) -> int:
        """The request's seed; a retry (attempt ``a`` > 0) draws from its own stream, so it
        designs another candidate."""
        seed = (request.seed + self.seed_offset) % 2**63
        return seed if request.attempt == 0 else derive_seed(seed, request.attempt, RETRY_STREAM)

    # ------------------------------------------------------------------- handlers
    def _fresh(self, task: TaskSpec, rng: np.random.Generator) -> list[Term]:
        return sp.fresh_terms(task, rng, min(INIT_TERMS, self.max_terms), self.min_init_terms)

    def _fallback(self, request: DesignRequest, rng: np.random.Generator, why: str) -> Plan:
        return self._fresh(request.task, rng), f"{why}, so this is a fresh design instead", []

    def _init(self, request: DesignRequest, tree: SearchTree, rng: np.random.Generator) -> Plan:
        return self._fresh(request.task, rng), "A fresh design from the task's variables", []

    def _shown(self, request: DesignRequest) -> FeedbackOptions | None:
        """What the designer reads of a parent's feedback: what the search shows (the
        request's options), or nothing when it is built not to read feedback."""
        return request.feedback if self.use_feedback else None

    def _variant(self, request: DesignRequest) -> str:
        """The mutation to make: ``mechanism`` or ``parameters``. An open request (or none)
        leaves the choice to the designer: a seeded coin, drawn apart from the request's
        main random stream."""
        variant = request.variant or "open"
        if variant not in MUTATION_VARIANTS:
            raise ValueError(
                f"unknown mutation variant {request.variant!r}; expected one of "
                f"{', '.join(MUTATION_VARIANTS)}"
            )
        if variant == "open":
            if request.profile.prompts == "revolve":
                return "component"  # REvolve's mutation changes one single component
            coin = np.random.default_rng([self._seed(request), 1]).random()
            return "mechanism" if coin < 0.5 else "parameters"
        return variant

    def _mutation(self, request: DesignRequest, tree: SearchTree, rng: np.random.Generator) -> Plan:
        variant = self._variant(request)
        parent = request.parents[0]
        terms = node_terms(parent, request.task)
        if terms is None:
            return self._fallback(request, rng, _no_terms(parent))
        if variant == "parameters":
            new, notes = mut.mutate_parameters(terms, parent, rng, self._shown(request))
            return new, f"Tuned the parameters of node {parent.id}", notes
        if variant == "component":
            new, notes = mut.mutate_component(terms, parent, request.task, rng,
                                              self._shown(request))
            return new, f"Changed one component of node {parent.id}", notes
        new, notes = mut.mutate_mechanism(
            terms, parent, request.task, rng, self.max_terms, self._shown(request)
        )
        return new, f"Mutated the mechanism of node {parent.id}", notes

    def _crossover(
        self, request: DesignRequest, tree: SearchTree, rng: np.random.Generator
    ) -> Plan:
        terms, notes = rec.crossover(request.parents, request.task, rng, self.max_terms,
                                     self._shown(request))
        if terms is None:
            return self._fallback(request, rng, "None of the parents has terms to combine")
        ids = ", ".join(str(n.id) for n in request.parents[1:]) or "no partner"
        return terms, f"Combined node {request.parents[0].id} with node(s) {ids}", notes

    def _path_reasoning(
        self, request: DesignRequest, tree: SearchTree, rng: np.random.Generator
    ) -> Plan:
        node = request.parents[0]
        ids = " <- ".join(str(n.id) for n in request.parents)
        terms, notes = rec.path_reasoning(request.parents, request.task, rng, self.max_terms)
        if terms is not None:
            return terms, f"Reasoned along the path {ids}", notes
        base = node_terms(node, request.task)
        if base is None:
            return self._fallback(request, rng, _no_terms(node))
        new, tuned = mut.mutate_parameters(base, node, rng, self._shown(request))
        opening = f"Reasoned along the path {ids}, found no clear trend, so tuned node {node.id}"
        return new, opening, notes + tuned

    def _different_thought(
        self, request: DesignRequest, tree: SearchTree, rng: np.random.Generator
    ) -> Plan:
        terms, notes = rec.different_thought(
            request.parents, request.task, rng, self.max_terms, tree
        )
        ids = ", ".join(str(n.id) for n in request.parents)
        return terms, f"Took a different direction from node(s) {ids}", notes

    # --------------------------------------------------------------------- helpers
    def _finish(self, terms: list[Term], task: TaskSpec, rng: np.random.Generator) -> list[Term]:
        """Drops ill-formed terms, caps the count at ``max_terms``, never returns none."""
        terms = check_terms(terms, task) or self._fresh(task, rng)
        while len(terms) > self.max_terms:
            del terms[min(range(1, len(terms)), key=lambda i: (terms[i].weight, i))]
        return terms


def _no_terms(node: Node) -> str:
    if not node.ok:
        return f"Node {node.id} failed and has no terms to build on"
    return f"Node {node.id} has no term representation (another designer wrote it)"


def _thought(opening: str, notes: Notes, terms: list[Term]) -> str:
    """The design thought: what the operator did, then what the reward encourages."""
    head = f"{opening}: {'; '.join(notes)}." if notes else f"{opening}."
    return f"{head} {describe_terms(terms)}"

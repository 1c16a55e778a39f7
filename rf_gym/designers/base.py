"""The designer interface: who writes a candidate's design thought and reward code."""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from rf_gym.reward.text_limits import MAX_ERROR_CHARS, MAX_THOUGHT_CHARS, clip
from rf_gym.search.operators import MUTATION_VARIANTS, OPERATOR_NAMES
from rf_gym.search.profiles import PROFILES, Profile
from rf_gym.training.feedback import FeedbackOptions

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node, SearchTree

__all__ = ["MUTATION_VARIANTS", "OPERATOR_NAMES", "Attempt", "DesignRequest", "Designer",
           "Proposal", "Usage"]


@dataclasses.dataclass
class Usage:
    """LLM usage of one or more calls (all zero for offline designers)."""

    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost: float = 0.0
    calls: int = 0
    cached_calls: int = 0

    def __add__(self, other: Usage) -> Usage:
        return Usage(*(a + b for a, b in zip(dataclasses.astuple(self),
                                             dataclasses.astuple(other), strict=True)))

    @property
    def total_tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens


@dataclasses.dataclass
class Proposal:
    """A designer's answer: a design thought and the reward code that implements it.

    Attributes:
        thought: The design idea in prose (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_THOUGHT_CHARS`).
        code: Python source defining ``compute_reward(state, action)``.
        usage: Tokens and cost spent producing it.
        designer_data: Designer-specific data stored with the node (JSON-serializable), e.g.
            the programmatic designer's term list, so later operators can work on it.
        error: Set when the designer gave up (no usable code after its retries); the node
            then fails with this as its feedback (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_ERROR_CHARS`).
        reply: The model's whole reply the code came from ("" for designers without one).
        attempts: Attempts this proposal took (replies asked for), its own retries included.
        failed: The attempts that failed on the way to it, in order.
    """

    thought: str
    code: str
    usage: Usage = dataclasses.field(default_factory=Usage)
    designer_data: dict[str, Any] = dataclasses.field(default_factory=dict)
    error: str | None = None
    reply: str = ""
    attempts: int = 1
    failed: tuple[Attempt, ...] = ()

    def __post_init__(self) -> None:
        self.thought = clip(self.thought, MAX_THOUGHT_CHARS)
        if self.error is not None:
            self.error = clip(self.error, MAX_ERROR_CHARS)


@dataclasses.dataclass(frozen=True)
class Attempt:
    """A failed attempt at a candidate: the reply (or, without one, the code) and why it
    failed (a rejected reply, a failed smoke test or a failed training); the error is
    clipped at :data:`~rf_gym.reward.text_limits.MAX_ERROR_CHARS` (the LLM designer's
    replies are at most :data:`~rf_gym.designers.llm.MAX_REPLY_CHARS`)."""

    reply: str
    code: str
    error: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "error", clip(self.error, MAX_ERROR_CHARS))


@dataclasses.dataclass(frozen=True)
class DesignRequest:
    """What a designer is asked to do for one new node.

    Attributes:
        operator: One of :data:`~rf_gym.search.operators.OPERATOR_NAMES`.
        parents: The nodes the operator acts on, the acted-on node first: ``[root]`` for init,
            ``[node]`` for mutation, ``[node, *partners]`` for crossover and different-thought,
            ``[node, parent, grandparent, ...]`` (up to 4, nearest first) for path reasoning.
        task: The inner task.
        seed: Seed for this proposal, derived from the run seed and the new node's id.
        variant: For mutation, one of :data:`MUTATION_VARIANTS`.
        node_id: Id the new node will get.
        profile: The search's profile: its retry policy and its prompt set.
        failed: The candidate's attempts that failed so far (the next is attempt
            ``len(failed)``, counted from 0).
        feedback: What the search shows of a trained node's feedback (the parents'):
            a designer reads no more of it than this.
    """

    operator: str
    parents: Sequence[Node]
    task: TaskSpec
    seed: int
    variant: str | None = None
    node_id: int = -1
    profile: Profile = PROFILES["controlled"]
    failed: tuple[Attempt, ...] = ()
    feedback: FeedbackOptions = FeedbackOptions()

    @property
    def attempt(self) -> int:
        """The number of the attempt asked for (0: the first)."""
        return len(self.failed)

    def after_failure(self, proposal: Proposal, error: str) -> DesignRequest:
        """The request for the next attempt, once ``proposal`` failed with ``error``: its own
        failed attempts and itself added to :attr:`failed`."""
        return dataclasses.replace(self, failed=self.failed + proposal.failed + (
            Attempt(proposal.reply, proposal.code, error),))


class Designer(abc.ABC):
    """Writes reward candidates. Subclasses implement :meth:`propose`.

    A designer may read the whole tree (``tree``) for context but must not modify it.
    """

    name: str = "designer"
    verify_is_local: bool = False
    """Self-verify calls no model (it only reads the tree): the meta-env may then run it
    while the candidate's smoke test runs, and drops its rating if the test fails."""

    @abc.abstractmethod
    def propose(self, request: DesignRequest, tree: SearchTree) -> Proposal:
        """Returns a new design thought and reward code for ``request``."""

    def verify(self, proposal: Proposal, request: DesignRequest, tree: SearchTree,
               trained: Node | None = None) -> tuple[float, Usage]:
        """Self-verify: rates the candidate in ``[-1, 1]`` (0 by default): before training
        (``trained`` is None), or after it from the trained node (the profile says when)."""
        return 0.0, Usage()

    def align(self, node: Node, task: TaskSpec, tree: SearchTree,
              request: DesignRequest | None = None) -> tuple[str, Usage]:
        """Thought-align: rewrites the node's thought to match its code (unchanged by
        default); ``request`` is the one the node was designed for (its profile)."""
        return node.thought, Usage()

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

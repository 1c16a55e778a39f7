"""One node of the search tree: a reward candidate with its scores (or the root)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable
from typing import Any

from rf_gym.reward.text_limits import MAX_ERROR_CHARS, MAX_FEEDBACK_CHARS, MAX_THOUGHT_CHARS, clip
from rf_gym.training import jsonio

ROOT = 0
NO_PARENT = -1

STATUS_EMPTY, STATUS_OK, STATUS_FAILED, STATUS_PRUNED = 0, 1, 2, 3
STATUS_CODES = {"ok": STATUS_OK, "failed": STATUS_FAILED, "pruned": STATUS_PRUNED}


@dataclasses.dataclass(frozen=True)
class Node:
    """One reward candidate (or the root): immutable, a changed node is a new one
    (``dataclasses.replace``) that the tree takes in its place (:meth:`SearchTree.replace`).

    Attributes:
        id: Position in the tree; the root is 0.
        parent: Parent id (``NO_PARENT`` for the root).
        operator: Operator that made it (``"root"`` for the root).
        partners: Extra nodes the operator used (crossover parents, avoided subtrees).
        depth: Distance from the root.
        thought: The design thought in prose (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_THOUGHT_CHARS`).
        code: The reward code.
        score: Task score of the trained policy (NaN if failed or root).
        scaled_score: ``score`` scaled to ``[0, 1]`` by the task's range (0 if failed).
        status: ``"ok"``, ``"failed"`` or ``"pruned"`` (stopped early by a pruner: it has the
            score of the checkpoint where it stopped); the root is ``"ok"``.
        error: Why it failed, or None (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_ERROR_CHARS`).
        failure: What failed, for a failed node (a key of
            :data:`rf_gym.training.FAILURE_KINDS`), else None.
        variant: For a mutation, its kind (``"mechanism"`` or ``"parameters"``), else None.
        feedback: The training feedback text (or the error) a designer reads (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_FEEDBACK_CHARS`).
        self_verify: The designer's rating in ``[-1, 1]`` before training.
        prompt_tokens, completion_tokens, cost: LLM usage spent on this node.
        wall_time: Seconds spent on design and training.
        frames: Training frames (of each seed).
        seed: Training seed (the first, with several).
        seeds: Every seed the candidate was trained on (its search score's seeds).
        seed_scores: The task score of each of ``seeds``; ``score`` is their mean.
        score_se: Standard error of ``score`` over the seeds (NaN with fewer than two).
        score_kind: How ``score`` was measured (``final``, ``peak`` or ``window``, see
            :data:`rf_gym.search.scoring.SCORES`).
        designer_data: What the designer stored with the node (e.g. the programmatic
            designer's terms), JSON-serializable.
        curves: Training curves, ``name -> [[frames, value], ...]``.
    """

    id: int
    parent: int
    operator: str
    partners: tuple[int, ...] = ()
    depth: int = 0
    thought: str = ""
    code: str = ""
    score: float = math.nan
    scaled_score: float = 0.0
    status: str = "ok"
    error: str | None = None
    failure: str | None = None
    variant: str | None = None
    feedback: str = ""
    self_verify: float = 0.0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost: float = 0.0
    wall_time: float = dataclasses.field(default=0.0, compare=False)
    frames: int = 0
    seed: int = 0
    designer_data: dict[str, Any] = dataclasses.field(default_factory=dict)
    curves: dict[str, list] = dataclasses.field(default_factory=dict)
    seeds: list[int] = dataclasses.field(default_factory=list)
    seed_scores: list[float] = dataclasses.field(default_factory=list)
    score_se: float = math.nan
    score_kind: str = "final"

    def __post_init__(self) -> None:
        """Clips the text a candidate or a model controls, whatever made the node."""
        object.__setattr__(self, "thought", clip(self.thought, MAX_THOUGHT_CHARS))
        object.__setattr__(self, "feedback", clip(self.feedback, MAX_FEEDBACK_CHARS))
        if self.error is not None:
            object.__setattr__(self, "error", clip(self.error, MAX_ERROR_CHARS))

    @property
    def ok(self) -> bool:
        """Trained and scored: ``"ok"``, or ``"pruned"`` with its partial score."""
        return self.status in ("ok", "pruned")

    @property
    def pruned(self) -> bool:
        return self.status == "pruned"

    @property
    def tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens

    def to_json(self) -> str:
        """The node's record as JSON (a NaN score or standard error is ``null``)."""
        record = dataclasses.asdict(self)
        for key in ("score", "score_se"):  # NaN here is common: saves dumps a second pass
            if not math.isfinite(record[key]):
                record[key] = None
        return jsonio.dumps(record)

    @classmethod
    def from_json(cls, text: str) -> Node:
        return cls.from_record(json.loads(text))

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> Node:
        """The node of a record as :meth:`to_json` writes it (the current schema's:
        :mod:`rf_gym.search.schema` upgrades an older one)."""
        record = dict(record)
        for key in ("score", "score_se"):
            record[key] = jsonio.number(record.get(key))
        record["partners"] = tuple(record["partners"])
        return cls(**record)

    def record(self) -> dict[str, Any]:
        """The meta-environment's ``info`` record of a new node (its wall time stays on the
        node: info is deterministic for a seed)."""
        return {"id": self.id, "operator": self.operator, "parent": self.parent,
                "partners": list(self.partners), "thought": self.thought, "code": self.code,
                "score": self.score, "scaled_score": self.scaled_score, "status": self.status,
                "feedback": self.feedback, "error": self.error, "failure": self.failure,
                "tokens": self.tokens, "cost": self.cost, "frames": self.frames,
                "seeds": list(self.seeds), "seed_scores": list(self.seed_scores),
                "score_se": None if math.isnan(self.score_se) else self.score_se,
                "score_kind": self.score_kind}

    def summary(self) -> str:
        score = "failed" if not self.ok else f"{self.scaled_score:.3f}"
        if self.ok and len(self.seed_scores) > 1:
            score += f" ({self.score:.1f} ± {self.score_se:.1f}, {len(self.seed_scores)} seeds)"
        return f"#{self.id} {self.operator} (parent {self.parent}, depth {self.depth}): {score}"


def best_of(nodes: Iterable[Node]) -> Node | None:
    """The fully trained node with the highest scaled score (lowest id on ties), or None:
    a pruned node's partial score is not compared with finished trainings."""
    ok = [n for n in nodes if n.ok and not n.pruned]
    return max(ok, key=lambda n: (n.scaled_score, -n.id)) if ok else None



"""Early stopping of hopeless candidates: a median rule in the spirit of Optuna's
``MedianPruner``.

Each candidate's training is evaluated at a few checkpoints (fixed fractions of its frames,
on batch boundaries). A training stops at a checkpoint when its score there trails the
median score of the earlier candidates at the same checkpoint, once at least
``startup_candidates`` of them reached it. A stopped ("pruned") candidate keeps the score of
that checkpoint and its feedback, and its own checkpoint scores join the history (as
Optuna's pruned trials keep their intermediate values).

The history is read from the committed tree when a training is sent out, so the decisions
do not depend on how many trainings run at once. Off by default: paper replications train
every candidate to the end.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence

CHECKPOINT_CURVE = "checkpoint_score"
"""The curve in which a candidate's checkpoint scores are kept: ``[[frames, score], ...]``."""


@dataclasses.dataclass(frozen=True)
class MedianPruner:
    """Stops a training whose checkpoint score trails the earlier candidates' median.

    Attributes:
        startup_candidates: Candidates that must have reached a checkpoint before any is
            stopped there (Optuna's ``n_startup_trials``).
        checkpoints: Checkpoints per training, at ``k / (checkpoints + 1)`` of its frames.
    """

    startup_candidates: int = 5
    checkpoints: int = 3

    def __post_init__(self) -> None:
        if not isinstance(self.startup_candidates, int) or self.startup_candidates < 1:
            raise ValueError(f"MedianPruner.startup_candidates must be an integer >= 1, "
                             f"got {self.startup_candidates!r}")
        if not isinstance(self.checkpoints, int) or self.checkpoints < 1:
            raise ValueError(f"MedianPruner.checkpoints must be an integer >= 1, "
                             f"got {self.checkpoints!r}")

    def checkpoint_frames(self, frames: int, frames_per_batch: int) -> tuple[int, ...]:
        """The checkpoints of a training of ``frames`` frames, on batch boundaries, before
        its end."""
        batches = math.ceil(frames / frames_per_batch)
        at = {max(1, round(batches * k / (self.checkpoints + 1))) * frames_per_batch
              for k in range(1, self.checkpoints + 1)}
        return tuple(sorted(f for f in at if f < batches * frames_per_batch))

    def thresholds(self, checkpoints: Sequence[int],
                   history: Iterable[Mapping[int, float]]) -> tuple[tuple[int, float], ...]:
        """``(frames, median)`` for each checkpoint that ``startup_candidates`` earlier
        candidates reached; ``history``: each earlier candidate's checkpoint scores."""
        history = list(history)
        out = []
        for frames in checkpoints:
            scores = sorted(h[frames] for h in history if frames in h)
            if len(scores) >= self.startup_candidates:
                out.append((frames, _median(scores)))
        return tuple(out)


def checkpoint_scores(curves: Mapping[str, Sequence]) -> dict[int, float]:
    """A candidate's checkpoint scores, ``frames -> score``, from its curves."""
    return {int(f): float(s) for f, s in curves.get(CHECKPOINT_CURVE, ())}


def _median(sorted_scores: Sequence[float]) -> float:
    n = len(sorted_scores)
    mid = n // 2
    return sorted_scores[mid] if n % 2 else (sorted_scores[mid - 1] + sorted_scores[mid]) / 2

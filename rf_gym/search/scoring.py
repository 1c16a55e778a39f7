"""How a candidate's training becomes its score: the definitions a search may use.

A training reports its final evaluation and its curves; the search scores a candidate by
one of :data:`SCORES`:

- ``final``: the deterministic evaluation of the policy at the end of training;
- ``peak``: the highest point of the training's ``score`` curve (each point the mean task
  score of the episodes that finished in one batch), as RF-Agent and Eureka take the
  maximum of their training curve, in the search and in the final evaluation alike;
- ``window``: the mean of the ``score`` curve over a window around its highest point, as
  REvolve's fitness averages its logged task measure around its maximum.

Each seed of a k-seed job is scored on its own curve and the job's score is the seeds'
mean. A failed training keeps its result as it is, and a curve with no point (no episode
finished) falls back to the final evaluation.

>>> SCORES
('final', 'peak', 'window')
>>> window_mean([1.0, 5.0, 3.0, 2.0])
3.0
>>> curve_points(frames=100_000, copies=64, episode_length=1000)
1
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from rf_gym.training import SCORES as TRAINING_SCORES
from rf_gym.training import TrainingResult, combine_seeds
from rf_gym.training import rescore as training_rescore

SCORES = (*TRAINING_SCORES, "window")
"""Every score definition a search takes (``--score``, a profile's ``score``)."""

WINDOW_POINTS = 1
"""Curve points on each side of the highest one that ``window`` averages. REvolve averages
its per-step log over 1,000 steps either side of the maximum, about one 1,000-step episode
each way; a point of the ``score`` curve is already a mean over the episodes that ended in
one batch, and the copies of a dm-control task end their episodes together, so the point
next to the peak is one episode of training away."""


CURVE_SCORES = ("peak", "window")
"""The definitions that read the training's ``score`` curve rather than a final evaluation."""

MIN_CURVE_POINTS = 3
"""Score-curve points below which ``peak`` and ``window`` read the first finished episodes
of a barely trained policy: the best of one or two points tells rewards apart no better
than the start of training does."""


def curve_points(frames: int, copies: int, episode_length: int) -> int:
    """Points of a training's ``score`` curve when no episode ends before the time limit.
    The ``copies`` start together, so their episodes end in the same batch, once every
    ``episode_length`` steps of each copy; an episode that ends early only adds points."""
    return frames // (copies * episode_length)


def window_mean(points: Sequence[float], half: int = WINDOW_POINTS) -> float:
    """The mean of ``points`` over the ``half`` points either side of the first maximum
    (clipped at the ends of the curve)."""
    values = np.asarray(points, dtype=float)
    top = int(np.argmax(values))  # the first of equal maxima
    return float(values[max(0, top - half): top + half + 1].mean())


def rescore(result: TrainingResult, kind: str, scale: Callable[[float], float]
            ) -> TrainingResult:
    """``result`` scored by definition ``kind`` (:data:`SCORES`), seed by seed and then
    combined as a k-seed job is; ``scale`` maps a score to ``[0, 1]`` (the task's)."""
    if kind not in SCORES:
        raise ValueError(f"unknown score {kind!r}; expected one of {', '.join(SCORES)}")
    if not result.ok:
        return result
    if kind != "window":
        return training_rescore(result, kind, scale)
    if result.seed_results:
        return combine_seeds([rescore(r, kind, scale) for r in result.seed_results], scale,
                             result.wall_time, result.train_time)
    points = [value for _, value in result.curves.get("score", [])]
    score = window_mean(points) if points else result.score
    return dataclasses.replace(result, score=score, scaled_score=scale(score))

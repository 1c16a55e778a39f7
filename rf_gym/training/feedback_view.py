"""What a trained candidate's feedback shows, as data.

:func:`feedback_view` selects from a training's curves what the feedback shows under
:class:`~rf_gym.training.feedback.FeedbackOptions` (the points of each curve, its statistics,
the tips' flags); :func:`~rf_gym.training.feedback.build_feedback` writes the text a model or
a person reads from the same curves with the same functions (``sample_points``, ``is_flat``,
``component_shares``, ``is_dominant``), and an offline designer reads this view. A switch
that hides a part of the text hides the same part here, so an ablation takes the same
information from both readers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

from rf_gym.training.feedback import (
    NEAR_ZERO_SCORE,
    FeedbackOptions,
    component_curves,
    component_shares,
    is_dominant,
    is_flat,
    sample_points,
)

Curve = tuple[tuple[float, float], ...]
"""``((frames, value), ...)`` at the points the feedback shows."""


@dataclasses.dataclass(frozen=True)
class ComponentView:
    """One reward component as the feedback shows it (None: that part is hidden).

    Attributes:
        name: The component's name, as the reward code reports it.
        points: Its mean per-step value at evenly spaced points of training, with the frames
            of each (the trajectories).
        max: Largest value over training (the statistics).
        mean: Mean value over training.
        min: Smallest value over training.
        flat: The tips call it flat (it barely changes during training).
        share: Its share of the summed mean magnitudes of all components.
        dominant: The tips call it dominant (its share is above the tips' threshold).
    """

    name: str
    points: Curve | None = None
    max: float | None = None
    mean: float | None = None
    min: float | None = None
    flat: bool | None = None
    share: float | None = None
    dominant: bool | None = None


@dataclasses.dataclass(frozen=True)
class FeedbackView:
    """What the feedback of one trained candidate shows.

    Attributes:
        components: Component name -> what is shown of it.
        score: The task score of training episodes at the points shown, or None.
        scaled_score: The final task score scaled to ``[0, 1]`` (always shown).
        near_zero: The tips say the policy did not learn the task (None: tips hidden).
        has_tips: Whether the tips are shown.
    """

    components: Mapping[str, ComponentView]
    score: Curve | None
    scaled_score: float
    near_zero: bool | None
    has_tips: bool


def feedback_view(curves: Mapping[str, Sequence], scaled_score: float,
                  options: FeedbackOptions | None = None) -> FeedbackView:
    """The view of a training's ``curves`` (``name -> [(frames, value), ...]``, as a
    :class:`~rf_gym.training.TrainingResult` or a node holds them) under ``options``."""
    opts = options or FeedbackOptions()
    values = component_curves(dict(curves))
    shares = component_shares(values)
    components = {}
    for name, vals in values.items():
        points = _points(curves[f"component/{name}"]) if opts.trajectories else None
        stats = _stats(vals) if opts.statistics else (None, None, None)
        tips = (is_flat(vals), shares.get(name), is_dominant(name, shares)) if opts.tips \
            else (None, None, None)
        components[name] = ComponentView(name, points, *stats, *tips)
    score = _points(curves["score"]) if opts.trajectories and curves.get("score") else None
    near_zero = scaled_score < NEAR_ZERO_SCORE if opts.tips else None
    return FeedbackView(components, score, float(scaled_score), near_zero, opts.tips)


def _points(curve: Sequence) -> Curve:
    return tuple((float(f), float(v)) for f, v in sample_points(list(curve)))


def _stats(values: list[float]) -> tuple[float | None, float | None, float | None]:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return None, None, None
    return float(max(finite)), float(np.mean(finite)), float(min(finite))

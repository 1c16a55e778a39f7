"""Experiment reports: comparisons of searchers, normalized scores, plots."""

from __future__ import annotations

from rf_gym.report.compare import CompareConfig, compare, summarize
from rf_gym.report.normalize import human_normalized, reference_scores

__all__ = ["CompareConfig", "compare", "human_normalized", "reference_scores", "summarize"]

"""The lab: what a user types and reads (command line, runs, comparisons, reports).

It is the only layer that knows ``agents`` and the meta-environment together, and it sits
above both: ``rf_gym.lab → agents → rf_gym (meta-env) → designers / evaluation → envs``.
``import rf_gym`` does not import it.
"""

from __future__ import annotations

from rf_gym.lab.compare import CompareConfig, compare
from rf_gym.lab.normalize import human_normalized, reference_scores
from rf_gym.lab.runs import LabConfig, RunConfig, load_config, run_search

__all__ = [
    "CompareConfig",
    "LabConfig",
    "RunConfig",
    "compare",
    "human_normalized",
    "load_config",
    "reference_scores",
    "run_search",
]

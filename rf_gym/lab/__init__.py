"""The lab: what a user types and reads (command line, runs, comparisons, reports).

It is the only layer that knows ``agents`` and the meta-environment together, and it sits
above both: ``rf_gym.lab → agents → rf_gym (meta-env) → designers / evaluation → envs``.
``import rf_gym`` does not import it.
"""

from __future__ import annotations

from rf_gym.lab.compare import Arm, CompareConfig, compare
from rf_gym.lab.experiments import EXPERIMENTS, run_experiment
from rf_gym.lab.reeval import ReEvaluation, reevaluate
from rf_gym.lab.references import References, human_normalized, random_normalized, reference_scores
from rf_gym.lab.runs import LabOptions, RunConfig, load_config, reevaluate_run, run_search

__all__ = [
    "EXPERIMENTS",
    "Arm",
    "CompareConfig",
    "LabOptions",
    "ReEvaluation",
    "References",
    "RunConfig",
    "compare",
    "human_normalized",
    "load_config",
    "random_normalized",
    "reevaluate",
    "reevaluate_run",
    "reference_scores",
    "run_experiment",
    "run_search",
]

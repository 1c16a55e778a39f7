"""The files of a run folder (``tree.sqlite`` is the tree's, ``rf_gym.search.tree.DB_NAME``),
and the rule that a folder holding a run is never overwritten unasked."""

from __future__ import annotations

import shutil
from pathlib import Path

from rf_gym.meta.config import ConfigError
from rf_gym.search.tree import DB_NAME

CONFIG_NAME = "config.json"
"""The run's ``RunConfig``."""
SUMMARY_NAME = "summary.json"
"""The run's summary: best node, curves, tokens, cost, re-evaluation."""
REEVAL_NAME = "reeval.json"
"""Every re-evaluation of the run's nodes."""
REPORT_NAME = "report.html"
"""The run's self-contained HTML report."""
CANDIDATES_NAME = "candidates"
"""One subfolder per candidate: its reward code, thought, feedback and curves."""
FINISHED_NAME = "finished"
"""The trainings this run finished, kept so that a resumed run does not train them again."""
RUN_MARKS = (CONFIG_NAME, DB_NAME, SUMMARY_NAME, CANDIDATES_NAME)
"""What marks a folder as a run's: any of these."""


def is_run_folder(path: Path) -> bool:
    """Whether ``path`` holds (part of) a run."""
    return any((path / name).exists() for name in RUN_MARKS)


def claim(path: Path, overwrite: bool, resume_hint: bool = True) -> None:
    """Makes ``path`` ready for a new run: a missing or empty folder as it is; a run folder
    deleted first with ``overwrite``, else refused; a folder of other files always refused.

    Raises:
        ConfigError: the folder holds a run (and ``overwrite`` is off) or other files.
    """
    if not path.exists() or (path.is_dir() and not any(path.iterdir())):
        return
    if not path.is_dir() or not is_run_folder(path):
        raise ConfigError(f"{path} holds files that are not a run's; choose a new or empty "
                          "folder (--run-dir)")
    if not overwrite:
        resume = f"continue it with `rf-gym resume --run {path}`, or " if resume_hint else ""
        raise ConfigError(f"{path} already holds a run; {resume}pass --overwrite to delete it "
                          "(its candidates/ included) and start anew")
    shutil.rmtree(path)

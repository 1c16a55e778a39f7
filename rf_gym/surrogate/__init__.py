"""A surrogate of the inner training: scores predicted from reward code in ~1 ms.

- ``features``: counts from a candidate's syntax tree (no training, no designer needed);
- ``records``: recorded real trainings, read from run folders, and the packaged set;
- ``model``: :class:`Surrogate`, a gradient-boosted regressor per task, with its held-out
  rank correlation;
- ``executor``: :class:`SurrogateExecutor`, ``--executor surrogate``.

It is for demos, teaching and training searchers by RL; it is not a training, and every
output made with it says so.
"""

from __future__ import annotations

from rf_gym.surrogate.executor import FEEDBACK_NOTE, SurrogateExecutor, surrogate_tasks
from rf_gym.surrogate.model import Surrogate, fitted
from rf_gym.surrogate.records import Record, collect

__all__ = ["FEEDBACK_NOTE", "Record", "Surrogate", "SurrogateExecutor", "collect", "fitted",
           "surrogate_tasks"]

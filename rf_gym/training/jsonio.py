"""JSON as rf_gym writes it: always valid JSON, so any strict parser reads every file.

Python's ``json`` writes NaN and infinities as ``NaN`` and ``Infinity``, which are not JSON
(a browser's ``JSON.parse`` rejects them). Every JSON text rf_gym stores (the tree file, the
training cache, a run's and a comparison's files, the report's data) is written by
:func:`dumps`, which writes a non-finite float as ``null``; :func:`number` reads such a
value back as NaN. A statistic that should be finite and is not is caught where it is
computed (a training with one fails, see :func:`rf_gym.training.result.finite_statistic`);
``null`` stands for what is rightly undefined: the score of a failed candidate, the
standard error of one seed.

>>> dumps({"score": float("nan"), "curve": [[1, float("inf")], [2, 0.5]]})
'{"score": null, "curve": [[1, null], [2, 0.5]]}'
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps(obj, **kwargs)`` with every non-finite float written as ``null``; it
    never writes ``NaN`` or ``Infinity`` (a ``default`` that returns one fails). Most
    records hold none, so they are written in one pass; the others (and numpy floats) are
    converted first."""
    try:
        return json.dumps(obj, allow_nan=False, **kwargs)
    except (ValueError, TypeError):
        return json.dumps(finite_tree(obj), allow_nan=False, **kwargs)


def finite_tree(obj: Any) -> Any:
    """``obj`` with every non-finite float in its dicts, lists and tuples (numpy's too)
    replaced by None."""
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {key: finite_tree(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_tree(value) for value in obj]
    return obj


def number(value: float | None) -> float:
    """A float read back from JSON: ``null`` (what :func:`dumps` writes for a non-finite
    float) is NaN."""
    return math.nan if value is None else float(value)

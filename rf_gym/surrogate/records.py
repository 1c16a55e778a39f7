"""Recorded real trainings: what a surrogate is fitted on.

A record is one trained candidate read from a run folder's tree (``tree.sqlite``): its task,
code, frames, scaled score, the shape of its score curve and its reward and component
curves. ``rf_gym/surrogate/data`` ships the records of real ``rf-gym compare`` runs on four
tasks (``docs/surrogate.md``); :func:`collect` reads any run folders (``rf-gym run`` or
``rf-gym compare`` output) to fit on your own.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

import envs
from rf_gym.search.tree import DB_NAME, SearchTree
from rf_gym.training.feedback import POINTS

PACKAGED = Path(__file__).parent / "data" / "records.jsonl.gz"
CURVE_POINTS = POINTS
"""Points of each curve kept, evenly spaced over the training's frames (as many as the
feedback shows)."""


@dataclasses.dataclass(frozen=True)
class Record:
    """One real training of one candidate.

    Attributes:
        task: Task name.
        code: The reward code.
        components: How many components it returned.
        frames: Training frames.
        scaled_score: The task score scaled to ``[0, 1]``.
        curve: The score curve at :data:`CURVE_POINTS` evenly spaced points, as fractions
            of the task's score range (empty if the training logged none).
        run: The run folder it came from (held-out evaluation splits by run).
        seed: The training seed.
        curves: Its ``reward`` and ``component/<name>`` training curves (mean per step) at
            :data:`CURVE_POINTS` evenly spaced points, in the training's own units.
    """

    task: str
    code: str
    components: int
    frames: int
    scaled_score: float
    curve: tuple[float, ...]
    run: str
    seed: int = 0
    curves: dict[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)


def collect(folders: Iterable[str | Path]) -> list[Record]:
    """The fully trained candidates (status ``ok``) of every run folder under ``folders``,
    each training once: runs of one comparison share their first candidates (same code, same
    seed, so the same training), and a repeat would sit on both sides of a held-out split.

    Raises:
        FileNotFoundError: A folder holds no run (no ``tree.sqlite`` under it).
    """
    records, seen = [], set()
    for folder in folders:
        paths = sorted(Path(folder).rglob(DB_NAME))
        if not paths:
            raise FileNotFoundError(f"no run under {folder}: no {DB_NAME} found in it")
        for path in paths:
            tree = SearchTree.load(path)
            low, high = envs.make_task(tree.task).score_range
            for node in tree.candidates:
                key = (tree.task, node.code, node.frames, node.seed)
                if node.status != "ok" or not node.code or key in seen:
                    continue
                seen.add(key)
                records.append(Record(tree.task, node.code, _components(node.curves),
                                      node.frames, float(node.scaled_score),
                                      _curve(node.curves.get("score", []), node.frames, low,
                                             high), str(path.parent), node.seed,
                                      _training_curves(node.curves, node.frames)))
    return records


def _components(curves: dict) -> int:
    return sum(1 for key in curves if key.startswith("component/"))


def _curve(points: list, frames: int, low: float, high: float) -> tuple[float, ...]:
    resampled = _resampled(points, frames)
    return tuple((v - low) / (high - low) for v in resampled)


def _training_curves(curves: dict, frames: int) -> dict[str, tuple[float, ...]]:
    return {key: values for key, points in curves.items()
            if (key == "reward" or key.startswith("component/"))
            and (values := _resampled(points, frames))}


def _resampled(points: list, frames: int) -> tuple[float, ...]:
    """A curve's values at :data:`CURVE_POINTS` evenly spaced frames (empty if it has no
    finite points)."""
    points = [p for p in points if np.isfinite(p[1])]
    if not points or frames <= 0:
        return ()
    at = np.array([p[0] for p in points], float)
    return tuple(float(v) for v in np.interp(curve_frames(frames), at, [p[1] for p in points]))


def curve_frames(frames: int) -> np.ndarray:
    """The frames a kept curve's :data:`CURVE_POINTS` points stand at, for a training of
    ``frames``."""
    return np.linspace(frames / CURVE_POINTS, frames, CURVE_POINTS)


def save(records: Iterable[Record], path: str | Path) -> int:
    """Writes records as gzipped JSON lines; returns how many."""
    count = 0
    with gzip.open(path, "wt", encoding="utf-8") as out:
        for record in records:
            out.write(json.dumps(dataclasses.asdict(record)) + "\n")
            count += 1
    return count


def load(path: str | Path = PACKAGED) -> list[Record]:
    """Records written by :func:`save` (default: the packaged ones)."""
    with gzip.open(path, "rt", encoding="utf-8") as lines:
        return [_record(json.loads(line)) for line in lines]


def _record(data: dict) -> Record:
    curves = {key: tuple(values) for key, values in data.pop("curves", {}).items()}
    return Record(**{**data, "curve": tuple(data["curve"]), "curves": curves})

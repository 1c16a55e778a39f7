"""A fitted surrogate of one task's inner training: code features -> scaled score.

The model is scikit-learn's ``GradientBoostingRegressor`` on :mod:`features`, fitted on
recorded real trainings of that task (its histogram variant ranked worse, and its OpenMP
start-up made a prediction far slower). A prediction is the model's estimate plus one draw
of its own held-out residual (seeded by the training seed and the code), so that two
trainings of the same code on other seeds differ about as much as the model is unsure, and a
searcher cannot win by exploiting an exactly repeatable oracle. The score curve is the
recorded trainings' median shape, scaled to the predicted score (coarse: enough for the
feedback's trend, no more), and there is none where the recorded trainings logged none. The
reward and component curves are copied from the nearest recorded trainings (:mod:`curves`).
"""

from __future__ import annotations

import functools
import hashlib
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np
from scipy.stats import spearmanr
from sklearn.ensemble import GradientBoostingRegressor
from sklearn.model_selection import GroupKFold

from envs import TaskSpec
from rf_gym.executors.cache import canonical_code
from rf_gym.surrogate import records as stored
from rf_gym.surrogate.curves import NearestCurves, flag_agreement
from rf_gym.surrogate.features import GENERAL, code_features
from rf_gym.surrogate.records import CURVE_POINTS, Record, curve_frames

MIN_RECORDS = 40
"""Fewest recorded trainings a task needs before a surrogate is fitted for it."""
HELD_OUT_FOLDS = 5
READ_CACHE = 64
"""Codes whose features and nearest records a surrogate keeps (read ahead while their smoke
test runs)."""
COMPONENTS = GENERAL.index("components")


def _regressor(seed: int) -> GradientBoostingRegressor:
    return GradientBoostingRegressor(n_estimators=150, learning_rate=0.05, max_depth=3,
                                     min_samples_leaf=5, subsample=0.8, random_state=seed)


class Surrogate:
    """Predicts one task's training outcome from reward code (see the module docstring).

    Args:
        task: The task.
        records: Its recorded trainings (others are ignored).
        seed: Seeds the model's fit.

    Raises:
        ValueError: Fewer than :data:`MIN_RECORDS` recorded trainings of the task.
    """

    def __init__(self, task: TaskSpec, records: Sequence[Record], seed: int = 0) -> None:
        mine = [r for r in records if r.task == task.name]
        if len(mine) < MIN_RECORDS:
            raise ValueError(f"the surrogate needs at least {MIN_RECORDS} recorded trainings of "
                             f"{task.name!r}, found {len(mine)}")
        if len({r.run for r in mine}) < 2:
            raise ValueError(f"the surrogate needs recorded trainings of {task.name!r} from at "
                             "least 2 runs (its held-out error is measured run by run)")
        self.task = task
        self.variables = tuple(task.state_variables)
        self._read: OrderedDict[str, list] = OrderedDict()
        self.records = len(mine)
        self.frames = int(np.median([r.frames for r in mine]))
        x, y, groups = self.dataset(mine)
        self.model = _regressor(seed).fit(x, y)
        self.held_out = held_out_predictions(x, y, groups, seed)
        self.errors = self.held_out[1] - self.held_out[0]
        self.shape = _median_shape(mine)
        code_only = x.copy()
        code_only[:, COMPONENTS] = 0  # so the neighbours can be found before the smoke test
        self.nearest = NearestCurves(code_only, mine)
        self._fitted_on = code_only, mine, groups

    def dataset(self, records: Sequence[Record]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, y, groups)`` the model is fitted and held out on: each training's features,
        its scaled score, and the index of the run its code first appears in."""
        x = np.stack([self.features(r.code, r.components) for r in records])
        y = np.array([r.scaled_score for r in records])
        # a code's trainings all go with the run where the code first appears, so no code
        # is on both sides of a held-out split
        home: dict[str, str] = {}
        for r in records:
            home.setdefault(r.code, r.run)
        runs = {run: i for i, run in enumerate(sorted(set(home.values())))}
        return x, y, np.array([runs[home[r.code]] for r in records])

    def _entry(self, code: str) -> list:
        """``[features, nearest records or None]`` of a code, kept for the last few codes."""
        hit = self._read.get(code)
        if hit is None:
            hit = self._read[code] = [code_features(code, self.variables), None]
            if len(self._read) > READ_CACHE:
                self._read.popitem(last=False)
        return hit

    def read(self, code: str) -> np.ndarray:
        """The code's features (with 0 components)."""
        return self._entry(code)[0]

    def read_ahead(self, code: str) -> list[int]:
        """Reads the code's features and finds its nearest recorded trainings (done while
        its smoke test runs); returns those, nearest first."""
        entry = self._entry(code)
        if entry[1] is None:
            entry[1] = self.nearest.order(entry[0])
        return entry[1]

    def features(self, code: str, components: int) -> np.ndarray:
        x = self.read(code).copy()
        x[COMPONENTS] = components
        return x

    def predict(self, code: str, components: int) -> float:
        """The model's estimate of the scaled score, in ``[0, 1]``."""
        x = self.features(code, components)[None, :]
        return float(np.clip(self.model.predict(x)[0], 0.0, 1.0))

    def sample(self, code: str, components: int, seed: int) -> float:
        """One simulated training's scaled score: the estimate plus one held-out residual
        (real minus predicted), drawn by the training seed *and the code*: the same code on
        the same seed gives the same score, as a training does, while candidates that share
        their seed (every candidate of a run does) draw independently, as their trainings'
        luck differs. Drawn by the seed alone, all candidates of a run would share one draw,
        and the search's scores would sit that draw away from a re-evaluation's."""
        rng = np.random.default_rng([seed, code_stream(code, components)])
        residual = -float(self.errors[rng.integers(len(self.errors))])
        return float(np.clip(self.predict(code, components) + residual, 0.0, 1.0))

    def curve(self, scaled: float, frames: int) -> list[tuple[int, float]]:
        """A coarse score curve (task units) ending at ``scaled``; empty when the recorded
        trainings logged no score curve (their episodes outlast a batch)."""
        if self.shape is None:
            return []
        low, high = self.task.score_range
        return [(int(f), float(low + (high - low) * scaled * s))
                for f, s in zip(curve_frames(frames), self.shape, strict=True)]

    def training_curves(self, code: str, components: Sequence[str], frames: int
                        ) -> dict[str, list[tuple[int, float]]]:
        """Coarse ``reward`` and ``component/<name>`` curves: the nearest recorded
        trainings' (:class:`~rf_gym.surrogate.curves.NearestCurves`), at ``frames``."""
        order = self.read_ahead(code)
        at = curve_frames(frames).astype(int).tolist()
        return {key: list(zip(at, values, strict=True))
                for key, values in self.nearest.curves(self.read(code), order,
                                                         components).items()}

    def flag_agreement(self) -> dict:
        """:func:`~rf_gym.surrogate.curves.flag_agreement` on the fitted records, run by run
        held out."""
        return flag_agreement(*self._fitted_on)

    def rank_correlation(self) -> float:
        """Spearman's rho of held-out predictions and real scores (grouped by run, every
        training of one code in one group)."""
        real, predicted = self.held_out
        return float(spearmanr(real, predicted).statistic)


def code_stream(code: str, components: int) -> int:
    """A number for a reward program (its canonical form: formatting and comments do not
    count), that seeds its draws together with the training seed."""
    digest = hashlib.sha256(f"{components}|{canonical_code(code)}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def held_out_predictions(x: np.ndarray, y: np.ndarray, groups: np.ndarray, seed: int = 0
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``(real, predicted)``: each training predicted by a model fitted without its run."""
    folds = GroupKFold(n_splits=min(HELD_OUT_FOLDS, len(set(groups.tolist()))))
    predicted = np.zeros_like(y)
    for train, test in folds.split(x, y, groups):
        predicted[test] = np.clip(_regressor(seed).fit(x[train], y[train]).predict(x[test]),
                                  0.0, 1.0)
    return y, predicted


def _median_shape(records: Sequence[Record]) -> np.ndarray | None:
    """The median score curve divided by its end, over records that logged one (None if
    too few did: no curve is made up)."""
    shapes = [np.array(r.curve) / r.curve[-1] for r in records
              if len(r.curve) == CURVE_POINTS and r.curve[-1] > 1e-3]
    if len(shapes) < MIN_RECORDS // 2:
        return None
    return np.clip(np.median(np.stack(shapes), axis=0), 0.0, None)


_FITTED: dict[tuple[str, str], Surrogate] = {}


def fitted(task: TaskSpec, records_path: str | None = None) -> Surrogate:
    """The surrogate of ``task`` fitted on a records file (default: the packaged records),
    fitted once per process."""
    path = str(records_path or stored.PACKAGED)
    key = (task.name, path)
    if key not in _FITTED:
        _FITTED[key] = Surrogate(task, load_records(path))
    return _FITTED[key]


@functools.lru_cache(maxsize=8)
def load_records(path: str) -> tuple[Record, ...]:
    return tuple(stored.load(path))

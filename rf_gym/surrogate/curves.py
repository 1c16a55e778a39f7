"""Coarse training curves for surrogate results: those of the nearest recorded trainings.

A real training's feedback shows the reward and each component's curve, and a designer reads
them (a component that stays flat, one that dominates the others). A surrogate result gets
them from the recorded trainings, not from a model: each component's curve is the one of the
recorded training nearest in code features among those with a component of that name (a
scikit-learn ``KDTree`` on standardized features: its queries run in one thread, where
``NearestNeighbors``' brute search starts OpenMP threads that cost milliseconds when called
now and then). The reward curve is the nearest recorded training's own, the reward as PPO
learned from it (scaled by the running return scale, as a training logs it), given only when
every component got a curve; a component that no recorded training has gets none. The copied
curves keep the recorded term's weight, not the new code's. :func:`flag_agreement` measures,
run by run held out, how often the copied curves raise the same flat and dominant flags as
the real ones.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.neighbors import KDTree
from sklearn.preprocessing import StandardScaler

from rf_gym.surrogate.records import Record
from rf_gym.training.feedback import component_shares, is_dominant, is_flat


class NearestCurves:
    """The curves of the recorded trainings nearest to a code (see the module docstring).

    Args:
        x: The records' code features, one row per record.
        records: The records (those without curves are left out).
    """

    NEAR = 16
    """Neighbours found ahead; a name none of them has makes the search go on to all."""

    def __init__(self, x: np.ndarray, records: Sequence[Record]) -> None:
        keep = [i for i, r in enumerate(records) if r.curves]
        self.records = [records[i] for i in keep]
        self.index = None
        if keep:
            scaler = StandardScaler().fit(x[keep])
            self.mean, self.scale = scaler.mean_, scaler.scale_
            self.index = KDTree(scaler.transform(x[keep]))

    def order(self, x: np.ndarray) -> list[int]:
        """The :data:`NEAR` nearest records, nearest first, for one code's features ``x``."""
        return self._query(x, min(self.NEAR, len(self.records)))

    def _query(self, x: np.ndarray, k: int) -> list[int]:
        if self.index is None:
            return []
        z = ((x - self.mean) / self.scale)[None, :]  # the fitted scaler's transform
        return self.index.query(z, k=k)[1][0].tolist()

    def curves(self, x: np.ndarray, order: Sequence[int], names: Sequence[str]
               ) -> dict[str, tuple[float, ...]]:
        """``reward`` and ``component/<name>`` curves for a code with features ``x``, its
        nearest records ``order`` (from :meth:`order`) and components ``names``."""
        out: dict[str, tuple[float, ...]] = {}
        for key in (f"component/{name}" for name in names):
            source = self._first_with(key, order)
            if source is None and len(order) < len(self.records):
                order = self._query(x, len(self.records))
                source = self._first_with(key, order)
            if source is not None:
                out[key] = source.curves[key]
        source = self._first_with("reward", order) if names and len(out) == len(names) \
            else None
        if source is not None:  # as a training logs it: scaled as PPO learned from it
            out["reward"] = source.curves["reward"]
        return out

    def _first_with(self, key: str, order: Sequence[int]) -> Record | None:
        return next((self.records[i] for i in order if key in self.records[i].curves), None)


def flags(curves: dict[str, Sequence[float]]) -> dict[str, tuple[bool, bool]]:
    """``name -> (flat, dominant)`` by the feedback's own rules, for component curves."""
    components = {k.split("/", 1)[1]: list(v) for k, v in curves.items()
                  if k.startswith("component/")}
    shares = component_shares(components)
    return {name: (is_flat(values), is_dominant(name, shares))
            for name, values in components.items()}


def flag_agreement(x: np.ndarray, records: Sequence[Record], groups: np.ndarray) -> dict:
    """How often curves copied from other runs' trainings flag a held-out training's
    components as its own curves do.

    Returns:
        ``components`` (with a real curve), ``covered`` (share that got a copied curve),
        and for ``flat`` and ``dominant``: ``agreement`` on the covered ones and ``base``,
        the agreement of always answering the commoner flag value.
    """
    real_flags, copied_flags, total = [], [], 0
    for group in np.unique(groups):
        inside = groups == group
        near = NearestCurves(x[~inside], [r for r, i in zip(records, inside, strict=True)
                                          if not i])
        for row in np.flatnonzero(inside):
            real = flags(records[row].curves)
            total += len(real)
            names = list(real)
            copied = flags(near.curves(x[row], near.order(x[row]), names))
            for name in names:
                if name in copied:
                    real_flags.append(real[name])
                    copied_flags.append(copied[name])
    out: dict = {"components": total, "covered": len(real_flags) / max(total, 1)}
    for k, label in enumerate(("flat", "dominant")):
        real = np.array([f[k] for f in real_flags], bool)
        copied = np.array([f[k] for f in copied_flags], bool)
        out[label] = {"agreement": float(np.mean(real == copied)) if len(real) else None,
                      "base": float(max(real.mean(), 1 - real.mean())) if len(real) else None,
                      "real_rate": float(real.mean()) if len(real) else None}
    return out

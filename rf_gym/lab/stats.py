"""Statistics of a comparison, from rliable (Agarwal et al., 2021).

Scores are a ``[runs, tasks]`` matrix per arm (a searcher, or a variant in an ablation): one
row per seed, one column per task, each entry a run's normalized re-evaluated score.
rliable gives the interquartile mean with stratified-bootstrap 95% confidence intervals over
runs and tasks, the probability that one arm improves on another (with its CI), and
performance profiles. Tables are written as Markdown and CSV, plots as PNG.
"""

from __future__ import annotations

import csv
import itertools
from collections.abc import Mapping
from pathlib import Path

import numpy as np

REPS = 2000
"""Bootstrap resamples."""
PER_TASK_COLUMNS = ["task", "arm", "profile", "runs", "re-evaluated score", "search's own best",
                    "random-normalized", "human-normalized", "failed candidates", "tokens",
                    "cost"]
"""The columns of a comparison's per-task table."""


def _rly():
    from rliable import library, metrics

    return library, metrics


def aggregates(scores: Mapping[str, np.ndarray], reps: int = REPS, seed: int = 0) -> dict:
    """``{arm: {"IQM": (point, lo, hi), "Mean": ..., "Median": ...}}`` with 95% CIs."""
    rly, metrics = _rly()
    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global stream
    fn = lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x),  # noqa: E731
                             metrics.aggregate_median(x)])
    points, cis = rly.get_interval_estimates(dict(scores), fn, reps=reps)
    return {arm: {name: (float(points[arm][i]), float(cis[arm][0, i]), float(cis[arm][1, i]))
                  for i, name in enumerate(("IQM", "Mean", "Median"))} for arm in scores}


def improvement(scores: Mapping[str, np.ndarray], reps: int = REPS, seed: int = 0) -> dict:
    """``{(a, b): (P(a > b), lo, hi)}`` for every ordered pair of arms."""
    rly, metrics = _rly()
    np.random.seed(seed)
    pairs = {f"{a},{b}": (scores[a], scores[b])
             for a, b in itertools.permutations(scores, 2)}
    if not pairs:
        return {}
    points, cis = rly.get_interval_estimates(pairs, metrics.probability_of_improvement,
                                             reps=reps)
    return {tuple(k.split(",", 1)): (float(np.squeeze(points[k])),
                                      *(float(v) for v in np.ravel(cis[k])[:2]))
            for k in pairs}


def markdown(rows: list[dict], columns: list[str]) -> str:
    """A Markdown table of ``rows`` (dicts) in ``columns`` order."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(str(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def write_table(rows: list[dict], columns: list[str], path: Path, note: str = "") -> str:
    """Writes ``path.md`` and ``path.csv``; returns the Markdown. A ``note`` (e.g. that the
    scores are a surrogate's) heads both files (in the CSV as a ``#`` comment line)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = markdown(rows, columns)
    if note:
        text = f"{note}\n\n{text}"
    path.with_suffix(".md").write_text(text + "\n")
    with path.with_suffix(".csv").open("w", newline="") as f:
        if note:
            f.write(f"# {note}\n")
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return text


def aggregate_rows(agg: dict) -> list[dict]:
    return [{"arm": arm, **{k: f"{v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}]" for k, v in m.items()}}
            for arm, m in agg.items()]


def improvement_rows(poi: dict) -> list[dict]:
    return [{"arm": a, "over": b, "P(improvement)": f"{p:.2f} [{lo:.2f}, {hi:.2f}]"}
            for (a, b), (p, lo, hi) in poi.items()]


def plot_intervals(agg: dict, path: Path) -> Path:
    """IQM, mean and median with their CIs, one row per arm."""
    plt = _pyplot()
    arms = list(agg)
    fig, axes = plt.subplots(1, 3, figsize=(11, 0.6 * len(arms) + 1.4), squeeze=False)
    for ax, name in zip(axes[0], ("IQM", "Mean", "Median"), strict=True):
        for y, arm in enumerate(arms):
            point, lo, hi = agg[arm][name]
            ax.plot([lo, hi], [y, y], lw=6, alpha=0.5)
            ax.plot([point], [y], "k|", ms=14)
        ax.set_yticks(range(len(arms)), arms if name == "IQM" else [""] * len(arms))
        ax.set_title(name)
        ax.grid(alpha=0.3, axis="x")
    axes[0][1].set_xlabel("normalized score (95% stratified-bootstrap CI)")
    return _save(fig, path)


def plot_profiles(scores: Mapping[str, np.ndarray], path: Path, seed: int = 0) -> Path:
    """Performance profiles: the fraction of runs above each normalized score."""
    rly, _ = _rly()
    plt = _pyplot()
    np.random.seed(seed)  # the same bands, and the same file, from the same scores
    finite = np.concatenate([v.ravel() for v in scores.values()])
    taus = np.linspace(min(0.0, float(np.nanmin(finite))), max(1.0, float(np.nanmax(finite))),
                       81)
    profiles, cis = rly.create_performance_profile(dict(scores), taus, reps=200)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for arm in scores:
        ax.plot(taus, profiles[arm], label=arm)
        ax.fill_between(taus, cis[arm][0], cis[arm][1], alpha=0.2)
    ax.set_xlabel("normalized score τ")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    fig.clf()
    return path

"""Plots of runs: the best scaled score against the candidates trained."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def plot_curves(runs: Sequence[dict[str, Any]], path: Path, simulated: str = "") -> Path:
    """One panel per task; per arm (or agent), the mean ± std over runs of the best scaled
    score after each candidate (the searches' own, single-seed scores). ``simulated`` (the
    surrogate's note) puts "surrogate, not trained" in every title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in runs))
    fig, axes = plt.subplots(1, max(len(tasks), 1), figsize=(4.5 * max(len(tasks), 1), 3.6),
                             squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=False):
        mine = [r for r in runs if r["task"] == task]
        for label in dict.fromkeys(r.get("arm", r["agent"]) for r in mine):
            curves = [r["best_scaled_score_curve"] for r in mine
                      if r.get("arm", r["agent"]) == label]
            length = min(len(c) for c in curves)
            if not length:
                continue
            values = np.array([c[:length] for c in curves])
            x = np.arange(1, length + 1)
            mean, std = values.mean(0), values.std(0)
            ax.plot(x, mean, label=label)
            ax.fill_between(x, mean - std, mean + std, alpha=0.2)
        ax.set_title(f"{task} (surrogate: predicted, not trained)" if simulated else task,
                     fontsize=9 if simulated else None)
        ax.set_xlabel("candidates trained")
        ax.set_ylabel("best scaled score (search's own)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

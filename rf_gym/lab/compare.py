"""Comparing searchers: every agent, the same task, designer, budget and seeds."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import envs
from rf_gym.executors import ProcessExecutor
from rf_gym.lab.normalize import human_normalized, reference_scores
from rf_gym.lab.runs import LabConfig, RunConfig, run_search

DEFAULT_FOLDER = Path("runs/compare")


@dataclasses.dataclass(frozen=True)
class CompareConfig(LabConfig):
    """Several searchers on one task, with equal budgets, designer and seeds; the search
    options apply to every run, and ``run_dir`` is the comparison's folder."""

    agents: tuple[str, ...] = ("mcts", "greedy", "evolutionary", "random")
    """Searchers to compare."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Run seeds, the same for every searcher."""
    normalize: bool = True
    """Also train the native- and sparse-reward references for human-normalized scores."""

    def folder(self) -> Path:
        """The comparison folder: ``run_dir``, or ``runs/compare``."""
        return self.run_dir or DEFAULT_FOLDER

    def run_config(self, agent: str, seed: int) -> RunConfig:
        """The config of one of the comparison's runs."""
        fields = {f.name for f in dataclasses.fields(LabConfig)}
        shared = {k: v for k, v in self._shallow().items() if k in fields}
        shared["run_dir"] = self.folder() / self.task / f"{agent}-s{seed}"
        return RunConfig(**shared, agent=agent, seed=seed)


def compare(cfg: CompareConfig, make_agent: Callable[[str, int], Any] | None = None,
            progress: bool = True, **parts: Any) -> dict[str, Any]:
    """Runs every (agent, seed); returns and writes the per-run best-so-far curves."""
    runs: dict[str, list[dict[str, Any]]] = {}
    for agent_name in cfg.agents:
        for seed in cfg.seeds:
            run_cfg = cfg.run_config(agent_name, seed)
            agent = make_agent(agent_name, seed) if make_agent else run_cfg.make_agent()
            summary = run_search(run_cfg, agent, progress=progress, **parts)
            runs.setdefault(agent_name, []).append(summary)
    result = {"config": cfg.to_dict(), "runs": runs}
    if cfg.normalize:
        result["reference"] = _reference(cfg)
    result["table"] = summarize(result)
    out = cfg.folder()
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{cfg.task}-results.json").write_text(json.dumps(result, indent=2, default=str))
    return result


def _reference(cfg: CompareConfig) -> dict[str, float | None]:
    frames = cfg.frames_per_candidate or envs.make_task(cfg.task).frames_per_candidate
    with ProcessExecutor(workers=cfg.workers) as executor:
        return reference_scores(cfg.task, frames, list(cfg.seeds), executor,
                                cache=cfg.folder() / "reference_scores.json")


def summarize(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per agent: final best scaled and human-normalized score, mean ± std."""
    ref = result.get("reference")
    rows = []
    for agent_name, summaries in result["runs"].items():
        scaled = [s["best_scaled_score_curve"][-1] if s["best_scaled_score_curve"] else 0.0
                  for s in summaries]
        raw = [s["best"]["score"] if s["best"] else math.nan for s in summaries]
        row = {"agent": agent_name, "runs": len(summaries),
               "best_scaled_mean": float(np.mean(scaled)), "best_scaled_std": float(np.std(scaled)),
               "failed_candidates": sum(s["failed"] for s in summaries)}
        if ref:
            hns = [human_normalized(x, ref) for x in raw]
            row["human_normalized_mean"] = float(np.nanmean(hns)) if hns else math.nan
            row["human_normalized_std"] = float(np.nanstd(hns)) if hns else math.nan
        rows.append(row)
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of :func:`summarize` rows."""
    lines = [f"{'agent':<14} {'runs':>4} {'best scaled':>16} {'human-normalized':>18} "
             f"{'failed':>6}"]
    for r in rows:
        hn = (f"{r['human_normalized_mean']:.3f} ± {r['human_normalized_std']:.3f}"
              if "human_normalized_mean" in r else "-")
        lines.append(f"{r['agent']:<14} {r['runs']:>4} "
                     f"{r['best_scaled_mean']:.3f} ± {r['best_scaled_std']:.3f}   {hn:>18} "
                     f"{r['failed_candidates']:>6}")
    return "\n".join(lines)


def plot_curves(results: list[dict[str, Any]], path: Path) -> Path:
    """Best scaled score against candidates used, one panel per task, mean ± std per agent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 3.6), squeeze=False)
    for ax, result in zip(axes[0], results, strict=True):
        for agent_name, summaries in result["runs"].items():
            curves = np.array([s["best_scaled_score_curve"] for s in summaries])
            x = np.arange(1, curves.shape[1] + 1)
            mean, std = curves.mean(0), curves.std(0)
            ax.plot(x, mean, label=agent_name)
            ax.fill_between(x, mean - std, mean + std, alpha=0.2)
        ax.set_title(result["config"]["task"])
        ax.set_xlabel("candidates trained")
        ax.set_ylabel("best scaled score")
        ax.grid(alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

"""The page of ``benchmarks/pruning.py``: what early stopping saves, at what cost."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Early stopping"
SOURCES = ("pruning",)


def render(results: dict[str, dict]) -> str:
    result = results["pruning"]
    lines = header(
        "Early stopping: the median pruner", results,
        f"`--pruner median` (off by default) stops a training at a checkpoint where its score "
        "trails the median of the earlier candidates there, as Optuna's `MedianPruner` does; "
        "the node keeps its partial score, its feedback says so, and its status is `pruned` "
        f"(scored for the agents, never the run's best). The same searches (`{result['agent']}`"
        f", budget {result['budget']}, {result['frames_per_candidate']:,} frames a candidate, "
        f"search seeds {', '.join(map(str, result['seeds']))}, real PPO trainings) run with "
        "and without it; each run's best reward is re-evaluated on the same fresh seeds.")
    rows = []
    for task, row in result["tasks"].items():
        none, median = row["best_scaled_none"], row["best_scaled_median"]
        low, high = row["best_scaled_diff_ci95"]
        rows.append([task, f"{row['frames_ratio']:.2f}x", f"{row['search_time_ratio']:.2f}x",
                     f"{row['pruned_share']:.0%}",
                     f"{sum(none) / len(none):.3f} -> {sum(median) / len(median):.3f}",
                     f"{row['best_scaled_diff']:+.3f} [{low:+.3f}, {high:+.3f}]"])
    lines += table(["task", "training frames, median / none", "search wall time, median / none",
                    "candidates pruned", "re-evaluated best (scaled), none -> median",
                    "paired difference [95% CI]"], rows)
    lines += ["", "Each checkpoint is a full evaluation of the policy, and a search step waits "
              "for its slowest training, so a candidate stopped early frees its worker for "
              "nothing until the step ends: the pruner pays where evaluations are cheap "
              "against training and trainings do not run in lockstep."]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    return "; ".join(f"{task}: {row['frames_ratio']:.2f}x the frames, "
                     f"{row['search_time_ratio']:.2f}x the wall time, best "
                     f"{row['best_scaled_diff']:+.3f}"
                     for task, row in results["pruning"]["tasks"].items())

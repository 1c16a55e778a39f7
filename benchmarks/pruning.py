"""Early stopping: compute saved by the median pruner, at what cost in final best score.

The same searches (agent, task, seed, budget, offline programmatic designer, real PPO
trainings) run with ``pruner=none`` and ``pruner=median``; each run's best reward is
re-evaluated on fresh seeds (the same for both arms, not counted as search compute). Reported
per task: training frames and wall time of the search with the pruner as a ratio of those
without it, the re-evaluated best score of both arms, and a 95% bootstrap CI (scipy) of the
paired difference over seeds.

Usage:
    python benchmarks/pruning.py [--tasks ...] [--seeds 0 1 2] [--budget 16]
    python benchmarks/pruning.py --quick     # one task, 2 seeds, budget 8 (a few minutes)
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import stats

from rf_gym.lab.runs import RunConfig, run_search

TASKS = ("cartpole-swingup", "pendulum-swingup")


def one_run(task: str, agent: str, seed: int, budget: int, frames: int, pruner: str,
            reeval: int, folder: Path) -> dict:
    cfg = RunConfig.of(task=task, agent=agent, seed=seed, budget=budget,
                       frames_per_candidate=frames, pruner=pruner, cache=False, report=False,
                       reeval_seeds=reeval, run_dir=folder, slots=2)
    start = time.perf_counter()
    summary = run_search(cfg, progress=False)
    wall = time.perf_counter() - start
    best = summary.get("reevaluation") or {}
    return {"frames": summary["frames"], "pruned": summary["pruned"],
            "search_wall_s": summary["wall_time_this_process"], "wall_s": wall,
            "best_scaled": best.get("scaled_mean", float("nan"))}


def paired_ci(a: list[float], b: list[float]) -> tuple[float, float, float]:
    """Mean of ``b - a`` and its 95% bootstrap CI (percentile; the point when n < 2)."""
    diff = np.asarray(b) - np.asarray(a)
    if len(diff) < 2:
        return float(diff.mean()), float(diff.mean()), float(diff.mean())
    ci = stats.bootstrap((diff,), np.mean, confidence_level=0.95, n_resamples=2000,
                         method="percentile", random_state=0).confidence_interval
    return float(diff.mean()), float(ci.low), float(ci.high)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--agent", default="greedy")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=16)
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--reeval-seeds", type=int, default=3)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.quick:
        args.tasks, args.seeds, args.budget, args.frames = args.tasks[:1], [0, 1], 8, 32_768
        args.reeval_seeds = 2
    out = {"agent": args.agent, "budget": args.budget, "frames_per_candidate": args.frames,
           "seeds": args.seeds, "tasks": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            arms = {p: [one_run(task, args.agent, s, args.budget, args.frames, p,
                                args.reeval_seeds, Path(tmp) / f"{task}-{p}-{s}")
                        for s in args.seeds] for p in ("none", "median")}
            off, on = arms["none"], arms["median"]
            diff, low, high = paired_ci([r["best_scaled"] for r in off],
                                        [r["best_scaled"] for r in on])
            row = {
                "frames_ratio": sum(r["frames"] for r in on) / sum(r["frames"] for r in off),
                "search_time_ratio": sum(r["search_wall_s"] for r in on)
                / sum(r["search_wall_s"] for r in off),
                "pruned_share": sum(r["pruned"] for r in on) / (args.budget * len(on)),
                "best_scaled_none": [round(r["best_scaled"], 4) for r in off],
                "best_scaled_median": [round(r["best_scaled"], 4) for r in on],
                "best_scaled_diff": diff, "best_scaled_diff_ci95": [low, high]}
            out["tasks"][task] = row
            print(f"{task}: frames x{row['frames_ratio']:.2f}, search time "
                  f"x{row['search_time_ratio']:.2f}, {row['pruned_share']:.0%} pruned; best "
                  f"(re-evaluated, scaled) {np.mean(row['best_scaled_none']):.3f} -> "
                  f"{np.mean(row['best_scaled_median']):.3f}, difference {diff:+.3f} "
                  f"[{low:+.3f}, {high:+.3f}]", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()

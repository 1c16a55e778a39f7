"""Search efficiency: every searcher on several tasks at equal budgets and seeds.

The comparison the README reports: the offline programmatic designer, real PPO trainings,
every run's best reward re-evaluated on fresh seeds, references trained at the same frames
and seeds, and rliable's IQM with stratified-bootstrap 95% CIs (see ``rf_gym.lab.compare``).
It is ``rf-gym compare`` with the suite's settings; the folder holds every table and plot.

Usage:
    python benchmarks/search_efficiency.py [--tasks ...] [--seeds 0 1 2 3 4] [--budget 32]
    python benchmarks/search_efficiency.py --quick      # one task, 2 seeds, budget 8
The last line is one JSON object (the aggregate and the per-task table).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from rf_gym.lab.compare import CompareConfig, compare
from rf_gym.lab.stats import aggregate_rows, markdown

TASKS = ("cartpole-swingup", "cartpole-balance", "cheetah-run")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--agents", nargs="+", default=["mcts", "greedy", "evolutionary",
                                                         "random"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--budget", type=int, default=32)
    parser.add_argument("--frames", type=int, default=None,
                        help="frames per candidate (default: each task's own)")
    parser.add_argument("--reeval-seeds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/search_efficiency"))
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.quick:
        args.tasks, args.seeds, args.budget, args.reeval_seeds = ["cartpole-balance"], [0, 1], \
            8, 2
        args.frames = args.frames or 32768
    cfg = CompareConfig(tasks=tuple(args.tasks), agents=tuple(args.agents), budget=args.budget,
                        seeds=tuple(args.seeds), frames_per_candidate=args.frames,
                        reeval_seeds=args.reeval_seeds, run_dir=args.out)
    start = time.perf_counter()
    result = compare(cfg, progress=False)
    print(markdown(result["per_task"], ["task", "arm", "re-evaluated score",
                                        "search's own best", "random-normalized",
                                        "human-normalized"]))
    if "aggregate" in result:
        print(markdown(aggregate_rows(result["aggregate"]), ["arm", "IQM", "Mean", "Median"]))
    print(f"{time.perf_counter() - start:.0f} s in all; folder {args.out}")
    print(json.dumps({"aggregate": result.get("aggregate"), "per_task": result["per_task"],
                      "training_cache": result.get("training_cache")}, default=str))


if __name__ == "__main__":
    main()

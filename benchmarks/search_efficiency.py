"""Search efficiency: every searcher, equal budgets, on several tasks and seeds.

With the offline programmatic designer (no LLM), real PPO trainings. For each task: the best
scaled and human-normalized score against candidates used, per agent, as a table and a PNG
(`runs/search_efficiency/curves.png`). Usage:
    python benchmarks/search_efficiency.py [--tasks ...] [--seeds 0 1 2] [--budget 16]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import agents
from rf_gym.lab.compare import CompareConfig, compare, format_table, plot_curves

TASKS = ("cartpole-swingup", "pendulum-swingup", "cartpole-balance")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--agents", nargs="+", default=agents.list_agents())
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=16)
    parser.add_argument("--frames", type=int, default=16384)
    parser.add_argument("--out", type=Path, default=Path("runs/search_efficiency"))
    args = parser.parse_args()
    results, start = [], time.perf_counter()
    for task in args.tasks:
        cfg = CompareConfig(task=task, agents=tuple(args.agents), budget=args.budget,
                            seeds=tuple(args.seeds), frames_per_candidate=args.frames,
                            run_dir=args.out)
        result = compare(cfg, progress=False)
        results.append(result)
        print(f"\n== {task} (budget {args.budget}, frames {args.frames}, seeds {args.seeds}; "
              f"reference {result.get('reference')})")
        print(format_table(result["table"]), flush=True)
    png = plot_curves(results, args.out / "curves.png")
    print(f"\nplot: {png}  total wall time: {time.perf_counter() - start:.0f} s")
    print(json.dumps({r["config"]["task"]: r["table"] for r in results}))


if __name__ == "__main__":
    main()

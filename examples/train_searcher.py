"""Train a reward-design searcher by RL on the surrogate meta-environment, and save it.

The searcher is ``sb3_contrib.MaskablePPO`` with the node-sharing policy of
``agents.learned_policy``, on ``rf_gym.meta.rl.FlatActions`` over the surrogate executor (a
meta-step costs milliseconds: no policy is trained inside), one env per training task. The
episode's return is the surrogate's noise-free estimate of the best node's score when the
budget is spent (paid step by step, as it changes): the analogue of the re-evaluated score a
real run reports, so the searcher cannot profit from a lucky draw. The saved file is what
``--agent learned --agent-file`` loads, for ``rf-gym run`` and ``rf-gym compare`` with real
trainings.

    python examples/train_searcher.py                       # ~10 min on 2 cores
    python examples/train_searcher.py --steps 384 --short-training --eval-seeds 8 --out /tmp/s.zip

``--short-training`` uses ``agents.learned_policy.SHORT_TRAINING``, the settings for a
training of a few hundred meta-steps (each step scored by its own gain, updates on whole
rollouts, the value head started at zero); without it, the settings the packaged searcher
was trained with.

It ends by scoring the saved searcher against the random agent on each training task, on
the surrogate (estimates, not trainings); the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import agents
from agents.learned_policy import SHORT_TRAINING, train_on_surrogate
from rf_gym.meta.rl import best_estimates
from rf_gym.surrogate import surrogate_tasks

TASKS = ("cartpole-swingup", "reacher-easy", "finger-spin")


def train(tasks, budget: int, steps: int, seed: int, out: Path, settings: dict) -> Path:
    model = train_on_surrogate(tasks, budget, steps, seed, **settings)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--budget", type=int, default=16)
    parser.add_argument("--steps", type=int, default=30_000, help="meta-steps of training")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--short-training", action="store_true",
                        help="the learner settings for a few hundred meta-steps")
    parser.add_argument("--eval-seeds", type=int, default=20)
    parser.add_argument("--against", nargs="*", default=["random"],
                        help="agents to score beside the learned one (e.g. mcts greedy)")
    parser.add_argument("--out", type=Path, default=Path("runs/learned_searcher.zip"))
    args = parser.parse_args()
    unknown = sorted(set(args.tasks) - set(surrogate_tasks()))
    if unknown:
        parser.error(f"--tasks: the surrogate has recorded trainings of {surrogate_tasks()} "
                     f"only, got {unknown}")
    if args.steps < 1 or args.eval_seeds < 1 or args.budget < 1:
        parser.error(f"--steps, --eval-seeds and --budget must be >= 1, got {args.steps}, "
                     f"{args.eval_seeds} and {args.budget}")
    start = time.perf_counter()
    settings = dict(SHORT_TRAINING) if args.short_training else {}
    path = train(args.tasks, args.budget, args.steps, args.seed, args.out, settings)
    trained_s = time.perf_counter() - start
    print(f"trained {args.steps} meta-steps in {trained_s:.0f} s; saved {path}")
    seeds = range(1000, 1000 + args.eval_seeds)  # not the training episodes' seeds
    report = {"steps": args.steps, "settings": settings or "shipped",
              "train_seconds": trained_s, "budget": args.budget,
              "path": str(path), "scores": "surrogate estimates, not trainings", "tasks": {}}
    for task in args.tasks:
        row = {}
        for name in ("learned", *args.against):
            agent = agents.make(name, path=path) if name == "learned" else agents.make(name)
            row[name] = float(np.mean(best_estimates(agent, task, args.budget, seeds)))
        report["tasks"][task] = row
        print(f"{task}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items()) +
              f" (mean estimated best over {args.eval_seeds} searches)")
    print(json.dumps(report))


if __name__ == "__main__":
    main()

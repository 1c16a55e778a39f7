"""How much a short training of the learned searcher gains over random, training seed by
training seed, on the surrogate.

For each training seed, a searcher is trained for ``--steps`` meta-steps on one task's
surrogate meta-env (``agents.learned_policy.train_on_surrogate``: the example's training,
with any of its settings replaced, at ``--train-budget``), then it and the random agent
search the same ``--searches`` seeds at budget 16. The figure is the gain in the
surrogate's noise-free estimate of the best node, with its paired standard error. The
spread across training seeds is the training's own: the same searches score every
searcher.

    python benchmarks/learned_searcher.py --steps 384 --searches 400          # ~5 min
    python benchmarks/learned_searcher.py --steps 384 --n-steps 32
    python benchmarks/learned_searcher.py --quick                               # ~30 s

The README's session-9 table is this benchmark at 384 and 768 meta-steps. The scores are
surrogate estimates, not trainings. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import agents
from agents.learned_policy import train_on_surrogate
from rf_gym.rl import best_estimates
from rf_gym.surrogate import surrogate_tasks

BUDGET = 16
FIRST_SEARCH = 1000  # not the training episodes' seeds, as in examples/train_searcher.py


def gains(task: str, steps: int, training_seeds: list[int], searches: int,
          settings: dict, train_budget: int = BUDGET, deterministic: bool = False) -> dict:
    seeds = range(FIRST_SEARCH, FIRST_SEARCH + searches)
    random = np.array(best_estimates(agents.make("random"), task, BUDGET, seeds))
    print(f"random: {random.mean():.4f} over {searches} searches", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for seed in training_seeds:
            start = time.perf_counter()
            path = Path(folder) / f"searcher{seed}.zip"
            train_on_surrogate([task], train_budget, steps, seed, **settings).save(path)
            trained = time.perf_counter() - start
            searcher = agents.make("learned", path=path, deterministic=deterministic)
            learned = np.array(best_estimates(searcher, task, BUDGET, seeds))
            diff = learned - random
            rows.append({"seed": seed, "gain": float(diff.mean()),
                         "se": float(diff.std() / np.sqrt(searches)),
                         "train_seconds": trained})
            print(json.dumps(rows[-1]), flush=True)
    per_seed = np.array([row["gain"] for row in rows])
    spread = per_seed.std(ddof=1) / np.sqrt(len(per_seed)) if len(per_seed) > 1 else None
    return {"task": task, "steps": steps, "train_budget": train_budget, "search_budget": BUDGET,
            "deterministic": deterministic,
            "searches": searches, "settings": settings,
            "random": float(random.mean()), "training_seeds": rows,
            "above_random": int((per_seed > 0).sum()), "mean_gain": float(per_seed.mean()),
            "se_across_seeds": None if spread is None else float(spread),
            "scores": "surrogate estimates, not trainings"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole-swingup")
    parser.add_argument("--steps", type=int, default=384, help="meta-steps of each training")
    parser.add_argument("--training-seeds", type=int, nargs="+", default=list(range(8)))
    parser.add_argument("--searches", type=int, default=200,
                        help="searches that score each searcher and random")
    parser.add_argument("--train-budget", type=int, default=BUDGET,
                        help="the budget of the training episodes (the searches use 16)")
    parser.add_argument("--n-steps", type=int, default=None,
                        help="meta-steps per rollout (the shipped setting: 4 episodes)")
    parser.add_argument("--clip-range", type=float, default=None)
    parser.add_argument("--learning-rate", type=float, default=None)
    parser.add_argument("--epochs", type=int, default=None, help="epochs per rollout")
    parser.add_argument("--batch-size", type=int, default=None, help="minibatch size")
    parser.add_argument("--deterministic", action="store_true",
                        help="the trained searchers take their most likely legal action "
                             "instead of sampling one")
    parser.add_argument("--quick", action="store_true",
                        help="two training seeds, 50 searches")
    args = parser.parse_args()
    if args.steps < 1 or args.searches < 2 or args.train_budget < 1:
        parser.error(f"--steps and --train-budget must be >= 1 and --searches >= 2, got "
                     f"{args.steps}, {args.train_budget} and {args.searches}")
    if args.task not in surrogate_tasks():
        parser.error(f"--task: the surrogate has recorded trainings of "
                     f"{surrogate_tasks()} only, got {args.task!r}")
    if args.quick:
        args.training_seeds, args.searches = args.training_seeds[:2], 50
    settings = {k: v for k, v in (("n_steps", args.n_steps), ("clip_range", args.clip_range),
                                  ("learning_rate", args.learning_rate),
                                  ("n_epochs", args.epochs), ("batch_size", args.batch_size))
                if v is not None}
    bad = {k: v for k, v in settings.items() if not v > 0}
    if bad:
        parser.error(f"the learner's settings must be > 0, got {bad}")
    torch.set_num_threads(1)
    report = gains(args.task, args.steps, args.training_seeds, args.searches, settings,
                   args.train_budget, args.deterministic)
    print(f"{args.task}, {args.steps} meta-steps: {report['above_random']} of "
          f"{len(args.training_seeds)} training seeds above random, mean gain "
          f"{report['mean_gain']:+.4f}", flush=True)
    print(json.dumps(report))


if __name__ == "__main__":
    main()

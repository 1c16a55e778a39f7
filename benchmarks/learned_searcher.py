"""How much a short training of the learned searcher gains over random, training seed by
training seed, on the surrogate.

For each training seed, a searcher is trained for ``--steps`` meta-steps on one task's
surrogate meta-env (``agents.learned_policy.train_on_surrogate``: the example's training,
with any of its settings replaced, at ``--train-budget``), then it and the random agent
search the same ``--searches`` seeds at budget 16. The figure is the gain in the
surrogate's noise-free estimate of the best node, with its paired standard error. The
spread across training seeds is the training's own: the same searches score every
searcher.

    python benchmarks/learned_searcher.py --steps 384 --searches 400          # ~8 min
    python benchmarks/learned_searcher.py --steps 384 --n-steps 32
    python benchmarks/learned_searcher.py --short-training --searches 400      # ~8 min
    python benchmarks/learned_searcher.py --short-training --value-head pytorch
    python benchmarks/learned_searcher.py --quick                               # ~20 s

Each searcher's share of each operator is printed with its gain, and so is what each
operator's steps gain under random choice, which is what a training scored step by step
(``--gamma 0``) learns from. The scores are surrogate estimates, not trainings. The last
line is one JSON object.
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
from agents.learned_policy import SHORT_TRAINING, train_on_surrogate
from rf_gym.meta.rl import best_estimates, surrogate_env
from rf_gym.search.operators import OPERATORS
from rf_gym.surrogate import surrogate_tasks

BUDGET = 16
FIRST_SEARCH = 1000  # not the training episodes' seeds, as in examples/train_searcher.py


def shares(counts: np.ndarray) -> dict[str, float]:
    """Each operator's share of ``counts`` (one count per operator)."""
    return {op.name: round(int(c) / max(int(counts.sum()), 1), 3)
            for op, c in zip(OPERATORS, counts, strict=True)}


class CountsOperators:
    """An agent as it is, counting the operators of the actions it takes."""

    def __init__(self, agent) -> None:
        self.agent, self.counts = agent, np.zeros(len(OPERATORS), int)

    def reset(self, seed=None) -> None:
        self.agent.reset(seed=seed)

    def act(self, obs, info):
        action = self.agent.act(obs, info)
        self.counts[int(action["operator"])] += 1
        return action


def random_searches(task: str, seeds) -> tuple[np.ndarray, dict, dict]:
    """The random agent's searches, scored step by step: each search's final best estimate
    (what ``best_estimates`` reads), its operators' shares, and per operator the mean gain
    in the best node's noise-free estimate of the steps that applied it, less the mean gain
    of all steps at the same point of the search: what a searcher that scores each step by
    its own gain (``--gamma 0``) learns from."""
    agent = agents.make("random")
    env = surrogate_env(task, BUDGET).env  # its reward is the step's gain; dict actions
    finals, rows = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        agent.reset(seed=seed)
        done, t = False, 0
        while not done:
            action = agent.act(obs, info)
            obs, gain, terminated, truncated, info = env.step(action)
            rows.append((t, int(action["operator"]), gain))
            done, t = terminated or truncated, t + 1
        finals.append(env.last)  # the estimate after the last step
    env.close()
    t, op, gain = (np.array(c) for c in zip(*rows, strict=True))
    step_mean = np.array([gain[t == i].mean() for i in range(t.max() + 1)])
    relative = gain - step_mean[t]
    paid = {o.name: float(relative[op == o.index].mean()) for o in OPERATORS
            if (op == o.index).any()}
    return np.array(finals), shares(np.bincount(op, minlength=len(OPERATORS))), paid


def gains(task: str, steps: int, training_seeds: list[int], searches: int,
          settings: dict, train_budget: int = BUDGET, deterministic: bool = False) -> dict:
    seeds = range(FIRST_SEARCH, FIRST_SEARCH + searches)
    random, chance, paid = random_searches(task, seeds)
    print(f"random: {random.mean():.4f} over {searches} searches, operators {chance}, "
          f"gain per step by operator {json.dumps(paid)}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for seed in training_seeds:
            start = time.perf_counter()
            path = Path(folder) / f"searcher{seed}.zip"
            train_on_surrogate([task], train_budget, steps, seed, **settings).save(path)
            trained = time.perf_counter() - start
            searcher = CountsOperators(agents.make("learned", path=path,
                                                   deterministic=deterministic))
            learned = np.array(best_estimates(searcher, task, BUDGET, seeds))
            diff = learned - random
            rows.append({"seed": seed, "gain": float(diff.mean()),
                         "se": float(diff.std() / np.sqrt(searches)),
                         "train_seconds": trained, "operators": shares(searcher.counts)})
            print(json.dumps(rows[-1]), flush=True)
    per_seed = np.array([row["gain"] for row in rows])
    spread = per_seed.std(ddof=1) / np.sqrt(len(per_seed)) if len(per_seed) > 1 else None
    return {"task": task, "steps": steps, "train_budget": train_budget, "search_budget": BUDGET,
            "deterministic": deterministic,
            "searches": searches, "settings": settings,
            "random": float(random.mean()), "random_operators": chance,
            "random_gain_per_step_by_operator": paid,
            "training_seeds": rows,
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
    parser.add_argument("--short-training", action="store_true",
                        help="start from agents.learned_policy.SHORT_TRAINING (the settings "
                             "for a few hundred meta-steps) instead of the shipped ones; the "
                             "options below still replace any of them")
    parser.add_argument("--n-steps", type=int, default=None,
                        help="meta-steps per rollout (the shipped setting: 4 episodes)")
    parser.add_argument("--clip-range", type=float, default=None)
    parser.add_argument("--learning-rate", type=float, default=None)
    parser.add_argument("--epochs", type=int, default=None, help="epochs per rollout")
    parser.add_argument("--batch-size", type=int, default=None, help="minibatch size")
    parser.add_argument("--gamma", type=float, default=None,
                        help="the discount, in [0, 1] (shipped: 1, the episode's return); 0 "
                             "scores each meta-step by its own gain in the best estimate")
    parser.add_argument("--gae-lambda", type=float, default=None,
                        help="GAE's lambda, in [0, 1] (shipped: 0.95); 0 scores each "
                             "meta-step by its own reward and the value of the next tree")
    parser.add_argument("--value-head", choices=("pytorch", "zero"), default=None,
                        help="the value head's initial output layer: PyTorch's default (as "
                             "shipped) or zero (as in SHORT_TRAINING)")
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
    chosen = {k: v for k, v in (("n_steps", args.n_steps), ("clip_range", args.clip_range),
                                ("learning_rate", args.learning_rate),
                                ("n_epochs", args.epochs), ("batch_size", args.batch_size))
              if v is not None}
    bad = {k: v for k, v in chosen.items() if not v > 0}
    if bad:
        parser.error(f"the learner's settings must be > 0, got {bad}")
    settings = {**(SHORT_TRAINING if args.short_training else {}), **chosen}
    for key in ("gamma", "gae_lambda"):
        value = getattr(args, key)
        if value is not None:
            if not 0.0 <= value <= 1.0:
                parser.error(f"--{key.replace('_', '-')} must be in [0, 1], got {value}")
            settings[key] = value
    if args.value_head is not None:
        settings["policy_kwargs"] = dict(zero_value_head=args.value_head == "zero")
    torch.set_num_threads(1)
    report = gains(args.task, args.steps, args.training_seeds, args.searches, settings,
                   args.train_budget, args.deterministic)
    print(f"{args.task}, {args.steps} meta-steps: {report['above_random']} of "
          f"{len(args.training_seeds)} training seeds above random, mean gain "
          f"{report['mean_gain']:+.4f}", flush=True)
    print(json.dumps(report))


if __name__ == "__main__":
    main()

"""Time to the plateau: whether a candidate's training gets to the native reward's plateau,
and how soon.

Per task, with the defaults (one worker, one core, the native reward), one training per seed
at the task's default frames per candidate, evaluated every :data:`EVAL_EVERY` frames besides
its final evaluation (the evaluations run their own simulator copies and change nothing in
the training):

* ``plateau_seconds``: per seed, the training seconds (collection and updates) until an
  evaluation first scores at least the task's :data:`TARGETS` value; None for a seed that
  did not get there within its candidate's frames. ``plateau_seconds_median`` is their
  median when at least half the seeds got there (a seed that did not counts as infinitely
  late), ``plateau_reached`` how many did, out of ``plateau_seeds``;
* ``native_scores_default_frames``: each seed's final score, the score a search would give
  the native reward as a candidate, and ``native_std_default_frames`` their standard
  deviation, the spread a search sees;
* ``candidate_s``: the wall time of one candidate as a search trains it (seed 0, no
  evaluations along the way), ``floor_s`` the physics and gradients it cannot avoid
  (``benchmarks/seed_floor.py``), and ``candidate_vs_floor`` their ratio, both timed alone
  on one core (two trainings side by side on this machine's two cores each run slower).

The seeds' trainings run two at a time (one process each, one thread each): the machine's two
cores, as a search's two workers. ``benchmarks/inner_loop.py`` reports these figures with its own.

    python benchmarks/plateau.py                 # 10 seeds
    python benchmarks/plateau.py --quick         # 3 seeds

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")
sys.path.insert(0, str(Path(__file__).resolve().parent))
from numerics import machine  # noqa: E402

TASKS = ("cartpole-swingup", "cheetah-run", "walker-walk")
TARGETS = {"cartpole-swingup": 800.0, "cheetah-run": 500.0, "walker-walk": 500.0}
"""Plateau targets: a converged policy's score is about 830, 600-800 and 900."""
GOAL_SECONDS = {"cartpole-swingup": 20.0, "cheetah-run": 30.0, "walker-walk": 60.0}
"""How soon the median seed should reach its target."""
STD_GOAL = {"cartpole-swingup": 50.0, "cheetah-run": 50.0}
"""The most the native reward's standard deviation over seeds at the default frames may be
(5% of the 0-1000 score range), on the tasks it is a goal for."""
FLOOR_GOAL = 1.3
"""The most a one-seed candidate's wall time may be over its floor."""
FLOOR_PHYSICS_STEPS = 1000
"""Simulator steps the floor's physics is timed on (its rate holds for every step)."""
EVAL_EVERY = 65_536
"""Frames between the evaluations that look for the plateau."""


def _seed(args: tuple[str, int]) -> dict:
    """One seed's candidate-length training, evaluated every :data:`EVAL_EVERY` frames."""
    import torch

    from rf_gym.training import TrainingPlan, train

    task, seed = args
    torch.set_num_threads(1)
    result = train(task, "native", TrainingPlan(seeds=(seed,), eval_every=EVAL_EVERY))
    reached = next((t for _, t, score in result.checkpoints if score >= TARGETS[task]), None)
    return {"seconds": reached, "score": result.score, "checkpoints": result.checkpoints,
            "train_s": result.train_time}


def _candidate(task: str) -> float:
    """Wall seconds of one candidate as a search trains it (seed 0, final evaluation only)."""
    import torch

    from rf_gym.training import TrainingPlan, train

    torch.set_num_threads(1)
    return train(task, "native", TrainingPlan(seeds=(0,))).wall_time


def _floor(task: str) -> float:
    from seed_floor import floor

    return floor(task, 1, physics_steps=FLOOR_PHYSICS_STEPS)["floor_s"]


def _censored_median(times: list[float | None]) -> float | None:
    """The median time, a seed that never got there counted as infinitely late (None when
    half the seeds or more did not get there)."""
    median = float(np.median([math.inf if t is None else t for t in times]))
    return median if math.isfinite(median) else None


def measure(task: str, seeds: list[int], pool) -> dict:
    """Every figure of ``task`` over ``seeds``: the seeds two at a time on ``pool``, then the
    candidate and its floor alone, in this process (one thread), the pool idle."""
    import torch

    import envs

    runs = pool.map(_seed, [(task, s) for s in seeds], chunksize=1)
    threads = torch.get_num_threads()
    try:
        floor_s, candidate = _floor(task), _candidate(task)
    finally:
        torch.set_num_threads(threads)
    times = [r["seconds"] for r in runs]
    scores = [r["score"] for r in runs]
    return {"plateau_target": TARGETS[task], "plateau_goal_s": GOAL_SECONDS[task],
            "plateau_seeds": len(seeds), "plateau_reached": sum(t is not None for t in times),
            "plateau_seconds": times, "plateau_seconds_median": _censored_median(times),
            "eval_every": EVAL_EVERY, "checkpoints": [r["checkpoints"] for r in runs],
            "default_frames": envs.make_task(task).frames(None),
            "native_scores_default_frames": scores,
            "native_std_default_frames": float(np.std(scores, ddof=1)),
            "std_goal": STD_GOAL.get(task), "candidate_s": candidate, "floor_s": floor_s,
            "candidate_vs_floor": candidate / floor_s, "floor_goal": FLOOR_GOAL}


def summary(task: str, row: dict) -> str:
    """One line of ``row``, the figures :func:`measure` gave for ``task``."""
    return (f"{task}: {row['plateau_reached']}/{row['plateau_seeds']} seeds reach "
            f"{row['plateau_target']:g} (median {row['plateau_seconds_median']} s); native at "
            f"{row['default_frames']:,} frames: s.d. {row['native_std_default_frames']:.1f}; "
            f"candidate {row['candidate_s']:.1f} s = {row['candidate_vs_floor']:.2f}x its floor")


def pool():
    """The two worker processes the jobs run on (spawned: no state inherited)."""
    return mp.get_context("spawn").Pool(2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--seeds", type=int, default=None, help="default: 10 (3 --quick)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.seeds is not None and args.seeds < 2:
        parser.error(f"--seeds must be >= 2 (a standard deviation needs two), got {args.seeds}")
    seeds = list(range(args.seeds or (3 if args.quick else 10)))
    out = {}
    with pool() as workers:
        for task in args.tasks:
            out[task] = measure(task, seeds, workers)
            print(summary(task, out[task]), flush=True)
    print(json.dumps({"benchmark": "plateau", "quick": args.quick, "seeds": seeds,
                      "eval_every": EVAL_EVERY, "machine": machine(), "tasks": out}))


if __name__ == "__main__":
    main()

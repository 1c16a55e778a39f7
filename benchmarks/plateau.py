"""Time to the plateau: how long one worker trains before the native reward's score is there.

A candidate is measured near its plateau only if its training gets there. Per task, with the
defaults (one worker, one core, the native reward):

* ``plateau_seconds``: per seed, the training time (collection and updates; evaluation is
  a candidate's once, at its end) until an evaluation first scores at least the task's
  :data:`TARGETS` value, evaluating every :data:`EVAL_EVERY` frames, up to a cap of twice
  the task's :data:`GOAL_SECONDS` (1.5 times with ``--quick``); None for a seed that did
  not get there. ``plateau_seconds_median``
  is their median when at least half the seeds got there, ``plateau_reached`` how many did;
* ``native_scores_default_frames``: the native reward's score at the task's default frames
  per candidate, one training per seed, and ``native_std_default_frames`` their standard
  deviation.

Seeds run two at a time (one process each, one thread each): the machine's two cores.

    python benchmarks/plateau.py                 # 5 seeds
    python benchmarks/plateau.py --quick         # 3 seeds, shorter caps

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
"""How soon the median seed should reach its target; each seed is capped at twice that
(1.5 times with ``--quick``)."""
EVAL_EVERY = 20_480
"""Frames between the evaluations that look for the plateau."""


def _to_plateau(args: tuple[str, int, float]) -> dict:
    """One seed's training until its cap, evaluated every :data:`EVAL_EVERY` frames."""
    import torch

    from rf_gym.training import train

    task, seed, cap = args
    torch.set_num_threads(1)
    result = train(task, "native", frames=10**9, seed=seed, eval_every=EVAL_EVERY,
                   max_train_seconds=cap)
    reached = next((t for _, t, score in result.checkpoints if score >= TARGETS[task]), None)
    return {"seconds": reached, "checkpoints": result.checkpoints, "final": result.score}


def _at_default(args: tuple[str, int]) -> float:
    import torch

    from rf_gym.training import train

    task, seed = args
    torch.set_num_threads(1)
    return train(task, "native", seed=seed).score


def _censored_median(times: list[float | None]) -> float | None:
    """The median time, a seed that never got there counted as infinitely late (None when
    half the seeds or more did not get there)."""
    median = float(np.median([math.inf if t is None else t for t in times]))
    return median if math.isfinite(median) else None


def measure(task: str, seeds: list[int], cap: float, pool) -> dict:
    """Both figures of ``task`` over ``seeds``, two seeds at a time."""
    import envs

    runs = pool.map(_to_plateau, [(task, s, cap) for s in seeds])
    times = [r["seconds"] for r in runs]
    reached = [t for t in times if t is not None]
    scores = pool.map(_at_default, [(task, s) for s in seeds])
    return {"plateau_target": TARGETS[task], "plateau_goal_s": GOAL_SECONDS[task],
            "plateau_seeds": len(seeds),
            "plateau_reached": len(reached), "plateau_seconds": times,
            "plateau_seconds_median": _censored_median(times),
            "score_at_cap": [r["final"] for r in runs], "cap_s": cap,
            "default_frames": envs.make_task(task).frames(None),
            "native_scores_default_frames": scores,
            "native_std_default_frames": float(np.std(scores, ddof=1))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--seeds", type=int, default=None, help="default: 5 (3 --quick)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    seeds = list(range(args.seeds or (3 if args.quick else 5)))
    stretch = 1.5 if args.quick else 2.0
    out = {}
    with mp.get_context("spawn").Pool(2) as pool:
        for task in args.tasks:
            out[task] = measure(task, seeds, stretch * GOAL_SECONDS[task], pool)
            row = out[task]
            print(f"{task}: {row['plateau_reached']}/{len(seeds)} seeds reach "
                  f"{row['plateau_target']:g} (median {row['plateau_seconds_median']} s); "
                  f"native at {row['default_frames']:,} frames: s.d. "
                  f"{row['native_std_default_frames']:.1f}", flush=True)
    print(json.dumps({"benchmark": "plateau", "quick": args.quick, "seeds": seeds,
                      "eval_every": EVAL_EVERY, "machine": machine(), "tasks": out}))


if __name__ == "__main__":
    main()

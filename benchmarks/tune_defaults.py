"""Choosing the inner PPO defaults: learning per wall-second, configuration by configuration.

Each configuration (copies, frames per batch, minibatch, epochs) trains the native reward of
each task for a fixed budget of training wall time (collection and updates; evaluations
excluded) on one worker, and is scored by deterministic evaluations along the way. The table
gives the score at the end of the budget (mean ± std over seeds) and the training seconds to
reach each task's target; the defaults are the configuration with the best mean normalized
score. Trainings run ``--workers`` at a time, one core each, as a search's workers do.
``--frames`` trains a fixed number of frames instead (a candidate's length), for learning
within what a search gives each candidate.

Usage:
    python benchmarks/tune_defaults.py [--seconds 60 | --frames 300000] [--seeds 0 1]
        [--workers 2] [--quick]
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")

from rf_gym.training import PPOConfig, TrainingPlan, train  # noqa: E402

TASKS = ("cartpole-swingup", "cheetah-run", "walker-walk")
TARGETS = {"cartpole-swingup": 700.0, "cheetah-run": 250.0, "walker-walk": 300.0}
RAW = {"normalize_observations": False, "scale_rewards": False}
CONFIGS = {
    "B16-4k-mb256-e10-raw": PPOConfig(num_envs=16, frames_per_batch=4096, minibatch_size=256,
                                      epochs=10, **RAW),
    "B64-4k-mb1024-e5-raw": PPOConfig(num_envs=64, frames_per_batch=4096, minibatch_size=1024,
                                      epochs=5, **RAW),
    "B16-4k-mb256-e10": PPOConfig(num_envs=16, frames_per_batch=4096, minibatch_size=256,
                                  epochs=10),
    "B32-4k-mb512-e5": PPOConfig(num_envs=32, frames_per_batch=4096, minibatch_size=512,
                                 epochs=5),
    "B64-4k-mb1024-e5": PPOConfig(num_envs=64, frames_per_batch=4096, minibatch_size=1024,
                                  epochs=5),
    "B64-4k-mb1024-e5-lr1e-3": PPOConfig(num_envs=64, frames_per_batch=4096,
                                         minibatch_size=1024, epochs=5, lr=1e-3),
    "B128-4k-mb1024-e3": PPOConfig(num_envs=128, frames_per_batch=4096, minibatch_size=1024,
                                   epochs=3),
    "B128-8k-mb2048-e5": PPOConfig(num_envs=128, frames_per_batch=8192, minibatch_size=2048,
                                   epochs=5),
    "B32-4k-mb512-e5-lr1e-3": PPOConfig(num_envs=32, frames_per_batch=4096,
                                        minibatch_size=512, epochs=5, lr=1e-3),
    "B64-4k-mb1024-e5-lr2e-3": PPOConfig(num_envs=64, frames_per_batch=4096,
                                         minibatch_size=1024, epochs=5, lr=2e-3),
    "B128-4k-mb1024-e3-lr1e-3": PPOConfig(num_envs=128, frames_per_batch=4096,
                                          minibatch_size=1024, epochs=3, lr=1e-3),
    "B128-8k-mb2048-e5-lr1e-3": PPOConfig(num_envs=128, frames_per_batch=8192,
                                          minibatch_size=2048, epochs=5, lr=1e-3),
    "B64-4k-mb1024-e5-lr1e-3-anneal": PPOConfig(num_envs=64, frames_per_batch=4096,
                                                minibatch_size=1024, epochs=5, lr=1e-3,
                                                anneal_lr=True),
    "B64-4k-mb1024-e5-lr1e-3-g995": PPOConfig(num_envs=64, frames_per_batch=4096,
                                              minibatch_size=1024, epochs=5, lr=1e-3,
                                              gamma=0.995),
    "B128-8k-mb2048-e5-lr1e-3-g995": PPOConfig(num_envs=128, frames_per_batch=8192,
                                               minibatch_size=2048, epochs=5, lr=1e-3,
                                               gamma=0.995),
    "B128-8k-mb2048-e5-lr1e-3-g995-ent1e-2": PPOConfig(num_envs=128, frames_per_batch=8192,
                                                       minibatch_size=2048, epochs=5,
                                                       lr=1e-3, gamma=0.995,
                                                       entropy_coeff=1e-2),
}
"""Copies-frames per batch-minibatch-epochs; observation normalization and reward scaling are
on unless the name ends in -raw; -anneal decays the learning rate to 0; -g995 discounts by
0.995 instead of 0.99 and -ent1e-2 adds an entropy bonus of 0.01 (MuJoCo Playground's PPO
settings for the dm-control suite use both); -clip0.1 clips the policy ratio at 0.1, where
every other configuration clips at 0.2 and discounts by 0.99 on every task (PPOConfig leaves
the clip and the discount to the task, so these name them); ``shipped`` is ``PPOConfig()`` as
shipped, each task with its own ``ppo_defaults`` (cartpole-swingup clips at 0.1, cheetah-run
discounts by 0.995); -logstd-0.5
starts the policy's log std at -0.5; -gn1-l2 clips gradients at norm 1 and fits the value
with the squared loss."""
BASE = CONFIGS["B64-4k-mb1024-e5-lr1e-3"]  # the default, but for the clip
CONFIGS.update({
    "B64-4k-mb1024-e5-lr1e-3-clip0.1": dataclasses.replace(BASE, clip_epsilon=0.1),
    "B64-4k-mb1024-e3-lr1e-3": dataclasses.replace(BASE, epochs=3),
    "B64-4k-mb1024-e5-lr1e-3-logstd-0.5": dataclasses.replace(BASE, init_log_std=-0.5),
    "B64-4k-mb1024-e5-lr1e-3-gn1-l2": dataclasses.replace(BASE, max_grad_norm=1.0,
                                                         critic_loss="l2"),
})
CONFIGS = {name: cfg.for_task({}) for name, cfg in CONFIGS.items()}  # as they were measured
CONFIGS["shipped"] = PPOConfig()
SHIPPED = CONFIGS["shipped"]
CONFIGS.update({
    "shipped-anneal": dataclasses.replace(SHIPPED, anneal_lr=True),
    "shipped-anneal-e3": dataclasses.replace(SHIPPED, anneal_lr=True, epochs=3),
    "shipped-anneal-lr2e-3": dataclasses.replace(SHIPPED, anneal_lr=True, lr=2e-3),
    "shipped-anneal-8k-mb2048": dataclasses.replace(SHIPPED, anneal_lr=True,
                                                     frames_per_batch=8192, minibatch_size=2048),
    "shipped-anneal-B128-8k-mb2048-e4": dataclasses.replace(
        SHIPPED, anneal_lr=True, num_envs=128, frames_per_batch=8192, minibatch_size=2048,
        epochs=4),
    "shipped-ent1e-2": dataclasses.replace(SHIPPED, entropy_coeff=1e-2),
    "shipped-logstd0.5": dataclasses.replace(SHIPPED, init_log_std=0.5),
    "shipped-B32": dataclasses.replace(SHIPPED, num_envs=32),
    "shipped-h128": dataclasses.replace(SHIPPED, hidden_sizes=(128, 128)),
    "shipped-relu": dataclasses.replace(SHIPPED, activation="relu"),
    "shipped-logstd1": dataclasses.replace(SHIPPED, init_log_std=1.0),
    "shipped-logstd0.5-anneal": dataclasses.replace(SHIPPED, init_log_std=0.5, anneal_lr=True),
    "shipped-logstd0.5-anneal-from0.5": dataclasses.replace(
        SHIPPED, init_log_std=0.5, anneal_lr=True, anneal_from=0.5),
    "shipped-logstd0.5-B32": dataclasses.replace(SHIPPED, init_log_std=0.5, num_envs=32),
})
"""``shipped-*``: the shipped configuration (each task's own clip and discount) with the
learning rate decayed to 0 over the candidate's frames, and the changes each name gives."""


def one(job: tuple[str, str, int, float, int, int | None]) -> dict:
    name, task, seed, seconds, eval_every, frames = job
    import torch

    torch.set_num_threads(1)
    result = train(task, "native", TrainingPlan(frames=frames or 10**9, seeds=(seed,),
                                                ppo=CONFIGS[name], eval_every=eval_every,
                                                max_train_seconds=None if frames else seconds))
    target = TARGETS[task]
    reached = next((t for _, t, s in result.checkpoints if s >= target), None)
    return {"config": name, "task": task, "seed": seed, "score": result.score,
            "frames": result.frames, "train_time": result.train_time,
            "seconds_to_target": reached, "checkpoints": result.checkpoints}


def table(rows: list[dict], configs: list[str], tasks: list[str]) -> tuple[str, dict]:
    lines = ["| configuration | " + " | ".join(f"{t} (s to {TARGETS[t]:g})" for t in tasks)
             + " | mean normalized |", "|---" * (len(tasks) + 2) + "|"]
    summary = {}
    best = {t: max(np.mean([r["score"] for r in rows if r["task"] == t and r["config"] == c])
                   for c in configs) for t in tasks}
    for c in configs:
        cells, norms = [], []
        for t in tasks:
            mine = [r for r in rows if r["task"] == t and r["config"] == c]
            scores = [r["score"] for r in mine]
            times = [r["seconds_to_target"] for r in mine if r["seconds_to_target"] is not None]
            when = f"{np.median(times):.0f}" if len(times) == len(mine) else \
                f"{len(times)}/{len(mine)} reached"
            cells.append(f"{np.mean(scores):.0f} ± {np.std(scores):.0f} ({when})")
            norms.append(np.mean(scores) / max(best[t], 1e-9))
        summary[c] = {"mean_normalized": float(np.mean(norms)),
                      **{t: float(np.mean([r["score"] for r in rows if r["task"] == t
                                           and r["config"] == c])) for t in tasks}}
        lines.append(f"| {c} | " + " | ".join(cells) + f" | {np.mean(norms):.2f} |")
    return "\n".join(lines), summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--frames", type=int, default=None,
                        help="train this many frames instead of --seconds (a candidate's "
                             "length: 300000 on cartpole-swingup)")
    parser.add_argument("--task-frames", nargs="+", default=[], metavar="TASK=FRAMES",
                        help="per-task --frames, e.g. cartpole-swingup=600000")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--eval-every", type=int, default=100_000)
    parser.add_argument("--quick", action="store_true",
                        help="two configurations, one seed, 20 s each (about 4 minutes)")
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.seeds = 20.0, [0]
        args.configs = ["B16-4k-mb256-e10-raw", "B64-4k-mb1024-e5"]
    if args.frames is not None and args.frames < 1:
        parser.error(f"--frames must be >= 1, got {args.frames}")
    per_task = {}
    for item in args.task_frames:
        task, _, frames = item.partition("=")
        if task not in args.tasks or not frames.isdigit() or int(frames) < 1:
            parser.error(f"--task-frames takes TASK=FRAMES with TASK one of {args.tasks} and "
                         f"FRAMES >= 1, got {item!r}")
        per_task[task] = int(frames)
    jobs = [(c, t, s, args.seconds, args.eval_every, per_task.get(t, args.frames))
            for c in args.configs for t in args.tasks for s in args.seeds]
    import envs.mujoco_batch.dm_tasks  # noqa: F401  (imported before the workers fork)

    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(one, jobs))
    text, summary = table(rows, args.configs, args.tasks)
    length = f"{args.frames} frames" if args.frames else f"{args.seconds:g} s"
    print(f"score of the native reward after {length} of training (mean ± std over "
          f"seeds {args.seeds}), and median training seconds to the target:")
    print(text)
    chosen = max(summary, key=lambda c: summary[c]["mean_normalized"])
    print(f"best: {chosen} = {dataclasses.asdict(CONFIGS[chosen])}; "
          f"{time.perf_counter() - start:.0f} s in all")
    print(json.dumps({"seconds": args.seconds, "frames": args.frames, "seeds": args.seeds,
                      "best": chosen,
                      "summary": summary, "runs": rows}))


if __name__ == "__main__":
    main()

"""Where a candidate's wall time goes: each part of one default training, timed on its own.

One real one-seed training per task (the task's default frames and PPO settings, one
thread) with the task's LLM-style program of ``tests/reward_corpus_accepted.py`` (``--reward
native``: the task's own), with a timer around every part of the loop. Each part's time is
its own (exclusive): time spent in a part it calls is counted there, not twice. The parts:

* ``physics``: the batched simulator's ``step`` and ``reset`` (training and evaluation);
* ``policy``: the collection sampler (the actor's forward and the Gaussian draw);
* ``reward``: the reward (the program's calls, or the native reward's conversion);
* ``normalizers``: the observation normalizer and the return scaler;
* ``buffer``: writing each step into the batch buffer and building the batch;
* ``bookkeeping``: episode sums, finished episodes and their resets' bookkeeping;
* ``gae``: the value estimator over each batch;
* ``loss``: ClipPPOLoss's forward (the log-probabilities, values and clipped objective);
* ``gradients``: ``backward``, gradient clipping and the fused Adam step;
* ``minibatches``: drawing and indexing the minibatches;
* ``evaluation``: the final evaluation, apart from its physics and policy;
* ``other``: the wall time of the training less every part above (Python per step,
  set-up, the record of curves).

The floor (``benchmarks/seed_floor.py``) is physics plus gradients; everything else is the
overhead the inner loop can remove. Usage:

    python benchmarks/candidate_parts.py [--tasks cartpole-swingup cheetah-run walker-walk]
    python benchmarks/candidate_parts.py --quick     # 100,000 frames a task

The last line is one JSON object: per task, seconds per part, the wall time, and each
part's share of it.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")

import torch  # noqa: E402
from torchrl.objectives import ClipPPOLoss  # noqa: E402
from torchrl.objectives.value import GAE  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests")]
from numerics import machine  # noqa: E402
from reward_corpus_accepted import PROGRAMS  # noqa: E402

import envs  # noqa: E402
from envs.simulator import BatchedSimulator  # noqa: E402
from rf_gym.reward import compile_reward  # noqa: E402
from rf_gym.training import TrainingPlan, evaluation, ppo, rollout, sampler, train  # noqa: E402
from rf_gym.training.normalize import ObservationNormalizer, ReturnScaler  # noqa: E402

TASKS = ("cartpole-swingup", "cheetah-run", "walker-walk")


class Timers:
    """Exclusive wall time per part: a part's own time, less that of the parts it calls."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._stack: list[list[float]] = []

    def wrap(self, part: str, fn: Callable) -> Callable:
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            self._stack.append([0.0])
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent = time.perf_counter() - start
                inner = self._stack.pop()[0]
                self.seconds[part] += spent - inner
                if self._stack:
                    self._stack[-1][0] += spent
        return timed


    def wrap_generator(self, part: str, fn: Callable) -> Callable:
        """``wrap`` for a generator function: each item's making is timed."""
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            items = fn(*args, **kwargs)
            draw = self.wrap(part, lambda: next(items, _DONE))
            while (item := draw()) is not _DONE:
                yield item
        return timed


_DONE = object()


def _patch(owner, name: str, part: str, timers: Timers, undo: list) -> None:
    original = getattr(owner, name)
    undo.append((owner, name, original))
    setattr(owner, name, timers.wrap(part, original))


def _simulators() -> list[type]:
    found, todo = [], [BatchedSimulator]
    while todo:
        cls = todo.pop()
        found.append(cls)
        todo.extend(cls.__subclasses__())
    return found


def instrument(timers: Timers) -> list:
    """Wraps every part's functions; returns what :func:`restore` puts back."""
    undo: list = []
    for cls in _simulators():
        for name in ("step", "reset"):
            if name in vars(cls):
                _patch(cls, name, "physics", timers, undo)
    parts = [(sampler.GaussianSampler, "__call__", "policy"),
             (rollout.Rollout, "_reward", "reward"),
             (rollout.Rollout, "_observe", "normalizers"),
             (ObservationNormalizer, "__call__", "normalizers"),
             (ReturnScaler, "__call__", "normalizers"),
             (rollout._Buffer, "write", "buffer"), (rollout._Buffer, "tensordict", "buffer"),
             (rollout.Rollout, "_log", "bookkeeping"),
             (GAE, "forward", "gae"),
             (ClipPPOLoss, "forward", "loss"),
             (torch.Tensor, "backward", "gradients"),
             (torch.nn.utils, "clip_grad_norm_", "gradients"),
             (torch.optim.Adam, "step", "gradients"),
             (evaluation, "_evaluate", "evaluation")]
    for owner, name, part in parts:
        _patch(owner, name, part, timers, undo)
    undo.append((ppo, "_minibatches", ppo._minibatches))
    ppo._minibatches = timers.wrap_generator("minibatches", ppo._minibatches)
    return undo


def restore(undo: list) -> None:
    for owner, name, original in reversed(undo):
        setattr(owner, name, original)


def _reward(spec, kind: str):
    if kind == "native":
        return "native"
    code = next((c for _, task, c in PROGRAMS if task == spec.name), None)
    if code is None:
        raise SystemExit(f"error: tests/reward_corpus_accepted.py has no program for "
                         f"{spec.name}; use --reward native")
    return compile_reward(code, spec)


def measure(task: str, frames: int | None, kind: str = "program") -> dict:
    """One default training of ``task`` with ``kind``'s reward, its time by part."""
    spec = envs.make_task(task)
    reward = _reward(spec, kind)
    train(spec, reward, TrainingPlan(frames=2048, seeds=(1,)))  # imports and lazy set-up, not timed
    timers = Timers()
    undo = instrument(timers)
    try:
        start = time.perf_counter()
        result = train(spec, reward, TrainingPlan(frames=frames, seeds=(0,)))
        wall = time.perf_counter() - start
    finally:
        restore(undo)
    if not result.ok:
        raise SystemExit(f"error: the {task} training failed: {result.error}")
    parts = dict(sorted(timers.seconds.items(), key=lambda kv: -kv[1]))
    parts["other"] = wall - sum(parts.values())
    floor = parts.get("physics", 0.0) + parts.get("gradients", 0.0)
    return {"frames": result.frames, "wall_s": wall, "score": result.score,
            "parts_s": {k: round(v, 3) for k, v in parts.items()},
            "share": {k: round(v / wall, 4) for k, v in parts.items()},
            "floor_s": floor, "overhead_s": wall - floor, "wall_vs_floor": wall / floor}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--frames", type=int, default=None,
                        help="frames a training (default: each task's own; 100,000 --quick)")
    parser.add_argument("--reward", choices=("program", "native"), default="program")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    frames = args.frames or (100_000 if args.quick else None)
    out = {}
    for task in args.tasks:
        out[task] = measure(task, frames, args.reward)
        parts = ", ".join(f"{k} {v:.2f}" for k, v in out[task]["parts_s"].items())
        print(f"{task}: {out[task]['wall_s']:.2f} s ({out[task]['wall_vs_floor']:.2f}x the "
              f"floor of physics and gradients): {parts}", flush=True)
    print(json.dumps({"benchmark": "candidate_parts", "quick": args.quick, "reward": args.reward,
                      "frames": frames or "task default", "machine": machine(),
                      "tasks": out}))


if __name__ == "__main__":
    main()

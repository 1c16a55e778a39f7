"""What the sandbox's rules cost: this checkout against a baseline checkout, in one run.

Two figures, each timed in fresh processes that alternate between the two trees (A B A B
...), so drift of the machine's speed falls on both alike:

* **the meta-step**: ``benchmarks/meta_env_overhead.py``'s median step at 64 nodes (one
  seed a candidate, training replaced by an instant stand-in): the designer, the compile
  and smoke test, the tree, the mask;
* **a candidate's training**: one real in-process training of cartpole-swingup with an
  LLM-style reward program of ``tests/reward_corpus_accepted.py`` (so every call runs
  through the sandbox's hooks), one seed, one thread; ``train()``'s wall time.

Usage (the baseline is any checkout, e.g. ``git worktree add /tmp/base <commit>``):

    python benchmarks/sandbox_overhead.py --baseline /tmp/base            # 5 rounds
    python benchmarks/sandbox_overhead.py --baseline /tmp/base --quick    # 3 rounds, fewer frames

The last line is one JSON object; ``ratio`` is this checkout's median over the baseline's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE / "benchmarks"))
from numerics import machine  # noqa: E402

TRAINING = """
import json, sys, time
sys.path.insert(0, "tests")
import envs
from reward_corpus_accepted import PROGRAMS
from rf_gym.reward import compile_reward
from rf_gym.training import TrainingPlan, train
code = dict((name, code) for name, _, code in PROGRAMS)["torchscript_number_forms"]
task = envs.make_task("cartpole-swingup")
program = compile_reward(code, task)
start = time.perf_counter()
result = train(task, program, TrainingPlan(frames=int(sys.argv[1])))
print(json.dumps({"seconds": time.perf_counter() - start, "ok": result.ok}))
"""
"""A training with an LLM-style program of the accepted corpus (TorchScript forms, hints)."""


def _run(tree: Path, args: list[str]) -> dict:
    """One fresh process importing ``tree``'s packages; its last JSON line."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                         text=True, timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def meta_step_ms(tree: Path) -> float:
    result = _run(tree, ["benchmarks/meta_env_overhead.py", "--quick",
                         "--seeds-per-candidate", "1"])
    return next(iter(result["settings"].values()))["sizes"]["64"]["step_ms_median"]


def training_s(tree: Path, frames: int) -> float:
    result = _run(tree, ["-c", TRAINING, str(frames)])
    if not result["ok"]:
        raise SystemExit(f"error: the training in {tree} failed")
    return result["seconds"]


def compare(baseline: Path, rounds: int, frames: int) -> dict:
    """Both figures for both trees, alternating, ``rounds`` times."""
    figures = {"meta_step_ms": lambda t: meta_step_ms(t),
               "training_s": lambda t: training_s(t, frames)}
    out = {}
    for name, measure in figures.items():
        now, base = [], []
        for _ in range(rounds):
            now.append(measure(HERE))
            base.append(measure(baseline))
        out[name] = {"this": float(np.median(now)), "baseline": float(np.median(base)),
                     "ratio": float(np.median(now) / np.median(base)),
                     "rounds_this": now, "rounds_baseline": base}
    return out


def _commit(tree: Path) -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree, text=True,
                          capture_output=True).stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--baseline", type=Path, required=True,
                        help="a checkout of the commit to compare against")
    parser.add_argument("--rounds", type=int, default=None, help="default: 5 (3 --quick)")
    parser.add_argument("--frames", type=int, default=None,
                        help="frames of the timed training (default: 100,000; 30,000 --quick)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if not (args.baseline / "rf_gym").is_dir():
        raise SystemExit(f"error: --baseline {args.baseline} is not an rf_gym checkout")
    rounds = args.rounds or (3 if args.quick else 5)
    frames = args.frames or (30_000 if args.quick else 100_000)
    figures = compare(args.baseline, rounds, frames)
    for name, figure in figures.items():
        print(f"{name}: {figure['this']:.3f} here, {figure['baseline']:.3f} at the baseline, "
              f"ratio {figure['ratio']:.3f}")
    print(json.dumps({"benchmark": "sandbox_overhead", "quick": args.quick,
                      "baseline_commit": _commit(args.baseline), "rounds": rounds,
                      "training_frames": frames, "machine": machine(), **figures}))


if __name__ == "__main__":
    main()

"""The README's main job, as a user runs it: ``rf-gym run --task cartpole-swingup --agent mcts
--budget 12 --seed 0`` from the command line, with an empty training cache.

Reported: the wall time of the whole command (search, re-evaluation and report), the
candidates and failures, the best node with its search score, its re-evaluation on fresh
seeds (the run's score), and the best scaled score after each candidate.

    python benchmarks/main_job.py            # the main job (a few minutes on 2 cores)
    python benchmarks/main_job.py --quick    # budget 4, 50,000 frames a candidate

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MAIN_JOB = ["--task", "cartpole-swingup", "--agent", "mcts", "--budget", "12", "--seed", "0"]
"""The README's first command's options (its ``--run-dir`` is this benchmark's own)."""
QUICK = ["--budget", "4", "--frames-per-candidate", "50000"]


INNER_LOOP = Path(__file__).resolve().parents[1] / "docs" / "results" / "inner_loop.json"
"""Where the batched physics' rate on this machine is recorded (``benchmarks/inner_loop.py``)."""


def throughput(summary: dict, settings: dict) -> dict:
    """Candidates an hour of the search (its own wall time, re-evaluation and report left
    out) against the physics bound: every frame the search trained, stepped at the batched
    physics' rate alone (``docs/inner_loop.md``, one core a worker) on the run's workers."""
    from rf_gym.meta.factories import default_workers

    workers = settings.get("workers") or default_workers(settings["slots"])
    physics_fps = json.loads(INNER_LOOP.read_text())["tasks"][summary["task"]]["physics_fps"]
    search_s = summary["wall_time_this_process"]
    bound_s = summary["frames"] / physics_fps / workers
    per_hour = 3600 * summary["candidates"] / search_s
    bound = 3600 * summary["candidates"] / bound_s
    return {"search_s": round(search_s, 1), "frames_trained": summary["frames"],
            "workers": workers, "physics_fps": physics_fps,
            "candidates_per_hour": round(per_hour, 1),
            "physics_bound_per_hour": round(bound, 1),
            "vs_physics_bound": round(per_hour / bound, 3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="budget 4, 50,000 frames")
    args = parser.parse_args()
    rf_gym = Path(sys.executable).with_name("rf-gym")
    command = [str(rf_gym) if rf_gym.exists() else "rf-gym", "run", *MAIN_JOB,
               *(QUICK if args.quick else [])]
    folder = Path(tempfile.mkdtemp())
    try:
        start = time.perf_counter()
        done = subprocess.run([*command, "--run-dir", str(folder / "run"), "--cache-dir",
                               str(folder / "cache")], capture_output=True, text=True)
        wall = time.perf_counter() - start
        if done.returncode:
            print(done.stdout[-2000:], done.stderr[-3000:], file=sys.stderr)
            return done.returncode
        summary = json.loads((folder / "run" / "summary.json").read_text())
        settings = json.loads((folder / "run" / "config.json").read_text())
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    reeval = summary.get("reevaluation") or {}
    best = summary["best"] or {}
    print(json.dumps({
        **throughput(summary, settings),
        "benchmark": "main_job", "quick": args.quick,
        "run": "rf-gym run " + " ".join(MAIN_JOB + (QUICK if args.quick else [])),
        "wall_s": round(wall, 1), "candidates": summary["candidates"],
        "failed": summary["failed"], "profile": summary["profile"],
        "seeds_per_candidate": summary["seeds_per_candidate"],
        "best": {k: best.get(k) for k in ("id", "operator", "score", "scaled_score")},
        "reeval_seeds": reeval.get("seeds"), "reeval_scores": reeval.get("scores"),
        "run_score": reeval.get("mean"), "run_score_std": reeval.get("std"),
        "run_score_scaled": reeval.get("scaled_mean"),
        "best_scaled_score_curve": summary["best_scaled_score_curve"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

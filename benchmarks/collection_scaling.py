"""Collection against its physics as the copies and the physics threads grow.

``inner_loop.py`` measures the collection at the default copies (64) and one physics thread,
as a search's workers run it. This benchmark asks what the collection reaches when a worker is
given more copies, or both cores for its physics: for each task, copies and thread count, the
batched physics alone (``physics_fps``), the collection a training runs (``collect_fps``:
policy sampler, simulator, native reward, observation normalizer and reward scaler) and raw
dm-control ``env.step`` (``raw_fps``), all measured in this run, in ``--rounds`` alternating
rounds; the figures are the rounds' medians, and the ratios are of those medians.

    python benchmarks/collection_scaling.py                       # ~2 min, cheetah-run
    python benchmarks/collection_scaling.py --tasks cartpole-swingup cheetah-run walker-walk
    python benchmarks/collection_scaling.py --quick               # ~15 s

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "disable")

from inner_loop import at_copies, collect_fps, physics_fps, raw_fps  # noqa: E402

from envs import dm_control_tasks  # noqa: E402


def scaling(task: str, copies: list[int], threads: list[int], rounds: int,
            frames: int) -> dict:
    raws, cells = [], {(n, t): {"physics": [], "collect": []} for n in copies for t in threads}
    for _ in range(rounds):
        raws.append(raw_fps(task))
        for (n, t), cell in cells.items():
            cell["physics"].append(physics_fps(task, n, threads=t))
            cell["collect"].append(collect_fps(task, at_copies(n, t), "cpu", frames=frames))
    raw = float(np.median(raws))
    rows = []
    for (n, t), cell in cells.items():
        physics, collect = float(np.median(cell["physics"])), float(np.median(cell["collect"]))
        rows.append({"copies": n, "physics_threads": t, "physics_fps": round(physics),
                     "collect_fps": round(collect), "physics_vs_raw": round(physics / raw, 2),
                     "collect_vs_raw": round(collect / raw, 2),
                     "collect_vs_physics": round(collect / physics, 3)})
        print(f"{task}: {n} copies, {t} thread(s): physics {physics:,.0f} frames/s "
              f"({physics / raw:.2f}x raw), collection {collect:,.0f} "
              f"({collect / raw:.2f}x raw, {collect / physics:.3f}x physics)", flush=True)
    return {"raw_fps": round(raw), "raw_fps_rounds": [round(r) for r in raws], "cells": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["cheetah-run"])
    parser.add_argument("--copies", nargs="+", type=int, default=[64, 128, 256])
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2],
                        help="threads of the batched physics")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=131072,
                        help="frames of each collection figure")
    parser.add_argument("--quick", action="store_true",
                        help="64 and 256 copies, one round of 65,536 frames")
    args = parser.parse_args()
    if args.quick:
        args.copies, args.rounds, args.frames = [64, 256], 1, 65536
    bad = {name: value for name, value in (("--copies", min(args.copies)),
                                           ("--threads", min(args.threads)),
                                           ("--rounds", args.rounds), ("--frames", args.frames))
           if value < 1}
    if bad:
        parser.error(f"--copies, --threads, --rounds and --frames must be >= 1, got {bad}")
    suite = [spec.name for spec in dm_control_tasks.SPECS]  # raw_fps steps dm-control's own
    unknown = [t for t in args.tasks if t not in suite]
    if unknown:
        parser.error(f"--tasks: {unknown} are not dm-control tasks, whose env.step is the raw "
                     f"baseline; choose from {suite}")
    torch.set_num_threads(1)
    report = {task: scaling(task, args.copies, args.threads, args.rounds, args.frames)
              for task in args.tasks}
    print(json.dumps({"rounds": args.rounds, "frames": args.frames, "tasks": report}))


if __name__ == "__main__":
    main()

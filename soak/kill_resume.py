"""Crash soak: ``rf-gym run`` killed with SIGKILL at random moments, resumed each time.

A reference run goes to its end uninterrupted. The same run (same seed and options) is then
started in another folder, killed with SIGKILL (its whole process group: the search and its
training workers) after a random delay, and resumed with ``rf-gym resume``, again and again,
until ``--kills`` kills have landed; then it is left to finish. After every kill the stored
tree is checked: every candidate finished before is still there, unchanged (none lost, none
trained again: a retrained node would carry a new wall time). At the end the tree must equal
the reference's, node for node, with exactly ``budget`` candidates.

Each kill is classed by what the run was doing: ``training`` when a training worker used CPU
in the 0.1 s before the kill, else ``search`` (start-up, the designer, the agent, a commit).

    python soak/kill_resume.py           # 20 kills (about 10 minutes here)
    python soak/kill_resume.py --quick   # 4 kills

The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TASK = "cartpole-balance"
SMALL = ["--ppo.num-envs", "8", "--ppo.frames-per-batch", "512", "--ppo.minibatch-size", "256",
         "--ppo.epochs", "1", "--ppo.eval-episodes", "2"]


def command(folder: Path, args) -> list[str]:
    """The run's command line; ``rf-gym resume`` once the folder holds the run's settings."""
    if (folder / "config.json").exists():
        return [sys.executable, "-m", "rf_gym.lab.cli", "resume", "--run", str(folder),
                "--no-progress"]
    budget, seed, agent = args.budget, args.seed, args.agent
    return [sys.executable, "-m", "rf_gym.lab.cli", "run", "--task", TASK, "--agent", agent,
            "--budget", str(budget), "--seed", str(seed), "--frames-per-candidate", "2048",
            "--run-dir", str(folder), "--no-cache", "--no-report", "--no-progress",
            "--reeval-seeds", "0", "--slots", "4", "--workers", "2", *SMALL,
            *getattr(args, "extra", [])]


def snapshot(folder: Path) -> dict[int, tuple]:
    """Every stored candidate: ``id -> (everything compared, wall time)``."""
    from rf_gym.search.tree import DB_NAME, SearchTree

    try:
        tree = SearchTree.load(folder / DB_NAME)
    except FileNotFoundError:  # none yet, or killed before its root was written (UnwrittenTree)
        return {}
    try:
        return {n.id: ((n.parent, n.operator, n.partners, n.code, n.status, n.score, n.seed,
                        n.frames, json.dumps(n.curves, sort_keys=True)), n.wall_time)
                for n in tree.candidates}
    finally:
        tree.close()


def _cpu_ticks(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])
    except (OSError, IndexError, ValueError):
        return 0


def _workers(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as children:
            return [int(c) for c in children.read().split()]
    except OSError:
        return []


def kill_at_random(folder: Path, args, rng: random.Random, max_delay: float) -> str | None:
    """Starts (or resumes) the run and kills it after a random delay: the phase it was in,
    or None when the run finished first."""
    proc = subprocess.Popen(command(folder, args),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + rng.uniform(0.5, max_delay)
    while time.monotonic() < deadline - 0.1:
        if proc.poll() is not None:
            return _finished(proc)
        time.sleep(0.05)
    workers = _workers(proc.pid)
    before = [_cpu_ticks(w) for w in workers]
    time.sleep(0.1)
    busy = any(_cpu_ticks(w) > b for w, b in zip(workers, before, strict=True))
    if proc.poll() is not None:
        return _finished(proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    return "training" if busy else "search"


def _finished(proc: subprocess.Popen) -> None:
    if proc.returncode != 0:
        raise RuntimeError(f"the run failed (exit {proc.returncode}): "
                           f"{proc.stderr.read().decode()[-2000:]}")
    return None


def soak(args) -> dict:
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        reference, killed = Path(tmp) / "reference", Path(tmp) / "killed"
        start = time.monotonic()
        subprocess.run(command(reference, args),
                       check=True, stdout=subprocess.DEVNULL)
        reference_s = time.monotonic() - start
        want = snapshot(reference)
        phases: collections.Counter[str] = collections.Counter()
        seen: dict[int, tuple] = {}
        lost = retrained = lives = 0
        # delays up to a fifth of the whole run: each life gets some work done
        max_delay = max(2.0, reference_s / 5)
        while True:
            lives += 1
            phase = kill_at_random(killed, args, rng, max_delay) if sum(phases.values()) \
                < args.kills else _run_to_end(killed, args)
            now = snapshot(killed)
            lost += sum(1 for i in seen if i not in now)
            retrained += sum(1 for i, v in seen.items() if i in now and now[i] != v)
            seen.update(now)
            if phase is None:
                break
            phases[phase] += 1
        final = snapshot(killed)
        shutil.rmtree(killed, ignore_errors=True)
    same = {i: v[0] for i, v in final.items()} == {i: v[0] for i, v in want.items()}
    return {"budget": args.budget, "agent": args.agent, "kills": sum(phases.values()),
            "kills_by_phase": dict(phases), "lives": lives, "lost_nodes": lost,
            "retrained_nodes": retrained, "candidates": len(final),
            "budget_exact": len(final) == args.budget, "same_tree_as_uninterrupted": same,
            "reference_s": round(reference_s, 1)}


def _run_to_end(folder: Path, args) -> None:
    subprocess.run(command(folder, args), check=True,
                   stdout=subprocess.DEVNULL)
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--budget", type=int, default=24)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--agent", default="mcts")
    parser.add_argument("--quick", action="store_true", help="4 kills, budget 8")
    parser.add_argument("--seeds-per-candidate", type=int, default=1,
                        help="seeds each candidate trains (a kill then often lands mid-job)")
    args = parser.parse_args(argv)
    args.extra = ["--seeds-per-candidate", str(args.seeds_per_candidate)]
    if args.quick:
        args.kills, args.budget = 4, 8
    out = soak(args)
    print(json.dumps(out))
    ok = out["same_tree_as_uninterrupted"] and out["budget_exact"] and not out["lost_nodes"] \
        and not out["retrained_nodes"]
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

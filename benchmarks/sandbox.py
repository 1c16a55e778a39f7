"""The sandbox against its corpora: what it refuses, what it accepts, and what that costs.

Every hostile or broken program of ``tests/reward_corpus.py`` must be refused with its
``RewardCodeError`` kind; every LLM-style program of ``tests/reward_corpus_accepted.py``
(whole programs for the built-in tasks, and one-construct probes on the tests' toy task)
must be accepted and give a finite reward. Each program is compiled and smoke-tested
(``rf_gym.reward.compile_reward``) with the smoke test's kept outcomes forgotten, so every
time is a fresh compile and a real round trip to the smoke-test child.

    python benchmarks/sandbox.py            # every program, 3 rounds of timing
    python benchmarks/sandbox.py --quick    # one round

The last line is one JSON object; the exit status is 1 if any program got the wrong answer.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reward_corpus import CORPUS  # noqa: E402  (tests/: the corpora are the tests')
from reward_corpus_accepted import PROBES, PROGRAMS, probe_code  # noqa: E402
from sandbox_helpers import MEMORY_MB, TIMEOUT_S, compile_code, inputs  # noqa: E402

import envs  # noqa: E402
from rf_gym.reward import RewardCodeError, compile_reward, sandbox  # noqa: E402


def _timed(build) -> tuple[float, object]:
    sandbox.forget_smoke_outcomes()
    start = time.perf_counter()
    try:
        outcome = build()
    except RewardCodeError as error:
        outcome = error
    return (time.perf_counter() - start) * 1e3, outcome


def refused(rounds: int) -> dict:
    kinds: collections.Counter[str] = collections.Counter()
    wrong, times = [], []
    for name, code, kind, _, needle in CORPUS:
        for _ in range(rounds):
            ms, outcome = _timed(lambda code=code: compile_code(code))
            times.append(ms)
        if not isinstance(outcome, RewardCodeError) or outcome.kind != kind \
                or needle not in str(outcome):
            wrong.append({"id": name, "expected": kind, "got": repr(outcome)[:200]})
        kinds[kind] += 1
    return {"programs": len(CORPUS), "by_kind": dict(sorted(kinds.items())), "wrong": wrong,
            "ms_median": float(np.median(times)), "ms_p90": float(np.percentile(times, 90))}


def accepted(rounds: int) -> dict:
    wrong = {"programs": [], "probes": []}
    times = {"programs": [], "probes": []}
    tasks = set()
    for name, task, code in PROGRAMS:
        spec = envs.make_task(task)
        tasks.add(task)
        for _ in range(rounds):
            ms, program = _timed(lambda code=code, spec=spec: compile_reward(
                code, spec, timeout_s=TIMEOUT_S, memory_mb=4 * MEMORY_MB))
            times["programs"].append(ms)
        if isinstance(program, RewardCodeError):
            wrong["programs"].append({"id": name, "got": str(program)[:200]})
            continue
        state = {k: torch.from_numpy(v)
                 for k, v in spec.sample_state(64, np.random.default_rng(0)).items()}
        reward, _ = program(state, torch.rand(64, spec.action_dim) * 2 - 1)
        if not torch.isfinite(reward).all():
            wrong["programs"].append({"id": name, "got": "a reward that is not finite"})
    for name, lines in PROBES.items():
        for _ in range(rounds):
            ms, program = _timed(lambda lines=lines: compile_code(probe_code(lines)))
            times["probes"].append(ms)
        if isinstance(program, RewardCodeError):
            wrong["probes"].append({"id": name, "got": str(program)[:200]})
        elif not torch.isfinite(program(*inputs())[0]).all():
            wrong["probes"].append({"id": name, "got": "a reward that is not finite"})
    return {"programs": len(PROGRAMS), "tasks": len(tasks), "probes": len(PROBES),
            **{f"wrong_{k}": v for k, v in wrong.items()},
            **{f"{k}_ms_median": float(np.median(v)) for k, v in times.items()},
            **{f"{k}_ms_p90": float(np.percentile(v, 90)) for k, v in times.items()}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="timed compiles of each program")
    parser.add_argument("--quick", action="store_true", help="one round")
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    rounds = 1 if args.quick else args.rounds
    torch.set_num_threads(1)
    out = {"benchmark": "sandbox", "quick": args.quick, "rounds": rounds,
           "refused": refused(rounds), "accepted": accepted(rounds)}
    print(json.dumps(out))
    good = out["accepted"]
    return 1 if out["refused"]["wrong"] or good["wrong_programs"] or good["wrong_probes"] else 0


if __name__ == "__main__":
    raise SystemExit(main())

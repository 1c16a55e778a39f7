"""Fault soak of the LLM designer: a search against a loopback server that misbehaves.

The OpenAI-compatible server on 127.0.0.1 (the tests' ``FakeLLMServer``) answers each request
with a fault drawn from a seeded schedule: a reply slower than the client's timeout, storms of
429 with ``Retry-After``, 5xx, a JSON body cut in half, ``choices: []``, a 1 MB reply, and a
response that stalls half-way; the other requests get a good reply. A real search (MCTS,
real short trainings) runs against it. The soak passes when the run completes with its full
budget, nothing raises, and the designer's ledger counts exactly the faults the server
injected, kind by kind.

    python soak/llm_faults.py            # 400 requests' worth of faults (a few minutes)
    python soak/llm_faults.py --quick    # a shorter run

The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import collections
import json
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the loopback server lives with the tests

from fake_llm_server import (  # noqa: E402
    Broken,
    FakeLLMServer,
    Slow,
    Status,
    default_responder,
)

TIMEOUT_S = 0.5
FAULTS = ("timeout", "storm_429", "http_5xx", "truncated", "empty_choices", "huge", "stall")
LEDGER_KIND = {"timeout": "timeout", "stall": "timeout", "truncated": "connection",
               "empty_choices": "empty_choices", "huge": "oversized_reply"}
"""The ledger entry each injected fault must produce (429 and 5xx: ``http_<status>``)."""


class FaultySchedule:
    """A responder that injects a fault into a share of the requests (seeded)."""

    def __init__(self, seed: int, rate: float) -> None:
        self.rng, self.rate = random.Random(seed), rate
        self.injected: collections.Counter[str] = collections.Counter()
        self.storm = 0

    def __call__(self, body: dict):
        if self.storm > 0:  # a storm: several 429s in a row
            self.storm -= 1
            return self._count("http_429", Status(429, {"Retry-After": "0.05"}))
        if self.rng.random() >= self.rate or "Rating:" in body["messages"][-1]["content"]:
            return default_responder(body)
        fault = self.rng.choice(FAULTS)
        if fault == "timeout":
            return self._count("timeout", Slow(TIMEOUT_S * 3))
        if fault == "storm_429":
            self.storm = self.rng.randint(1, 3)
            return self._count("http_429", Status(429, {"Retry-After": "0.05"}))
        if fault == "http_5xx":
            status = self.rng.choice((500, 502, 503))
            return self._count(f"http_{status}", Status(status))
        if fault in ("truncated", "empty_choices", "huge"):
            return self._count(LEDGER_KIND[fault], Broken(fault))
        return self._count("timeout", Broken("stall", seconds=TIMEOUT_S * 3))

    def _count(self, kind: str, behaviour):
        self.injected[kind] += 1
        return behaviour


def run(budget: int, seed: int, rate: float, folder: Path) -> dict:
    from rf_gym.designers import LLMDesigner
    from rf_gym.executors.base import InlineExecutor
    from rf_gym.lab.runs import RunConfig, run_search
    from rf_gym.training import PPOConfig

    schedule = FaultySchedule(seed, rate)
    ppo = PPOConfig(num_envs=8, frames_per_batch=256, minibatch_size=128, epochs=1,
                    eval_episodes=2)
    cfg = RunConfig.of(task="cartpole-balance", designer="llm", budget=budget,
                       frames_per_candidate=512, ppo=ppo, cache=False, run_dir=folder,
                       seed=seed, reeval_seeds=0, report=False, slots=4, profile="controlled")
    start = time.perf_counter()
    with FakeLLMServer(schedule) as server:
        # 6 requests per call: a 429 storm (up to 4 in a row) must not exhaust them
        designer = LLMDesigner(base_url=server.base_url, model="fake-model", api_key="x",
                               request_timeout=TIMEOUT_S, http_attempts=6, backoff_base=0.01)
        summary = run_search(cfg, designer=designer, executor=InlineExecutor(), progress=False)
        requests = server.request_count
    ledger = dict(designer.ledger)
    counted = {kind: ledger.get(kind, 0) for kind in schedule.injected}
    return {"budget": budget, "requests": requests, "injected": dict(schedule.injected),
            "ledger": ledger, "every_fault_counted": counted == dict(schedule.injected),
            "ledger_in_summary": summary["llm_failures_this_process"] == ledger,
            "complete": summary["candidates"] == budget, "candidates": summary["candidates"],
            "failed_candidates": summary["failed"], "failed_calls": ledger.get("failed_call", 0),
            "wall_s": round(time.perf_counter() - start, 1)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=int, default=48)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rate", type=float, default=0.35, help="share of faulty requests")
    parser.add_argument("--quick", action="store_true", help="budget 12")
    args = parser.parse_args(argv)
    budget = 12 if args.quick else args.budget
    with tempfile.TemporaryDirectory() as tmp:
        out = run(budget, args.seed, args.rate, Path(tmp) / "run")
    print(json.dumps(out))
    return 0 if out["every_fault_counted"] and out["complete"] else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""Short versions of the soaks in ``soak/``: SIGKILL-and-resume, and a faulty LLM server.

Both use real parts: the ``rf-gym`` command line in subprocesses with real trainings, and a
real loopback HTTP server with the real LLM designer and OpenAI SDK.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "soak"))

import kill_resume  # noqa: E402
import llm_faults  # noqa: E402
from fake_llm_server import Broken, FakeLLMServer, Slow, Status  # noqa: E402

from rf_gym.designers import LLMDesigner  # noqa: E402


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads /proc")
@pytest.mark.parametrize("seeds", [1, pytest.param(2, marks=pytest.mark.slow)],
                         ids=["k1", "k2"])
def test_killed_and_resumed_run_builds_the_uninterrupted_tree(seeds):
    """Killed at random moments (with two seeds a candidate, often in the middle of a
    two-seed job) and resumed, the run builds the tree of an uninterrupted run."""
    args = argparse.Namespace(kills=2, budget=4, seed=1, agent="mcts",
                              extra=["--seeds-per-candidate", str(seeds)])
    out = kill_resume.soak(args)
    assert out["kills"] == 2
    assert out["same_tree_as_uninterrupted"] and out["budget_exact"], out
    assert out["lost_nodes"] == 0 and out["retrained_nodes"] == 0, out


def test_search_against_a_faulty_server_completes_and_counts_every_fault(tmp_path):
    out = llm_faults.run(budget=8, seed=3, rate=0.5, folder=tmp_path / "run")
    assert out["complete"] and out["every_fault_counted"] and out["ledger_in_summary"], out
    assert sum(out["injected"].values()) >= 5, out


@pytest.mark.parametrize(("fault", "kind"), [
    (Slow(2.0), "timeout"),
    (Broken("stall", seconds=2.0), "timeout"),
    (Broken("truncated"), "connection"),
    (Status(429, {"Retry-After": "0.01"}), "http_429"),
    (Status(503), "http_503"),
    (Broken("empty_choices"), "empty_choices"),
    (Broken("huge"), "oversized_reply"),
])
def test_each_fault_is_survived_and_counted(fault, kind):
    import envs
    from rf_gym import SearchTree
    from rf_gym.designers import DesignRequest

    with FakeLLMServer() as server:
        server.push(fault)
        designer = LLMDesigner(base_url=server.base_url, model="fake-model", api_key="x",
                               request_timeout=0.4, http_attempts=3, backoff_base=0.01)
        task = envs.make_task("cartpole-balance")
        tree = SearchTree(task.name, 4)
        proposal = designer.propose(DesignRequest("init", [tree[0]], task, seed=0), tree)
    assert proposal.error is None and "def compute_reward" in proposal.code
    assert designer.ledger[kind] == 1, dict(designer.ledger)
    assert server.request_count == 2  # the fault, then one good reply

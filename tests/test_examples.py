"""The examples run as a user would run them, and print what they promise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(name: str) -> str:
    result = subprocess.run([sys.executable, str(EXAMPLES / name)], capture_output=True,
                            text=True, timeout=600, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_random_search_prints_the_best_node():
    out = run("random_search.py")
    assert "best score" in out and "def compute_reward(state, action):" in out


@pytest.mark.parametrize("lines", [50])
def test_custom_agent_is_short_and_runs(lines):
    assert len((EXAMPLES / "custom_agent.py").read_text().splitlines()) < lines
    out = run("custom_agent.py")
    assert "crossover" in out and "mutation" in out


def test_custom_task_is_short_and_searched_end_to_end():
    assert len((EXAMPLES / "custom_task.py").read_text().splitlines()) < 40
    out = run("custom_task.py")
    assert "point-mass-easy (observation_dim 4)" in out
    assert out.count("#") == 3 and "init" in out and "failed" not in out  # all trained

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


@pytest.mark.slow
def test_the_classroom_demo_films_the_best_reward_and_says_where_to_look(tmp_path):
    """The README's demo at a small size: the search, the video beside the native reward
    (read back: frames that differ) and the report, each named in what it prints."""
    import av
    import numpy as np

    result = subprocess.run(
        [sys.executable, str(EXAMPLES / "classroom_demo.py"), "--budget", "3", "--frames",
         "4096", "--steps", "24", "--size", "64", "48", "--no-progress", "--run-dir",
         str(tmp_path / "demo")], capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONWARNINGS": "ignore", "MUJOCO_GL": "egl"})
    assert result.returncode == 0, result.stderr[-3000:]
    out = result.stdout
    assert "Where to look:" in out and "report.html" in out and "video.mp4" in out
    video = next(line.strip() for line in out.splitlines() if line.strip().endswith(".mp4"))
    with av.open(video) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) >= 2 and frames[0].shape[1] == 128  # two 64-pixel panels side by side
    assert not np.array_equal(frames[0], frames[-1])
    assert "<video" in (tmp_path / "demo" / "report.html").read_text()

"""The learned searcher: trained by MaskablePPO on the surrogate meta-env, it must beat the
random agent there; saved, it is an agent of ``rf-gym run``; a bad file gets a clear error.

These are real trainings of the searcher (two thousand surrogate meta-steps), not doubles.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import agents
from agents.learned import PACKAGED

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_searcher.py"
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def test_a_short_training_beats_random_on_the_surrogate(tmp_path):
    path = tmp_path / "searcher.zip"
    out = subprocess.run([sys.executable, str(EXAMPLE), "--tasks", "cartpole-swingup",
                          "--steps", "2048", "--eval-seeds", "12", "--out", str(path)],
                         capture_output=True, text=True, timeout=600, env=ENV)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    row = report["tasks"]["cartpole-swingup"]
    assert row["learned"] > row["random"], row
    assert report["steps"] == 2048 and path.is_file()

    run = subprocess.run([sys.executable, "-m", "rf_gym.lab.cli", "run", "--agent", "learned",
                          "--agent-file", str(path), "--executor", "surrogate", "--budget", "6",
                          "--frames-per-candidate", "61440", "--reeval-seeds", "0",
                          "--run-dir", str(tmp_path / "run"), "--no-progress"],
                         capture_output=True, text=True, timeout=300, env=ENV)
    assert run.returncode == 0, run.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["agent"] == "learned" and summary["candidates"] == 6


def test_the_packaged_searcher_acts_on_any_budget(fake_executor):
    import rf_gym

    assert PACKAGED.is_file()
    for budget in (3, 40):
        env = rf_gym.RewardDesignEnv(task="cartpole-swingup", budget=budget,
                                     executor=fake_executor)
        agent = agents.make("learned", seed=1)
        obs, info = env.reset(seed=1)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            assert "illegal_action" not in info
            done = terminated or truncated
        assert len(env.tree) == budget + 1


def test_a_bad_file_gets_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="train one with examples/train_searcher.py"):
        agents.make("learned", path=tmp_path / "missing.zip")
    junk = tmp_path / "junk.zip"
    junk.write_text("not a model")
    with pytest.raises(ValueError, match="is not a saved MaskablePPO model"):
        agents.make("learned", path=junk)


def test_an_agent_file_without_the_learned_agent_is_refused(tmp_path):
    from rf_gym.config import ConfigError
    from rf_gym.lab.compare import CompareConfig
    from rf_gym.lab.runs import RunConfig

    with pytest.raises(ConfigError, match="agent_file=.*no learned agent is asked for"):
        RunConfig(agent="mcts", agent_file=tmp_path / "s.zip")
    with pytest.raises(ConfigError, match="agents: mcts, greedy"):
        CompareConfig(agents=("mcts", "greedy"), agent_file=tmp_path / "s.zip")
    assert RunConfig(agent="learned", agent_file=tmp_path / "s.zip").agent_kwargs() == {
        "path": tmp_path / "s.zip"}

"""The learned searcher: trained by MaskablePPO on the surrogate meta-env, it must beat the
random agent there; a few hundred meta-steps must teach it a rule a reward pays for; saved,
it is an agent of ``rf-gym run``; a bad file gets a clear error.

These are real trainings of the searcher on the real meta-env (designer, sandbox and
surrogate executor). The one test double is the reward of
``test_a_few_hundred_meta_steps_learn_what_pays``, which pays for one search rule instead of
the surrogate's scores: on the packaged surrogate the best fixed rule (fresh designs only)
beats random by about 0.02-0.03, and a 384-step training on its scores beat random for only
6 of 8 training seeds, by +0.0065 on average (README): too little for one such training to
show reliably.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import agents
import rf_gym
from agents.learned import PACKAGED

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_searcher.py"
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def test_a_short_training_beats_random_on_the_surrogate(tmp_path):
    path = tmp_path / "searcher.zip"
    out = subprocess.run([sys.executable, str(EXAMPLE), "--tasks", "cartpole-swingup",
                          "--steps", "2048", "--eval-seeds", "40", "--out", str(path)],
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


def _mutates_a_best_node(obs: dict, action: dict) -> bool:
    scored = np.where(obs["status"] > 0, obs["score"], -np.inf)
    scored[0] = -np.inf  # the root
    node = int(action["node"])
    return int(action["operator"]) == 1 and np.isfinite(scored[node]) \
        and scored[node] >= scored.max()


class PaysForMutatingTheBest(gym.Wrapper):
    """Test double of the outcome: a step pays 1 when it mutates a best-scored node, else 0
    (the env, its designer, sandbox and surrogate run as they are)."""

    def reset(self, **kwargs):
        self.obs, info = self.env.reset(**kwargs)
        return self.obs, info

    def step(self, action):
        raw = self.env.unflatten(action)
        paid = float(_mutates_a_best_node(self.obs, raw))
        self.obs, _, terminated, truncated, info = self.env.step(action)
        return self.obs, paid, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        return self.env.action_masks()


def _share_mutating_the_best(agent: agents.Agent, episodes: int = 8) -> float:
    """How often the agent mutates a best-scored node, over searches of budget 16."""
    from rf_gym.surrogate import SurrogateExecutor

    hits = steps = 0
    for seed in range(100, 100 + episodes):
        env = rf_gym.RewardDesignEnv(task="cartpole-swingup", budget=16,
                                     executor=SurrogateExecutor(), frames_per_candidate=61440)
        obs, info = env.reset(seed=seed)
        agent.reset(seed=seed)
        done = False
        while not done:
            action = agent.act(obs, info)
            hits += _mutates_a_best_node(obs, action)
            steps += 1
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
    return hits / steps


@pytest.mark.parametrize("seed", [0, 1])
def test_a_few_hundred_meta_steps_learn_what_pays(tmp_path, seed, monkeypatch):
    """384 meta-steps of the shipped learner settings make the searcher take the paid action
    (one of about 4N legal ones) at least twice as often as random, which wires the flat
    action, the mask, the shared node scorer and saving to one another. Measured: random
    0.07; learned 0.25-0.34 for training seeds 0-5."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.learned_policy import learner
    from rf_gym.rl import FlatActions
    from rf_gym.surrogate import SurrogateExecutor

    def make():
        env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=16,
                       executor=SurrogateExecutor(), frames_per_candidate=61440)
        return PaysForMutatingTheBest(FlatActions(env))

    model = learner(DummyVecEnv([make]), budget=16, seed=seed)
    scratch = tmp_path / "tempdir"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    model.learn(total_timesteps=384)
    assert not list(scratch.iterdir()), "SB3's logger left a folder in the tempdir"
    model.save(tmp_path / "searcher.zip")
    learned = _share_mutating_the_best(agents.make("learned", path=tmp_path / "searcher.zip"))
    chance = _share_mutating_the_best(agents.make("random"))
    assert learned >= 2 * chance, (learned, chance)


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


def test_the_example_refuses_a_task_the_surrogate_cannot_predict():
    out = subprocess.run([sys.executable, str(EXAMPLE), "--tasks", "walker-walk"],
                         capture_output=True, text=True, timeout=120, env=ENV)
    assert out.returncode == 2
    assert "--tasks: the surrogate has recorded trainings of ['cartpole-balance', " \
           "'cartpole-swingup', 'finger-spin', 'reacher-easy'] only, got ['walker-walk']" \
           in out.stderr


def test_the_surrogate_return_adds_up_to_the_final_best_estimate():
    """The learning env pays the change in the best node's noise-free estimate, so an
    episode's return is that estimate when the budget is spent, as ``best_estimates``
    reads it after a search by the same actions."""
    from rf_gym.rl import best_estimates, surrogate_env

    env = surrogate_env("cartpole-swingup", budget=6)
    env.reset(seed=3)
    rng, total, done, steps = np.random.default_rng(0), 0.0, False, 0
    while not done:
        _, reward, terminated, truncated, _ = env.step(rng.choice(np.flatnonzero(
            env.action_masks())))
        total, done, steps = total + reward, terminated or truncated, steps + 1
    core = env.unwrapped.core
    assert steps == 6 and total > 0
    assert total == pytest.approx(core.executor.best_estimate(core.tree, core.task), abs=1e-12)
    env.close()
    twice = [best_estimates(agents.make("random"), "cartpole-swingup", 6, [3, 4])
             for _ in range(2)]
    assert twice[0] == twice[1] and all(v > 0 for v in twice[0])

"""The learned searcher: trained by MaskablePPO on the surrogate meta-env, it must beat the
random agent there, after 2,048 meta-steps of the shipped settings and after 384 of
``SHORT_TRAINING``; those 384 must move it toward what the surrogate pays for, and teach it
a rule that a test-double reward pays for; saved, it is an agent of ``rf-gym run``; a bad
file gets a clear error.

These are real trainings of the searcher on the real meta-env (designer, sandbox and
surrogate executor). The test doubles are three rewards: the negated surrogate reward of the
control in ``test_a_few_hundred_meta_steps_on_the_surrogate_favour_what_it_pays``, a reward
of zero for every step, and the reward of ``test_a_few_hundred_meta_steps_learn_what_pays``,
which pays for one search rule instead of the surrogate's scores.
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


@pytest.mark.slow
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


class RewardDouble(gym.Wrapper):
    """Base of the test doubles of the outcome: the env, its designer, sandbox, surrogate and
    action mask run as they are; a subclass replaces the reward."""

    def action_masks(self) -> np.ndarray:
        return self.env.action_masks()


class PaysForMutatingTheBest(RewardDouble):
    """Test double of the outcome: a step pays 1 when it mutates a best-scored node, else 0."""

    def reset(self, **kwargs):
        self.obs, info = self.env.reset(**kwargs)
        return self.obs, info

    def step(self, action):
        raw = self.env.unflatten(action)
        paid = float(_mutates_a_best_node(self.obs, raw))
        self.obs, _, terminated, truncated, info = self.env.step(action)
        return self.obs, paid, terminated, truncated, info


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
    from rf_gym.meta.rl import FlatActions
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


def _random_steps(searches: int):
    """Observations of uniformly random searches of budget 16 on the cartpole-swingup
    surrogate learning env, with each step's operator and gain in the best estimate."""
    from rf_gym.meta.rl import surrogate_env

    env = surrogate_env("cartpole-swingup", 16)
    steps = []
    for seed in range(2000, 2000 + searches):
        obs, _ = env.reset(seed=seed)
        rng, done, t = np.random.default_rng(seed), False, 0
        while not done:
            action = int(rng.choice(np.flatnonzero(env.action_masks())))
            after, gain, terminated, truncated, _ = env.step(action)
            steps.append((obs, t, action // env.capacity, gain))
            obs, done, t = after, terminated or truncated, t + 1
    env.close()
    return steps


def _mass_on(policy, observations, operators) -> tuple[float, float]:
    """The policy's mean probability of a legal action of ``operators`` over the
    observations, and uniform choice's (the random agent's)."""
    import torch

    from agents.learned_policy import action_logits

    batch = {k: torch.as_tensor(np.stack([o[k] for o in observations]))
             for k in observations[0]}
    mask = batch["action_mask"].reshape(len(observations), -1).bool()
    ops = torch.arange(mask.shape[1]) // (mask.shape[1] // 5)
    paid = torch.isin(ops, torch.tensor(sorted(operators)))
    with torch.no_grad():
        probs = action_logits(policy, batch).masked_fill(~mask, -torch.inf).softmax(1)
    chance = (mask & paid).sum(1) / mask.sum(1)
    return float((probs * paid).sum(1).mean()), float(chance.mean())


class NegatedReward(RewardDouble):
    """Test double of the outcome: the surrogate's gain with its sign turned."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, -reward, terminated, truncated, info


class ZeroReward(RewardDouble):
    """Test double of the outcome: every step pays 0."""

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, 0.0, terminated, truncated, info


SEARCHES = range(2000, 2100)  # _random_steps' seeds


@pytest.fixture(scope="module")
def random_steps():
    return _random_steps(len(SEARCHES))


@pytest.fixture(scope="module")
def short_trainings(tmp_path_factory):
    """Searchers trained for 384 meta-steps with ``SHORT_TRAINING``, training seeds 0-2,
    each with the file it was saved to."""
    from agents.learned_policy import SHORT_TRAINING, train_on_surrogate

    folder, trained = tmp_path_factory.mktemp("short_trainings"), []
    for seed in (0, 1, 2):
        model = train_on_surrogate(["cartpole-swingup"], 16, 384, seed, **SHORT_TRAINING)
        model.save(folder / f"searcher{seed}.zip")
        trained.append((model, folder / f"searcher{seed}.zip"))
    return trained


@pytest.mark.slow
def test_a_few_hundred_meta_steps_on_the_surrogate_favour_what_it_pays(random_steps,
                                                                       short_trainings):
    """384 meta-steps on the surrogate's own reward (``SHORT_TRAINING``) move the searcher
    toward the operators whose steps gain most, and the same training on the negated reward
    moves it away from them.

    What the operators gain is read from 100 uniformly random searches (the one that gains
    most over the average step is the one that pays; ``benchmarks/learned_searcher.py``
    prints them all), and its probability is read from the policy on those searches'
    trees, so no action draws add noise. With the designer whose refinements address the
    feedback, init gains most (+0.0028 over the average step; mutation +0.0007, the other
    refinements below it) and the margin is thin: measured 0.139, 0.111 and 0.173 for
    training seeds 0-2 against 0.123 for a uniform choice."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.learned_policy import SHORT_TRAINING, learner
    from rf_gym.meta.rl import surrogate_env
    from rf_gym.search.operators import OPERATORS

    t, op, gain = (np.array(column) for column in list(zip(*random_steps, strict=True))[1:])
    relative = gain - np.array([gain[t == i].mean() for i in range(16)])[t]
    by_operator = {o.name: relative[op == o.index].mean() for o in OPERATORS}
    top = sorted(by_operator, key=by_operator.get)[-1:]
    assert by_operator[top[0]] > 0, by_operator
    paid = {o.index for o in OPERATORS if o.name in top}
    trees, masses = [s[0] for s in random_steps], []
    for model, _ in short_trainings:
        learned, chance = _mass_on(model.policy, trees, paid)
        masses.append(learned)
    assert np.mean(masses) > 1.1 * chance, (masses, chance)
    negated = learner(DummyVecEnv([lambda: NegatedReward(surrogate_env("cartpole-swingup", 16))]),
                      16, 0, **SHORT_TRAINING)
    negated.learn(total_timesteps=384)
    assert _mass_on(negated.policy, trees, paid)[0] < 0.9 * chance


@pytest.mark.slow
def test_a_few_hundred_meta_steps_on_the_surrogate_beat_random(random_steps, short_trainings):
    """The three 384-step searchers, each searching the same 100 seeds as the random agent
    (budget 16, the surrogate's noise-free estimate of the best node), beat it together.
    Measured: +0.010, +0.004 and +0.017 for training seeds 0-2 (random 0.120), +0.011 in
    all, 3.7 times the standard error of the 300 paired differences (0.003). Across
    training seeds the margin is thinner than that: over the benchmark's 400 searches,
    seeds 0-7 gained -0.003 to +0.017, +0.008 +- 0.003 on average (commit c522e5f,
    2026-12-17)."""
    from rf_gym.meta.rl import best_estimates

    random = np.array([s[3] for s in random_steps]).reshape(len(SEARCHES), 16).sum(1)
    diffs = np.stack([np.array(best_estimates(agents.make("learned", path=path),
                                              "cartpole-swingup", 16, SEARCHES)) - random
                      for _, path in short_trainings])
    assert diffs.mean() > 0, (diffs.mean(1), diffs.std() / np.sqrt(diffs.size), random.mean())


@pytest.mark.parametrize("zero_value_head", [True, False])
def test_on_a_zero_reward_a_short_training_moves_the_policy_only_from_its_value_noise(
        zero_value_head):
    """With every meta-step paying 0, only the value head's initial outputs can make the
    advantages differ from 0. ``SHORT_TRAINING`` starts that head at zero, and 384
    meta-steps leave the policy's parameters exactly as they started; with PyTorch's
    initialisation the same training moves them (by up to 0.04 in the probability of init
    and different thought)."""
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.learned_policy import SHORT_TRAINING, learner
    from rf_gym.meta.rl import surrogate_env

    settings = {**SHORT_TRAINING, "policy_kwargs": dict(zero_value_head=zero_value_head)}
    model = learner(DummyVecEnv([lambda: ZeroReward(surrogate_env("cartpole-swingup", 16))]),
                    16, 0, **settings)
    before = {k: v.clone() for k, v in model.policy.action_net.state_dict().items()}
    model.learn(total_timesteps=384)
    after = model.policy.action_net.state_dict()
    unchanged = all(torch.equal(before[k], after[k]) for k in before)
    assert unchanged == zero_value_head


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
    from rf_gym.lab.compare import CompareConfig
    from rf_gym.lab.runs import RunConfig
    from rf_gym.meta.config import ConfigError

    with pytest.raises(ConfigError, match="agent_file=.*no learned agent is asked for"):
        RunConfig.of(agent="mcts", agent_file=tmp_path / "s.zip")
    with pytest.raises(ConfigError, match="agents: mcts, greedy"):
        CompareConfig.of(agents=("mcts", "greedy"), agent_file=tmp_path / "s.zip")
    with pytest.raises(ConfigError, match="agent_file=.*no such file"):
        RunConfig.of(agent="learned", agent_file=tmp_path / "s.zip")
    (tmp_path / "s.zip").write_bytes(b"")
    assert RunConfig.of(agent="learned", agent_file=tmp_path / "s.zip").agent_kwargs() == {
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
    from rf_gym.meta.rl import best_estimates, surrogate_env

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

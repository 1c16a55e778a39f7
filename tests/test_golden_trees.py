"""Recorded trees: every agent builds exactly the tree it built when the goldens were recorded.

``golden/trees/fake_trees.json``: every agent on every task with the real programmatic
designer and the training test double (``doubles.fake_train``), through both front ends.
``golden/trees/real_trees.json``: every agent on cartpole-swingup with short real PPO
trainings in worker processes. A refactor must reproduce them exactly; a change that means
to alter behaviour re-records them (``python tests/test_golden_trees.py --record``) and says
why in its commit.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from doubles import fake_train

import agents
import envs
import rf_gym
from rf_gym.training import PPOConfig

GOLDEN = Path(__file__).parent / "golden" / "trees"
AGENTS = ("mcts", "greedy", "evolutionary", "random")
REAL_PPO = PPOConfig(num_envs=4, frames_per_batch=1024, minibatch_size=256, epochs=4,
                     eval_episodes=2)


def signature(tree: rf_gym.SearchTree) -> list[dict]:
    return [{"id": n.id, "parent": n.parent, "operator": n.operator,
             "partners": list(n.partners), "depth": n.depth, "status": n.status,
             "error": n.error, "score": None if math.isnan(n.score) else n.score,
             "scaled_score": n.scaled_score, "self_verify": n.self_verify, "seed": n.seed,
             "frames": n.frames, "variant": n.variant, "thought": n.thought, "code": n.code}
            for n in tree.nodes]


def parallel_tree(agent: str, task: str, budget: int, seed: int, **options) -> list[dict]:
    env = rf_gym.parallel_env(task=task, slots=8, budget=budget, **options)
    obs, infos = env.reset(seed=seed)
    searcher = agents.make(agent, seed=seed)
    searcher.reset(seed=seed)
    while env.agents:
        first = env.agents[0]
        plan = searcher.plan(obs[first], infos[first], len(env.agents))
        obs, _, _, _, infos = env.step(dict(zip(env.agents, plan, strict=False)))
    out = signature(env.tree)
    env.close()
    return out


def gym_tree(agent: str, task: str, budget: int, seed: int, **options) -> list[dict]:
    env = gym.make(rf_gym.ENV_ID, task=task, budget=budget, **options)
    obs, info = env.reset(seed=seed)
    searcher = agents.make(agent, seed=seed)
    searcher.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(searcher.act(obs, info))
        done = terminated or truncated
    out = signature(env.unwrapped.tree)
    env.close()
    return out


def fake_cases() -> dict[str, tuple]:
    cases = {f"{task}|{agent}|parallel": (parallel_tree, agent, task, 30, 1)
             for task in envs.list_tasks() for agent in AGENTS}
    cases.update({f"walker-walk|{agent}|gym": (gym_tree, agent, "walker-walk", 22, 2)
                  for agent in AGENTS})
    return cases


def run_fake(key: str) -> list[dict]:
    fn, *args = fake_cases()[key]
    return fn(*args, executor=rf_gym.InlineExecutor(train_fn=fake_train))


def run_real(agent: str) -> list[dict]:
    return parallel_tree(agent, "cartpole-swingup", 14, 0, frames_per_candidate=1024,
                         ppo=REAL_PPO, workers=2)


def _load(name: str) -> dict:
    return json.loads((GOLDEN / name).read_text())


def _assert_same(got: list[dict], want: list[dict]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g == w, f"node {w['id']} differs: " + ", ".join(
            f"{k}: {g[k]!r} != {w[k]!r}" for k in w if g.get(k) != w[k])


@pytest.mark.parametrize("key", sorted(fake_cases()))
def test_tree_with_the_training_double_is_the_recorded_one(key):
    _assert_same(run_fake(key), _load("fake_trees.json")[key])


@pytest.mark.parametrize("agent", AGENTS)
def test_tree_with_real_training_is_the_recorded_one(agent):
    _assert_same(run_real(agent), _load("real_trees.json")[f"cartpole-swingup|{agent}|parallel"])


def record() -> None:
    """Re-records both golden files with the code as it is now."""
    GOLDEN.mkdir(parents=True, exist_ok=True)
    fake = {key: run_fake(key) for key in sorted(fake_cases())}
    (GOLDEN / "fake_trees.json").write_text(json.dumps(fake, indent=1))
    real = {f"cartpole-swingup|{a}|parallel": run_real(a) for a in AGENTS}
    (GOLDEN / "real_trees.json").write_text(json.dumps(real, indent=1))


if __name__ == "__main__" and "--record" in sys.argv:
    sys.path.insert(0, str(Path(__file__).parent))
    record()

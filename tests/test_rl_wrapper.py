"""The RL-ready wrapper: Gymnasium's checker, vector envs, and MaskablePPO on it unchanged.

Trainings are the search-logic test double (``tests/doubles.py``): these tests are about the
meta-level interface, not about rewards.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rf_gym
from rf_gym.meta.rl import FlatActions


def make(fake_executor=None, budget: int = 6, task: str = "cartpole-swingup"):
    if fake_executor is None:
        from doubles import fake_train

        fake_executor = rf_gym.InlineExecutor(train_fn=fake_train)
    return FlatActions(gym.make(rf_gym.ENV_ID, task=task, budget=budget,
                                executor=fake_executor, cache=False))


def test_check_env_is_clean_and_info_pickles(fake_executor):
    env = make(fake_executor)
    check_env(env.unwrapped)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    pickle.dumps(info)
    legal = np.flatnonzero(env.action_masks())
    assert legal.tolist() == [0]  # only init, at the root, on an empty tree
    obs, reward, terminated, truncated, info = env.step(int(legal[0]))
    pickle.dumps(info)
    assert env.observation_space.contains(obs) and obs["components"][1] >= 0


def test_flat_action_is_operator_times_n_plus_node(fake_executor):
    env = make(fake_executor)
    env.reset(seed=0)
    n = env.capacity
    assert env.unflatten(2 * n + 3)["operator"] == 2 and env.unflatten(2 * n + 3)["node"] == 3
    with pytest.raises(ValueError, match=r"action must be in \[0, "):
        env.unflatten(5 * n)


def test_masks_follow_the_tree_and_a_masked_random_policy_finishes(fake_executor):
    env = make(fake_executor, budget=8)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    done, steps = False, 0
    while not done:
        legal = np.flatnonzero(env.action_masks())
        obs, _, terminated, truncated, info = env.step(int(rng.choice(legal)))
        assert "illegal_action" not in info
        done, steps = terminated or truncated, steps + 1
    assert steps == 8 and len(env.unwrapped.tree) == 9


@pytest.mark.parametrize("kind", ["sync", "subprocess"])
def test_vector_envs_work(kind):
    vector = gym.vector.SyncVectorEnv if kind == "sync" else gym.vector.AsyncVectorEnv
    envs = vector([lambda: make() for _ in range(2)])
    obs, infos = envs.reset(seed=[0, 1])
    assert obs["score"].shape[0] == 2
    obs, rewards, terms, truncs, infos = envs.step(np.zeros(2, np.int64))  # init at the root
    assert rewards.shape == (2,) and obs["status"][:, 1].tolist() == [1, 1]
    envs.close()


def test_maskable_ppo_trains_on_it_unchanged(fake_executor):
    sb3_contrib = pytest.importorskip("sb3_contrib")
    env = make(fake_executor, budget=6)
    model = sb3_contrib.MaskablePPO("MultiInputPolicy", env, n_steps=24, batch_size=12,
                                    n_epochs=1, seed=0, device="cpu")
    model.learn(48)
    obs, _ = env.reset(seed=3)
    action, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
    assert env.action_masks()[int(action)]

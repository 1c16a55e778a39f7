"""The meta-environment: Gymnasium and PettingZoo conformance, masks, illegal actions, seeds."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from doubles import code_score

import envs
import rf_gym
from rf_gym import SearchTree
from rf_gym.designers import ProgrammaticDesigner


def act(op, node, n, partners=()):
    mask = np.zeros(n, np.int8)
    mask[list(partners)] = 1
    return {"operator": op, "node": node, "partners": mask}


def make(fake_executor, budget=4, **kw):
    return gym.make(rf_gym.ENV_ID, task=kw.pop("task", "cartpole-swingup"),
                    designer="programmatic", budget=budget, executor=fake_executor, **kw)


@pytest.mark.parametrize("task", envs.list_tasks())
def test_check_env_on_every_task(task, fake_executor):
    from gymnasium.utils.env_checker import check_env

    env = make(fake_executor, budget=3, task=task)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("task", envs.list_tasks())
def test_parallel_api_on_every_task(task, fake_executor):
    from pettingzoo.test import parallel_api_test

    env = rf_gym.parallel_env(task=task, slots=3, budget=3, executor=fake_executor)
    parallel_api_test(env, num_cycles=30)
    env.close()


def test_episode_rewards_sum_to_best_score(fake_executor):
    env = make(fake_executor, budget=4)
    obs, info = env.reset(seed=0)
    assert obs["action_mask"][0, 0] == 1 and obs["action_mask"].sum() == 1
    total, n = 0.0, env.unwrapped.core.capacity
    for action in [act(0, 0, n), act(0, 0, n), act(1, 1, n), act(2, 1, n)]:
        obs, reward, terminated, truncated, info = env.step(action)
        assert "illegal_action" not in info, info.get("illegal_action")
        total += reward
    assert terminated and not truncated
    tree = env.unwrapped.tree
    assert total == pytest.approx(tree.best().scaled_score)
    assert [n.operator for n in tree.nodes] == ["root", "init", "init", "mutation", "crossover"]
    assert tree[4].partners and set(tree[4].partners) <= {1, 2, 3}  # drawn from the elites
    assert tree[3].variant == "open"
    assert obs["budget_left"][0] == 0 and obs["action_mask"].sum() == 0
    assert info["node"]["scaled_score"] == pytest.approx(code_score(tree[4].code))


@pytest.mark.parametrize(("action", "message"), [
    ({"operator": 1, "node": 0}, "mutation on node 0 is illegal: mutation needs a candidate"),
    ({"operator": 0, "node": 3}, "init on node 3 is illegal: node 3 does not exist"),
    ({"operator": 7, "node": 0}, "operator 7 is out of range"),
    ({"operator": 0, "node": 99}, "node 99 is out of range"),
    ({"node": 0}, "action must be a dict"),
    (np.array([1, 0]), "action must be a dict with 'operator' and 'node'"),
    ((1, 0), "got a tuple: (1, 0)"),
    ([0, 0], "got a list"),
    ({"operator": 0, "node": 0, "variant": 5}, "variant 5 is out of range 0..2 (open, "
                                               "mechanism, parameters)"),
    ({"operator": 0, "node": 0, "context": 7}, "context 7 must be 0 (the whole tree) or a "
                                               "node count from 1"),
])
def test_illegal_actions_train_nothing_and_say_why(action, message, fake_executor):
    env = make(fake_executor)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(action)
    assert reward == 0.0 and not terminated
    assert message in info["illegal_action"]
    assert len(env.unwrapped.tree) == 1
    strict = make(fake_executor, strict=True)
    strict.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape(message.split(":")[0])):
        strict.step(action)


def test_bad_partners_are_illegal(fake_executor):
    env = make(fake_executor, budget=5)
    env.reset(seed=0)
    n = env.unwrapped.core.capacity
    env.step(act(0, 0, n))
    env.step(act(0, 0, n))
    _, _, _, _, info = env.step(act(2, 1, n, partners=(1,)))
    assert "partner 1 must be a finished candidate other than node 1" in info["illegal_action"]
    _, _, _, _, info = env.step(act(2, 1, n, partners=(4,)))
    assert "partner 4" in info["illegal_action"]


def test_illegal_actions_truncate_after_max_steps(fake_executor):
    env = make(fake_executor, budget=2, max_steps=3)
    env.reset(seed=0)
    for _ in range(2):
        *_, truncated, info = env.step({"operator": 1, "node": 0})
        assert not truncated
    *_, truncated, info = env.step({"operator": 1, "node": 0})
    assert truncated


def run_random(env, seed):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    done = False
    while not done:
        legal = np.argwhere(obs["action_mask"])
        op, node = legal[rng.integers(len(legal))]
        obs, _, term, trunc, info = env.step(act(op, node, obs["action_mask"].shape[1]))
        done = term or trunc
    return [(n.operator, n.parent, n.partners, n.code, n.score) for n in env.unwrapped.tree]


def test_same_seed_same_tree(fake_executor):
    a = run_random(make(fake_executor, budget=6), seed=5)
    b = run_random(make(fake_executor, budget=6), seed=5)
    c = run_random(make(fake_executor, budget=6), seed=6)
    assert a == b
    assert [x[3] for x in a] != [x[3] for x in c]


def test_run_dir_persists_every_node(tmp_path, fake_executor):
    env = make(fake_executor, budget=3, run_dir=tmp_path)
    run_random(env, seed=1)
    live = env.unwrapped.tree
    loaded = SearchTree.load(tmp_path)
    assert [(n.code, n.score) for n in loaded.candidates] == [
        (n.code, n.score) for n in live.candidates]
    assert loaded.settings["seed"] == 1


def test_failed_code_becomes_a_failed_node(fake_executor):
    class Broken(ProgrammaticDesigner):
        def propose(self, request, tree):
            proposal = super().propose(request, tree)
            proposal.code = "def compute_reward(state, action):\n    return 1 / 0, {}\n"
            return proposal

    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=Broken(), budget=2,
                   executor=fake_executor)
    obs, _ = env.reset(seed=0)
    obs, reward, *_, info = env.step(act(0, 0, 3))
    assert info["node"]["status"] == "failed" and reward == 0.0
    assert "ZeroDivisionError" in info["node"]["error"] and "line 2" in info["node"]["error"]
    assert obs["status"][1] == 2
    # a failed node can be expanded (its code and error are what the designer fixes), by
    # every operator that has what it needs: not crossover (one candidate) nor different
    # thought (one root subtree)
    assert obs["action_mask"][1:, 1].tolist() == [1, 0, 1, 0]


@pytest.mark.parametrize("local", [True, False])
def test_self_verify_counts_only_for_code_that_passes_its_smoke_test(fake_executor, local):
    """A local self-verify runs while the smoke test does (so also for code that then fails
    it), a model's only after the test passes; a failed node never keeps a rating, and the
    tokens of every attempt count. The controlled profile designs a rejected code again, up
    to 4 attempts."""
    from rf_gym.designers import Usage

    class Rating(ProgrammaticDesigner):  # a spy: counts verify calls, rates everything 0.5
        verify_is_local = local
        calls = 0

        def propose(self, request, tree):
            proposal = super().propose(request, tree)
            if request.node_id == 2:
                proposal.code = "def compute_reward(state, action):\n    return 1 / 0, {}\n"
            return proposal

        def verify(self, proposal, request, tree):
            Rating.calls += 1
            return 0.5, Usage(prompt_tokens=7)

    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=Rating(), budget=3,
                   executor=fake_executor)
    env.reset(seed=0)
    env.step(act(0, 0, 4))
    *_, info = env.step(act(0, 0, 4))
    good, bad = env.unwrapped.tree.nodes[1:]
    assert (good.status, good.self_verify, good.prompt_tokens) == ("ok", 0.5, 7)
    assert (bad.status, bad.self_verify, bad.prompt_tokens) == ("failed", 0.0,
                                                                  28 if local else 0)
    assert bad.designer_data["attempts"] == 4
    assert "ZeroDivisionError" in bad.error and Rating.calls == (5 if local else 1)


def test_parallel_slots_share_one_step(fake_executor):
    env = rf_gym.parallel_env(task="cartpole-swingup", slots=3, budget=4, executor=fake_executor)
    obs, infos = env.reset(seed=0)
    n = env.core.capacity
    actions = {a: act(0, 0, n) for a in env.agents}
    obs, rewards, terms, truncs, infos = env.step(actions)
    tree = env.tree
    assert len(tree) == 4
    assert sum(rewards.values()) == pytest.approx(tree.best().scaled_score)
    actions = {a: act(1, 1, n) for a in env.agents}
    obs, rewards, terms, truncs, infos = env.step(actions)
    assert sum("illegal_action" in i for i in infos.values()) == 2  # only 1 candidate left
    assert all(terms.values()) and env.agents == []


@pytest.mark.parametrize("intensify", [False, True], ids=["plain", "intensify"])
def test_both_front_ends_deliver_the_cores_step_alike(fake_executor, intensify):
    """The reward, the step limit and illegal actions are the core's: a one-slot parallel
    env and the Gymnasium env, given the same actions, give the same step by step."""
    options = dict(task="cartpole-swingup", budget=3, max_steps=6, intensify=intensify)
    gym_env = make(fake_executor, **options).unwrapped
    par_env = rf_gym.parallel_env(slots=1, executor=fake_executor, **options)
    gym_env.reset(seed=3), par_env.reset(seed=3)
    n = gym_env.core.capacity
    for action in [act(1, 0, n), act(0, 0, n), act(2, 3, n), act(0, 0, n), act(1, 2, n)]:
        _, reward, terminated, truncated, info = gym_env.step(action)
        _, rewards, terms, truncs, infos = par_env.step({"slot_0": action})
        assert (reward, terminated, truncated) == (
            rewards["slot_0"], terms["slot_0"], truncs["slot_0"])
        assert info.get("illegal_action") == infos["slot_0"].get("illegal_action")
        assert info.get("node") == infos["slot_0"].get("node")
    assert terminated and len(gym_env.tree) == 4
    assert list(gym_env.tree) == list(par_env.tree)  # wall times aside
    gym_env.close(), par_env.close()


def test_a_pruned_node_that_scores_above_the_best_earns_nothing():
    """A pruned node's partial score is not compared with finished trainings: it is not the
    best (``SearchTree.best``), so its slot's reward is 0 in either front end."""
    from doubles import fake_train

    def pruned_after_the_first(job):
        result = fake_train(job)
        if job.job_id > 2:
            result.pruned, result.scaled_score = (1024, 0.5), 0.99
        return result

    env = rf_gym.parallel_env(task="cartpole-swingup", slots=2, budget=6,
                              executor=rf_gym.InlineExecutor(train_fn=pruned_after_the_first))
    env.reset(seed=0)
    n = env.core.capacity
    env.step({a: act(0, 0, n) for a in env.agents})
    before = env.tree.best_scaled_score()
    _, rewards, _, _, infos = env.step({a: act(0, 0, n) for a in env.agents})
    assert [infos[a]["node"]["status"] for a in rewards] == ["pruned", "pruned"]
    assert rewards == {"slot_0": 0.0, "slot_1": 0.0} and env.tree.best_scaled_score() == before
    env.close()


def test_resume_of_a_run_killed_before_its_root_starts_afresh(tmp_path, fake_executor):
    """A run killed between creating its tree file and writing the root stored nothing:
    resuming it runs the search from the start. The soak test once killed a run there, and
    resuming failed on a missing table."""
    import sqlite3

    sqlite3.connect(tmp_path / "tree.sqlite").close()
    resumed = run_random(make(fake_executor, budget=3, run_dir=tmp_path, resume=True), seed=1)
    assert resumed == run_random(make(fake_executor, budget=3), seed=1)
    assert len(SearchTree.load(tmp_path)) == 4


def test_finished_nodes_of_a_batch_are_committed_before_the_batch_ends(tmp_path):
    from doubles import fake_train

    from rf_gym import Executor

    class DiesMidBatch(Executor):
        def run_iter(self, jobs):
            for index, job in enumerate(jobs):
                if index == 2:
                    raise KeyboardInterrupt  # the process is killed mid-batch
                yield index, fake_train(job)

    env = rf_gym.parallel_env(task="cartpole-swingup", slots=4, budget=4,
                              executor=DiesMidBatch(), run_dir=tmp_path)
    env.reset(seed=0)
    with pytest.raises(KeyboardInterrupt):
        env.step({a: act(0, 0, 5) for a in env.agents})
    assert len(SearchTree.load(tmp_path)) == 3  # root + the two finished candidates


def test_same_seed_same_tree_whatever_the_number_of_workers(tmp_path):
    """Real trainings: each candidate's seed comes from the run seed and its node id."""
    from rf_gym import ProcessExecutor
    from rf_gym.training import PPOConfig

    cfg = PPOConfig(num_envs=8, frames_per_batch=512, minibatch_size=256, epochs=1,
                    eval_episodes=2)
    trees = []
    for workers in (1, 2):
        env = rf_gym.parallel_env(task="pendulum-swingup", slots=3, budget=3,
                                  frames_per_candidate=512, ppo=cfg,
                                  executor=ProcessExecutor(workers=workers))
        env.reset(seed=11)
        env.step({a: act(0, 0, 4) for a in env.agents})
        trees.append([(n.code, n.score, n.curves) for n in env.tree.nodes])
        env.close()
    assert trees[0] == trees[1]
    assert len({code for code, _, _ in trees[0]}) == 4  # root + three different candidates


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"task": "cartpol"}, "invalid option task='cartpol': unknown task 'cartpol'"),
    ({"budget": 0}, "invalid option budget=0: must be an integer >= 1"),
    ({"budget": "16"}, "invalid option budget='16': must be an integer >= 1"),
    ({"frames_per_candidate": -5}, "invalid option frames_per_candidate=-5: must be an int"),
    ({"designer": "gpt"}, "invalid option designer='gpt': must be one of programmatic, llm"),
    ({"executor": "threads"}, "invalid option executor='threads': must be one of process"),
    ({"budjet": 3}, "unknown option 'budjet'. Did you mean 'budget'?"),
    ({"ppo": {"num_env": 3}}, "unknown option 'ppo.num_env'. Did you mean 'ppo.num_envs'?"),
    ({"ppo": {"num_envs": 0}}, "invalid option ppo: PPOConfig.num_envs must be >= 1"),
    ({"feedback": "none"}, "invalid option feedback='none': must be a FeedbackOptions"),
    ({"designer": 3}, "invalid option designer=3: must be a name or a Designer"),
])
def test_bad_construction_arguments_say_what_is_allowed(kwargs, message):
    with pytest.raises(rf_gym.ConfigError, match=re.escape(message)):
        gym.make(rf_gym.ENV_ID, **{"task": "cartpole-swingup", "executor": "inline", **kwargs})


@pytest.mark.parametrize("slots", [0, -2, True, 2.0, "4"])
def test_parallel_env_and_lab_refuse_the_same_slots(slots):
    """The env and the lab's options read one rule for the slots, with one message."""
    from rf_gym.lab.run_config import RunConfig

    message = f"invalid option slots={slots!r}: must be an integer >= 1"
    with pytest.raises(rf_gym.ConfigError, match=re.escape(message)):
        rf_gym.parallel_env(task="cartpole-swingup", slots=slots, executor="inline")
    with pytest.raises(rf_gym.ConfigError, match=re.escape(message)):
        RunConfig.of(slots=slots)

"""Searchers: every agent on both front ends, determinism, and their behaviour in the env.

The method details against the official implementations are in
``test_searchers_faithful.py``."""

from __future__ import annotations

import math

import gymnasium as gym
import pytest

import agents
import rf_gym
from agents.evolutionary import EvolutionaryAgent, Islands
from agents.mcts import RF_AGENT_EXPANSION, trailing_children
from rf_gym import ROOT, Node, SearchTree

AGENTS = agents.list_agents()


def gym_run(agent, executor, budget=10, seed=0, task="cartpole-swingup"):
    env = gym.make(rf_gym.ENV_ID, task=task, budget=budget, executor=executor)
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    done = False
    while not done:
        obs, reward, term, trunc, info = env.step(agent.act(obs, info))
        assert "illegal_action" not in info, info["illegal_action"]
        done = term or trunc
    assert term
    return env.unwrapped.tree


def parallel_run(agent, executor, budget=10, seed=0, slots=8):
    env = rf_gym.parallel_env(task="cartpole-swingup", slots=slots, budget=budget,
                              executor=executor)
    obs, infos = env.reset(seed=seed)
    agent.reset(seed=seed)
    while env.agents:
        first = env.agents[0]
        plan = agent.plan(obs[first], infos[first], len(env.agents))
        obs, rewards, terms, truncs, infos = env.step(dict(zip(env.agents, plan, strict=False)))
        assert not any("illegal_action" in i for i in infos.values())
    return env.tree


def signature(tree):
    return [(n.operator, n.parent, n.partners, n.code, n.score) for n in tree.nodes]


@pytest.mark.parametrize("name", AGENTS)
def test_every_agent_completes_on_both_front_ends(name, fake_executor):
    tree = gym_run(agents.make(name, seed=0), fake_executor)
    assert len(tree) == 11 and tree.best() is not None
    ptree = parallel_run(agents.make(name, seed=0), fake_executor)
    assert len(ptree) == 11


@pytest.mark.parametrize("name", AGENTS)
def test_same_seed_same_tree(name, fake_executor):
    a = signature(parallel_run(agents.make(name, seed=3), fake_executor, budget=12))
    b = signature(parallel_run(agents.make(name, seed=3), fake_executor, budget=12))
    assert a == b


@pytest.mark.parametrize("name", [a for a in AGENTS if a != "random"])
def test_same_decisions_one_at_a_time_or_together(name, fake_executor):
    """Every built-in but ``random`` (whose docstring says why) takes the same decisions
    through the Gymnasium env (one action a step) and ``parallel_env`` (many at once)."""
    one = gym_run(agents.make(name), fake_executor, budget=34)
    together = parallel_run(agents.make(name), fake_executor, budget=34, slots=8)
    assert signature(one) == signature(together)


def test_mcts_expands_in_rf_agents_order(fake_executor):
    one = gym_run(agents.make("mcts"), fake_executor, budget=22)
    ops = [(n.operator, n.variant or "open") for n in one.candidates]
    assert ops[:6] == [("init", "open")] * 6
    assert ops[6:14] == list(RF_AGENT_EXPANSION)
    assert len({n.parent for n in one.candidates[6:14]}) == 1


def test_registry_and_repr():
    assert set(AGENTS) >= {"mcts", "greedy", "evolutionary", "random"}
    assert repr(agents.make("greedy", seed=2)) == \
        "GreedyAgent(seed=2, samples_per_iteration=None, reflect_on='iteration')"
    with pytest.raises(KeyError, match="unknown agent 'mcst'. Did you mean 'mcts'"):
        agents.make("mcst")
    with pytest.raises(TypeError):
        agents.register("x", object)


# ------------------------------------------------------------- agent behaviour
def test_mcts_open_expansion_is_read_from_the_tree(fake_executor):
    tree = gym_run(agents.make("mcts"), fake_executor, budget=9)
    assert trailing_children(tree) == (tree[9].parent, 3)
    assert trailing_children(SearchTree("t", 3)) == (ROOT, 0)


def test_mcts_children_of_one_expansion_share_its_context(fake_executor):
    """rf_gym 0.1 merged two consecutive expansions of one parent into one context; the
    action's context now says where each expansion began."""
    env = rf_gym.parallel_env(task="cartpole-swingup", slots=8, budget=22,
                              executor=fake_executor)
    obs, infos = env.reset(seed=0)
    agent = agents.make("mcts")
    contexts = []
    while env.agents:
        plan = agent.plan(obs["slot_0"], infos["slot_0"], len(env.agents))
        contexts.append({a["context"] for a in plan})
        obs, _, _, _, infos = env.step(dict(zip(env.agents, plan, strict=False)))
    assert contexts == [{1}, {7}, {15}]


def test_mcts_ablation_subset_of_operators():
    tree = SearchTree("cartpole-swingup", 20)
    for i in range(1, 7):
        tree.add(Node(i, ROOT, "init", scaled_score=0.1 * i))
    agent = agents.make("mcts", operators=("init", "mutation", "path_reasoning"))
    ops = {op for op, _ in agent.expansion_ops(tree, 4, 7)}
    assert ops == {"mutation", "path_reasoning"}
    with pytest.raises(ValueError, match="must be a subset"):
        agents.make("mcts", operators=("crossover",))
    with pytest.raises(ValueError, match="rule must be one of rf-agent, rf-gym-0.1"):
        agents.make("mcts", rule="uct")


def test_evolutionary_acceptance_and_trim():
    agent = EvolutionaryAgent(islands=2, island_size=3)
    tree = SearchTree("cartpole-swingup", 40)
    for i, s in enumerate([200, 500, 400, 100, 250, 900, 950], start=1):
        tree.add(Node(i, ROOT, "init", score=s, scaled_score=s / 1000))
    isl = Islands([[1, 3], [2, 4]], {})
    assert not agent.accept(tree, isl, 0, 5)  # 250 is below island 0's mean 300
    assert agent.accept(tree, isl, 0, 6) and isl.members[0] == [1, 3, 6]
    assert agent.accept(tree, isl, 0, 7)
    assert isl.members[0] == [3, 6, 7]  # trimmed: its lowest member (node 1) went


def test_greedy_iterations_reflect_on_the_last_iteration(fake_executor):
    tree = gym_run(agents.make("greedy", samples_per_iteration=3), fake_executor, budget=9)
    ops = [n.operator for n in tree.candidates]
    assert ops == ["init"] * 3 + ["mutation"] * 6
    best_first = max(tree.candidates[:3], key=lambda n: n.scaled_score)
    assert {n.parent for n in tree.candidates[3:6]} == {best_first.id}
    best_second = max(tree.candidates[3:6], key=lambda n: n.scaled_score)
    assert {n.parent for n in tree.candidates[6:9]} == {best_second.id}
    assert {n.variant for n in tree.candidates[3:]} == {"open"}


@pytest.mark.parametrize("name", AGENTS)
def test_every_agent_searches_with_real_training(name, tmp_path):
    """No test double: real PPO trainings (tiny), isolated worker processes, a run folder."""
    from rf_gym.training import PPOConfig

    cfg = PPOConfig(num_envs=8, frames_per_batch=512, minibatch_size=256, epochs=1,
                    eval_episodes=2)
    env = rf_gym.parallel_env(task="pendulum-swingup", slots=2, budget=3,
                              frames_per_candidate=512, ppo=cfg, run_dir=tmp_path)
    obs, infos = env.reset(seed=0)
    agent = agents.make(name, seed=0)
    while env.agents:
        first = env.agents[0]
        plan = agent.plan(obs[first], infos[first], len(env.agents))
        obs, _, _, _, infos = env.step(dict(zip(env.agents, plan, strict=False)))
    env.close()
    tree = SearchTree.load(tmp_path)
    assert len(tree) == 4
    for node in tree.candidates:
        assert node.ok, node.error
        assert node.frames == 512 and node.curves["reward"]
        assert 0.0 <= node.scaled_score <= 1.0 and not math.isnan(node.score)

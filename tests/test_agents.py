"""Searchers: every agent on both front ends, determinism, and the method details by hand."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import agents
import rf_gym
from agents.evolutionary import EvolutionaryAgent, Islands
from agents.mcts import (
    EXPANSION_OPERATORS,
    backup_values,
    exploration_constant,
    select_leaf,
    trailing_children,
    uct_scores,
)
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


def test_mcts_same_decisions_one_at_a_time_or_together(fake_executor):
    one = gym_run(agents.make("mcts"), fake_executor, budget=22)
    together = parallel_run(agents.make("mcts"), fake_executor, budget=22, slots=8)
    assert signature(one) == signature(together)
    ops = [n.operator for n in one.candidates]
    assert ops[:6] == ["init"] * 6
    assert ops[6:14] == list(EXPANSION_OPERATORS)
    assert len({n.parent for n in one.candidates[6:14]}) == 1


def test_registry_and_repr():
    assert set(AGENTS) >= {"mcts", "greedy", "evolutionary", "random"}
    assert repr(agents.make("greedy", seed=2)) == "GreedyAgent(seed=2, samples_per_iteration=None)"
    with pytest.raises(KeyError, match="unknown agent 'mcst'. Did you mean 'mcts'"):
        agents.make("mcst")
    with pytest.raises(TypeError):
        agents.register("x", object)


# --------------------------------------------------------------- MCTS by hand
def hand_tree(budget=10):
    tree = SearchTree("cartpole-swingup", budget + 1)
    for i, (parent, score, verify) in enumerate(
            [(0, 0.2, 0.0), (0, 0.6, 0.5), (1, 0.4, 0.0), (2, 0.8, -0.5)], start=1):
        tree.add(Node(i, parent, "init" if parent == 0 else "mutation",
                      scaled_score=score, self_verify=verify))
    return tree


def test_mcts_backup_matches_hand_computation():
    q = backup_values(hand_tree(), budget=10)
    # node 3 (id 3, child of 1): d = 1 - 3/10 = 0.7
    d3 = 0.7
    q1 = (0.3 - 0.15 * d3) * 0.2 + 0.7 * 0.4 + 0.15 * d3 * 0.4
    d4 = 0.6
    q2 = (0.3 - 0.15 * d4) * 0.6 + 0.7 * 0.8 + 0.15 * d4 * 0.8
    assert q[1] == pytest.approx(q1) and q[2] == pytest.approx(q2)
    assert q[3] == 0.4 and q[4] == 0.8


def test_mcts_uct_matches_hand_computation():
    tree = hand_tree()
    q = backup_values(tree, 10)
    c = exploration_constant(4, 10)
    assert c == pytest.approx(0.4 - 0.3 * 0.4)
    scores = uct_scores(tree, ROOT, q, c)
    q_min, q_max = min(q.values()), max(q.values())
    soft = np.exp([0.0, 0.5]) / np.exp([0.0, 0.5]).sum()
    for kid, prior in zip((1, 2), soft, strict=True):
        explore = math.sqrt(2 * math.log(5 + 1) / 2)
        expected = (q[kid] - q_min) / (q_max - q_min) + c * explore + c * prior
        assert scores[kid] == pytest.approx(expected)
    assert select_leaf(tree, 10) == 4


def test_mcts_open_expansion_is_read_from_the_tree():
    tree = hand_tree()
    assert trailing_children(tree) == (2, 1)
    assert trailing_children(SearchTree("t", 3)) == (ROOT, 0)


def test_mcts_ablation_subset_of_operators():
    agent = agents.make("mcts", operators=("init", "mutation", "path_reasoning"))
    ops = agent.expansion_ops(hand_tree(), 4, 5)
    assert set(ops) == {"mutation", "path_reasoning"}
    with pytest.raises(ValueError, match="must be a subset"):
        agents.make("mcts", operators=("crossover",))


# ----------------------------------------------------------- REvolve by hand
def evo_tree(scores):
    tree = SearchTree("cartpole-swingup", 40)
    for i, s in enumerate(scores, start=1):
        tree.add(Node(i, ROOT, "init", scaled_score=s))
    return tree


def test_evolutionary_acceptance_and_trim():
    agent = EvolutionaryAgent(islands=2, island_size=3)
    tree = evo_tree([0.2, 0.5, 0.4, 0.1])
    isl = agent.islands(tree)
    assert isl.members == [[1, 3], [2, 4]]
    weak = Node(5, 1, "mutation", scaled_score=0.25)
    tree.add(weak)
    assert not agent.accept(tree, isl, 0, weak)  # below island 0's mean 0.3
    strong = Node(6, 1, "mutation", scaled_score=0.9)
    tree.add(strong)
    assert agent.accept(tree, isl, 0, strong)
    assert isl.members[0] == [6, 3, 1]
    best = Node(7, 1, "mutation", scaled_score=0.95)
    tree.add(best)
    agent.accept(tree, isl, 0, best)
    assert isl.members[0] == [7, 6, 3]  # trimmed from the bottom


def test_evolutionary_migration_resets_weaker_half():
    agent = EvolutionaryAgent(islands=4)
    tree = evo_tree([0.1, 0.2, 0.3, 0.4, 0.05, 0.6, 0.7, 0.8])
    isl = Islands([[1, 5], [6, 2], [7, 3], [8, 4]], {})
    agent.migrate(tree, isl, np.random.default_rng(0))
    assert isl.members[2] == [7, 3] and isl.members[3] == [8, 4]
    for weak, own_best in ((0, 1), (1, 6)):
        assert isl.members[weak][0] in (own_best, 7, 8)
        assert own_best in isl.members[weak] and len(isl.members[weak]) == 2
        assert set(isl.members[weak]) - {own_best} <= {7, 8}


def test_greedy_iterations_follow_the_best(fake_executor):
    tree = gym_run(agents.make("greedy", samples_per_iteration=3), fake_executor, budget=9)
    ops = [n.operator for n in tree.candidates]
    assert ops == ["init"] * 3 + ["mutation"] * 6
    best_first = max(tree.candidates[:3], key=lambda n: n.scaled_score)
    assert {n.parent for n in tree.candidates[3:6]} == {best_first.id}
    best_two = max((n for n in tree.candidates[:6]), key=lambda n: n.scaled_score)
    assert {n.parent for n in tree.candidates[6:9]} == {best_two.id}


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

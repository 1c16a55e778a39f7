"""The searchers against their official implementations, divergence by divergence.

Each scenario is a small tree whose official outcome was computed by hand from the official
code's formulas (RF-Agent ``rfagent_algo.py``, Eureka ``eureka.py``, REvolve
``rewards_database.py``); the numbers below are those hand computations, not values read off
rf_gym. rf_gym 0.1's outcome is asserted next to it where it differed, so each test fails on
the divergence it is about. Trees are built by hand (no training): a test double for search
logic only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import EvolutionaryAgent, GreedyAgent, MCTSAgent
from agents.evolutionary import Islands
from agents.mcts import RULES, exploration_constant, replay, select_leaf, uct_scores
from rf_gym import ROOT, Node, SearchTree, operator

OFFICIAL, V01 = RULES["rf-agent"], RULES["rf-gym-0.1"]


def tree_of(rows, capacity=81):
    """rows: (parent, operator, scaled score or None for failed, self_verify)."""
    tree = SearchTree("cartpole-swingup", capacity)
    for i, (parent, op, score, sv) in enumerate(rows, start=1):
        failed = score is None
        tree.add(Node(i, parent, op, scaled_score=0.0 if failed else score, self_verify=sv,
                      status="failed" if failed else "ok", score=math.nan if failed else score))
    return tree


def inits(*scores, sv=0.0):
    return [(0, "init", s, sv) for s in scores]


# ------------------------------------------------------------------------ MCTS
def test_m1_q_is_normalized_by_leaf_scores_anchored_at_zero():
    tree = tree_of([(0, "init", 0.9, 1.0), (0, "init", 1.0, -1.0)]
                   + [(0, "init", 0.9, -1.0)] * 4)
    c = exploration_constant(6, 80)
    assert c == pytest.approx(0.3775)
    scores = uct_scores(tree, ROOT, replay(tree, 80), c)
    assert scores[1] == pytest.approx(1.869871, abs=1e-5)
    assert scores[2] == pytest.approx(1.775191, abs=1e-5)
    assert select_leaf(tree, 80) == 1
    assert select_leaf(tree, 80, rules=V01) == 2  # rf_gym 0.1 normalized over [0.9, 1.0]


def test_m2_a_failed_root_child_is_selected_not_the_root_again():
    tree = tree_of([(0, "init", None, 0.0)] * 6)
    stats = replay(tree, 80)
    scores = uct_scores(tree, ROOT, stats, exploration_constant(6, 80))
    assert all(v == pytest.approx(0.807637, abs=1e-5) for v in scores.values())
    assert select_leaf(tree, 80) == 1
    assert select_leaf(tree, 80, rules=V01) == ROOT


def test_m3_failed_children_are_backed_up_as_zero():
    rows = inits(0.8, 0.2, 0.1, 0.1, 0.1, 0.1) + [(1, "mutation", None, 0.0)] * 8
    tree = tree_of(rows)
    assert replay(tree, 80).q[1] == pytest.approx(0.013778, abs=1e-5)
    assert select_leaf(tree, 80) == 2
    assert select_leaf(tree, 80, rules=V01) == 1  # rf_gym 0.1 re-expanded node 1


def test_m4_the_backup_mean_is_the_subtree_mean_of_own_scores():
    tree = tree_of(inits(0.2, 0.1, 0.1, 0.1, 0.1, 0.1)
                   + [(1, "mutation", 0.9, 0.0), (1, "mutation", 0.1, 0.0)])
    assert replay(tree, 80).q[1] == pytest.approx(0.805755, abs=1e-5)
    assert replay(tree, 80, V01).q[1] == pytest.approx(0.827159, abs=1e-5)


def test_m5_a_failed_leaf_competes_in_uct_at_self_verify_minus_one():
    tree = tree_of([(0, "init", 0.5, 0.0)] + [(0, "init", None, 0.7)] * 5
                   + [(1, "mutation", 0.05, 0.0)] * 8)
    stats = replay(tree, 80)
    assert stats.q[1] == pytest.approx(0.057750, abs=1e-5)
    scores = uct_scores(tree, ROOT, stats, exploration_constant(14, 80))
    assert scores[1] == pytest.approx(0.507458, abs=1e-5)
    assert scores[2] == pytest.approx(0.853743, abs=1e-5)
    assert select_leaf(tree, 80) == 2
    assert select_leaf(tree, 80, rules=V01) == 7


def test_m6_the_root_counts_finished_candidates_as_visits():
    tree = tree_of(inits(0.5, 0.5, 0.5, 0.5, 0.5, 0.5))
    assert replay(tree, 80).visits[ROOT] == 6 and replay(tree, 80, V01).visits[ROOT] == 7


def test_m7_m8_the_expansion_order_is_rf_agents_and_nothing_is_converted():
    tree = tree_of([(0, "init", 0.5, 0.0)] + [(0, "init", None, 0.0)] * 5)
    ops = MCTSAgent().expansion_ops(tree, 1, len(tree))
    assert ops == [("mutation", "mechanism"), ("mutation", "mechanism"),
                   ("mutation", "parameters"), ("mutation", "parameters"),
                   ("crossover", "open"), ("crossover", "open"), ("path_reasoning", "open"),
                   ("different_thought", "open")]


def test_m9_crossover_partners_come_from_the_elite_set_with_replacement():
    tree = tree_of(inits(0.9, 0.7, 0.5, 0.3) + [(0, "init", None, 0.0)] * 2)
    draws = [p for s in range(3000)
             for p in operator("crossover").choose_partners(tree, 1, np.random.default_rng(s))]
    freq = {i: draws.count(i) / len(draws) for i in range(1, 7)}
    # weights 1/(rank + 2) over [1, 2, 3, 4, 5, 6]: the parent and failed nodes included
    for node, p in {1: 0.313901, 2: 0.209268, 5: 0.104634, 6: 0.089686}.items():
        assert freq[node] == pytest.approx(p, abs=0.02)
    sizes = [len(operator("crossover").choose_partners(tree_of(inits(0.9, 0.7)), 1,
                                                       np.random.default_rng(s)))
             for s in range(600)]
    assert set(sizes) == {1, 2, 3}  # k is uniform in {1, 2, 3} even with one other elite


def test_m11_different_thought_picks_a_node_at_a_random_depth_down_the_greedy_path():
    rows = inits(0.1, 0.3) + [(2, "mutation", 0.9, 0.0), (2, "mutation", 0.6, 0.0),
                              (4, "mutation", 0.95, 0.0)]
    tree = tree_of(rows)
    picks = [operator("different_thought").choose_partners(tree, 1, np.random.default_rng(s))
             for s in range(3000)]
    flat = [p for pick in picks for p in pick]
    assert set(flat) == {2, 3}  # never node 5, the best of that subtree
    assert flat.count(2) / len(flat) == pytest.approx(1 / 3, abs=0.03)
    three = tree_of(inits(0.1, 0.2, 0.3))
    ks = [len(operator("different_thought").choose_partners(three, 1,
                                                            np.random.default_rng(s)))
          for s in range(3000)]
    assert ks.count(1) / len(ks) == pytest.approx(1 / 3, abs=0.03)


def test_failed_nodes_are_legal_targets_of_every_operator_but_init():
    tree = tree_of([(0, "init", None, 0.0), (0, "init", 0.4, 0.0)])
    for name in ("mutation", "crossover", "path_reasoning", "different_thought"):
        assert operator(name).is_legal(tree, 1)


# ---------------------------------------------------------------------- greedy
def plan_parents(agent, tree):
    obs = {"budget_left": np.array([tree.capacity - len(tree)])}
    return [a["node"] for a in agent.plan(obs, {"tree": tree}, 8)]


def test_g1_eureka_reflects_on_the_best_of_the_last_iteration():
    tree = tree_of(inits(0.8, 0.3) + [(1, "mutation", 0.5, 0.0), (1, "mutation", 0.4, 0.0)])
    assert plan_parents(GreedyAgent(samples_per_iteration=2), tree) == [3, 3]
    best = GreedyAgent(samples_per_iteration=2, reflect_on="best")
    assert plan_parents(best, tree) == [1, 1]


def test_g2_failed_samples_and_failed_iterations():
    mixed = tree_of(inits(0.8, 0.3) + [(1, "mutation", None, 0.0), (1, "mutation", 0.1, 0.0)])
    assert plan_parents(GreedyAgent(samples_per_iteration=2), mixed) == [4, 4]
    all_failed = tree_of(inits(0.8, 0.3) + [(1, "mutation", None, 0.0)] * 2)
    assert plan_parents(GreedyAgent(samples_per_iteration=2), all_failed) == [1, 1]
    lone = tree_of(inits(0.8) + [(1, "mutation", None, 0.0)])
    assert plan_parents(GreedyAgent(samples_per_iteration=1), lone) == [2]


def test_g3_one_open_prompt_and_one_context_per_iteration():
    tree = tree_of(inits(0.8, 0.3) + [(1, "mutation", 0.5, 0.0)])
    obs = {"budget_left": np.array([10])}
    actions = GreedyAgent(samples_per_iteration=2).plan(obs, {"tree": tree}, 8)
    assert [(a["variant"], a["context"]) for a in actions] == [(0, 3)]  # open, iteration start


# ------------------------------------------------------------------- evolution
def test_r1_the_operator_is_drawn_before_the_island():
    tree = tree_of(inits(0.5, 0.5, 0.5), capacity=4000)
    isl = Islands([[1], [2, 3], [], []], {1: 0, 2: 1, 3: 1})
    agent = EvolutionaryAgent()
    decisions = [agent.decide(tree, isl, i) for i in range(16, 3016)]
    crossovers = [d for d in decisions if d.operator == "crossover"]
    assert len(crossovers) / len(decisions) == pytest.approx(0.5, abs=0.03)
    assert all(d.island == 1 for d in crossovers)


def test_r2_r3_migration_resets_the_weakest_by_best_and_moves_a_non_best_migrant():
    scores = [0.9, 0.1, 0.1, 0.5, 0.48, 0.45, 0.44, 0.40, 0.39]
    tree = tree_of(inits(*scores))
    for seed in range(30):
        isl = Islands([[1, 2, 3], [4, 5], [6, 7], [8, 9]], {})
        EvolutionaryAgent().migrate(tree, isl, np.random.default_rng(seed))
        assert 1 in isl.members[0] and set(isl.members[0]) <= {1, 2, 3}  # not reset (by
        # mean, rf_gym 0.1 reset it): at most a donor
        for weak, best in ((2, 6), (3, 8)):
            assert isl.members[weak][0] == best and len(isl.members[weak]) == 2
            migrant = isl.members[weak][1]
            assert migrant in (3, 2, 5) and migrant not in (1, 4)  # never a donor's best
            assert all(migrant not in isl.members[d] for d in (0, 1))  # moved, not copied
    donor = tree_of(inits(0.9, 0.6, 0.3, 0.1))
    picks = []
    for seed in range(2000):
        two = Islands([[1, 2, 3], [4]], {})
        EvolutionaryAgent(islands=2).migrate(donor, two, np.random.default_rng(seed))
        picks.append(two.members[1][1])
    assert picks.count(2) / len(picks) == pytest.approx(0.574443, abs=0.03)


def test_r4_r5_r6_generations():
    agent = EvolutionaryAgent(seed=3)
    tree = tree_of(inits(*np.linspace(0.1, 0.9, 15)), capacity=100)
    homes = agent.islands(tree, 1).island_of
    assert len(set(homes.values())) > 1 and sorted(homes) == list(range(1, 16))
    obs = {"budget_left": np.array([50])}
    first = agent.plan(obs, {"tree": tree}, 8)
    assert len(first) == 8 and all(a["context"] == 16 for a in first)
    tree.add(Node(16, first[0]["node"], "mutation", scaled_score=0.99))
    later = agent.plan(obs, {"tree": tree}, 7)
    assert [a["node"] for a in later] == [a["node"] for a in first[1:]]  # same snapshot


def test_r8_a_migrant_takes_its_island_with_it():
    tree = tree_of(inits(0.9, 0.6, 0.3, 0.1))
    isl = Islands([[1, 2, 3], [4]], {1: 0, 2: 0, 3: 0, 4: 1})
    EvolutionaryAgent(islands=2).migrate(tree, isl, np.random.default_rng(0))
    migrant = isl.members[1][1]
    assert isl.island_of[migrant] == 1


def test_r9_a_generation_with_no_valid_child_adds_none_and_migrates_none():
    """REvolve ``main.py``: ``if len(policies) == 0: continue`` skips the insertion and the
    migration inside it; the generation still counts."""
    agent = EvolutionaryAgent(seed=1, migration_prob=1.0)  # a migration after every generation
    rows = inits(*np.linspace(0.1, 0.9, 15)) + [(1, "mutation", None, 0.0)] * 15
    tree = tree_of(rows, capacity=60)
    start = agent.islands(tree, 1).members
    assert agent.islands(tree, 2).members == start  # all failed: nothing moved
    rows_ok = rows[:15] + [(1, "mutation", 0.05, 0.0)] + rows[16:]
    with_one = agent.islands(tree_of(rows_ok, capacity=60), 2).members
    assert with_one != start  # one valid child: the migration runs (weak half reset)
    assert agent.generation(31) == 2 and agent.first_of(2) == 31  # the failed one counted


def test_r10_island_and_parent_softmax_numbers():
    """REvolve ``rewards_database.sample_in_context``: the island by softmax(mean fitness / T)
    over the islands with enough members, then the parents by softmax(fitness / T) among the
    island's members, without replacement. With T = 1, islands of means 0.2 and 0.8 are drawn
    with e^0.2 / (e^0.2 + e^0.8) = 0.354344 and 0.645656; in the island [0.7, 0.9], a mutation
    parent is the 0.7 member with e^0.7 / (e^0.7 + e^0.9) = 0.450166; a crossover takes
    both, in the order of a draw without replacement."""
    tree = tree_of(inits(0.1, 0.3, 0.7, 0.9), capacity=20000)
    isl = Islands([[1, 2], [3, 4], [], []], {1: 0, 2: 0, 3: 1, 4: 1})
    agent = EvolutionaryAgent(crossover_prob=0.0)
    decisions = [agent.decide(tree, isl, i) for i in range(16, 16016)]
    share = np.mean([d.island == 0 for d in decisions])
    assert share == pytest.approx(0.354344, abs=0.015)
    in_one = [d.parents[0] for d in decisions if d.island == 1]
    assert np.mean([p == 3 for p in in_one]) == pytest.approx(0.450166, abs=0.02)
    pairs = [EvolutionaryAgent(crossover_prob=1.0).decide(tree, isl, i) for i in range(16, 4016)]
    assert all(sorted(d.parents) in ([1, 2], [3, 4]) for d in pairs)
    first_is_4 = np.mean([d.parents[0] == 4 for d in pairs if d.island == 1])
    assert first_is_4 == pytest.approx(1 - 0.450166, abs=0.03)


def test_r11_the_softmaxes_read_fitness_on_its_own_scale():
    """REvolve ``rewards_database.normalized`` takes exp(fitness / T) of the fitness as
    measured (a velocity in m/s), never rescaled. Islands of raw means 1.2 and 2.2 are drawn
    with e^1.2 / (e^1.2 + e^2.2) = 1 / (1 + e) = 0.268941 and 0.731059; read in [0, 1] (a
    task range of 0 to 10, means 0.12 and 0.22) they would be near even, 0.475021."""
    tree = SearchTree("cartpole-swingup", 20000)
    for i, raw in enumerate((1.0, 1.4, 2.0, 2.4), start=1):
        tree.add(Node(i, 0, "init", score=raw, scaled_score=raw / 10))
    isl = Islands([[1, 2], [3, 4], [], []], {1: 0, 2: 0, 3: 1, 4: 1})
    decisions = [EvolutionaryAgent(crossover_prob=0.0).decide(tree, isl, i)
                 for i in range(16, 16016)]
    assert np.mean([d.island == 0 for d in decisions]) == pytest.approx(0.268941, abs=0.015)
    assert isl.mean(tree, 0) == pytest.approx(1.2)


def test_r12_a_crossover_on_scores_far_apart_still_draws_two_parents():
    """On a task scored 0 to 1000, softmax(fitness) at T = 1 underflows to zero for all but
    the best member: numpy's draw of two without replacement would raise (as REvolve's
    ``np.random.choice`` would); the best comes first and the second is drawn uniformly."""
    tree = SearchTree("cartpole-swingup", 200)
    for i, raw in enumerate((900.0, 100.0, 50.0), start=1):
        tree.add(Node(i, 0, "init", score=raw, scaled_score=raw / 1000))
    isl = Islands([[1, 2, 3], [], [], []], {1: 0, 2: 0, 3: 0})
    pairs = [EvolutionaryAgent(crossover_prob=1.0).decide(tree, isl, i).parents
             for i in range(16, 216)]
    assert all(p[0] == 1 and p[1] in (2, 3) for p in pairs)
    assert {p[1] for p in pairs} == {2, 3}

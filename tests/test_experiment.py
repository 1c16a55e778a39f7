"""Runs: the run folder, resuming a killed run, comparisons and normalized scores."""

from __future__ import annotations

import json

import pytest
from doubles import noisy_train

import agents
from rf_gym import InlineExecutor
from rf_gym.lab.compare import CompareConfig, compare, run_score
from rf_gym.lab.references import References, human_normalized, random_normalized
from rf_gym.lab.runs import RunConfig, load_config, reevaluate_run, run_search
from rf_gym.search.tree import SearchTree


class Killed(Exception):
    pass


class DiesAfter(agents.Agent):
    """Wraps an agent and 'kills the process' after a number of plans."""

    def __init__(self, inner, plans):
        super().__init__(0)
        self.inner, self.left = inner, plans

    def plan(self, obs, info, slots):
        if self.left == 0:
            raise Killed
        self.left -= 1
        return self.inner.plan(obs, info, slots)


@pytest.mark.parametrize("name", agents.list_agents())
def test_resumed_run_equals_an_uninterrupted_one(name, tmp_path, fake_executor):
    kw = dict(task="cartpole-swingup", agent=name, budget=14, seed=2, slots=3)
    full = RunConfig.of(**kw, run_dir=tmp_path / "full")
    run_search(full, agents.make(name, seed=2), progress=False,
               executor=fake_executor)
    broken = RunConfig.of(**kw, run_dir=tmp_path / "broken")
    with pytest.raises(Killed):
        run_search(broken, DiesAfter(agents.make(name, seed=2), 2), progress=False,
                   executor=fake_executor)
    partial = SearchTree.load(broken.folder())
    assert 1 < len(partial) < 15
    resumed_cfg = load_config(broken.folder())
    assert resumed_cfg == broken
    run_search(resumed_cfg, agents.make(name, seed=2), resume=True, progress=False,
               executor=fake_executor)
    resumed, reference = SearchTree.load(broken.folder()), SearchTree.load(full.folder())
    assert [n.code for n in resumed.nodes[:len(partial)]] == [n.code for n in partial.nodes]
    assert [(n.operator, n.parent, n.code) for n in resumed.nodes] == [
        (n.operator, n.parent, n.code) for n in reference.nodes]


def test_resume_refuses_other_settings(tmp_path, fake_executor):
    cfg = RunConfig.of(budget=3, run_dir=tmp_path / "r")
    run_search(cfg, agents.make("random"), progress=False, executor=fake_executor)
    other = RunConfig.of(budget=5, run_dir=tmp_path / "r")
    with pytest.raises(ValueError, match="it was run with budget=3, this run asks for budget=5"):
        run_search(other, agents.make("random"), resume=True, progress=False,
                   executor=fake_executor)


def test_compare_writes_tables_statistics_and_plots(tmp_path):
    """Two agents, two tasks, three seeds, every run's best re-evaluated on two seeds: with
    a seed-dependent training double (search logic only) and real random-policy scores."""
    executor = InlineExecutor(train_fn=noisy_train)
    cfg = CompareConfig.of(tasks=("cartpole-swingup", "pendulum-swingup"),
                           agents=("mcts", "random"), budget=6, seeds=(0, 1, 2),
                           reeval_seeds=2, run_dir=tmp_path)
    result = compare(cfg, progress=False, executor=executor)
    assert len(result["runs"]) == 12
    for run in result["runs"]:
        assert run["reevaluation"]["seeds"] == [0, 1]
        assert run_score(run) == pytest.approx(run["reevaluation"]["mean"])
    rows = {(r["task"], r["arm"]): r for r in result["per_task"]}
    assert rows[("pendulum-swingup", "mcts")]["human-normalized"] == "n/a (sparse = native)"
    assert rows[("cartpole-swingup", "mcts")]["human-normalized"] != "n/a (sparse = native)"
    assert set(result["aggregate"]) == {"mcts", "random"}
    point, lo, hi = result["aggregate"]["mcts"]["IQM"]
    assert lo <= point <= hi
    assert set(result["improvement"]) == {"mcts > random", "random > mcts"}
    assert result["normalized"]["mcts"] and len(result["normalized"]["mcts"]) == 3
    for name in ("per_task.md", "per_task.csv", "aggregate.md", "improvement.csv",
                 "curves.png", "intervals.png", "profiles.png", "results.json"):
        assert (tmp_path / name).stat().st_size > 60, name
    refs = result["references"]["cartpole-swingup"]
    assert len(refs["random"]) == 2 and refs["native_mean"] is not None


def test_normalized_scores():
    refs = References("t", 100, [0, 1], native=[110.0], sparse=[10.0], random=[0.0])
    assert human_normalized(60.0, refs) == pytest.approx(0.5)
    assert random_normalized(55.0, refs) == pytest.approx(0.5)
    same = References("t", 100, [0], native=[5.0], sparse=[5.0], random=[1.0],
                      sparse_is_native=True)
    assert human_normalized(5.0, same) is None and random_normalized(3.0, same) == 0.5
    novel = References("t", 100, [0], native=None, sparse=[0.4], random=[0.0])
    assert human_normalized(0.3, novel) is None
    assert random_normalized(0.2, novel) == pytest.approx(0.5)


def test_reevaluation_corrects_the_search_s_luck(tmp_path):
    cfg = RunConfig.of(task="cartpole-swingup", agent="random", budget=8, reeval_seeds=4,
                       run_dir=tmp_path / "r")
    summary = run_search(cfg, progress=False, executor=InlineExecutor(train_fn=noisy_train))
    reeval = summary["reevaluation"]
    assert reeval["node"] == summary["best"]["id"] and reeval["seeds"] == [0, 1, 2, 3]
    assert reeval["mean"] != pytest.approx(summary["best"]["score"])  # a new draw per seed
    stored = json.loads((tmp_path / "r" / "reeval.json").read_text())
    assert stored[f"{reeval['node']}|4"]["best"] is True
    again = reevaluate_run(tmp_path / "r", InlineExecutor(train_fn=noisy_train), node=1,
                           seeds=2)
    assert again.node == 1 and len(again.scores) == 2
    with pytest.raises(ValueError, match="node 99 is not a candidate"):
        reevaluate_run(tmp_path / "r", InlineExecutor(train_fn=noisy_train), node=99)


def test_ablation_switches_reach_the_env_and_agent(tmp_path, fake_executor):
    cfg = RunConfig.of(agent="mcts", budget=8, self_verify=False, thought_align=False,
                       feedback={"tips": False}, operators=("init", "mutation"),
                       run_dir=tmp_path / "a")
    agent = agents.make("mcts", **cfg.agent_kwargs())
    run_search(cfg, agent, progress=False, executor=fake_executor)
    tree = SearchTree.load(cfg.folder())
    assert {n.operator for n in tree.candidates} == {"init", "mutation"}
    assert all(n.self_verify == 0.0 for n in tree.candidates)
    assert all("Analysis tips" not in n.feedback for n in tree.candidates)
    assert load_config(cfg.folder()) == cfg

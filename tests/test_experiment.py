"""Runs: the run folder, resuming a killed run, comparisons and normalized scores."""

from __future__ import annotations

import json
import math

import pytest

import agents
from rf_gym.lab.compare import CompareConfig, compare, format_table, plot_curves
from rf_gym.lab.normalize import human_normalized
from rf_gym.lab.runs import RunConfig, load_config, run_search
from rf_gym.tree import SearchTree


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
    full = RunConfig(**kw, run_dir=tmp_path / "full")
    run_search(full, agents.make(name, seed=2), progress=False,
               executor=fake_executor)
    broken = RunConfig(**kw, run_dir=tmp_path / "broken")
    with pytest.raises(Killed):
        run_search(broken, DiesAfter(agents.make(name, seed=2), 2), progress=False,
                   executor=fake_executor)
    partial = SearchTree.load(broken.folder())
    assert 1 < len(partial) < 15
    resumed_cfg = load_config(broken.folder())
    assert resumed_cfg == broken
    run_search(resumed_cfg.replace(resume=True), agents.make(name, seed=2), progress=False,
               executor=fake_executor)
    resumed, reference = SearchTree.load(broken.folder()), SearchTree.load(full.folder())
    assert [n.code for n in resumed.nodes[:len(partial)]] == [n.code for n in partial.nodes]
    assert [(n.operator, n.parent, n.code) for n in resumed.nodes] == [
        (n.operator, n.parent, n.code) for n in reference.nodes]


def test_resume_refuses_other_settings(tmp_path, fake_executor):
    cfg = RunConfig(budget=3, run_dir=tmp_path / "r")
    run_search(cfg, agents.make("random"), progress=False, executor=fake_executor)
    other = RunConfig(budget=5, run_dir=tmp_path / "r", resume=True)
    with pytest.raises(ValueError, match="it was run with budget=3, this run asks for budget=5"):
        run_search(other, agents.make("random"), progress=False,
                   executor=fake_executor)


def test_compare_table_and_plot(tmp_path, fake_executor):
    cfg = CompareConfig(agents=("mcts", "random"), budget=6, seeds=(0, 1), normalize=False,
                        run_dir=tmp_path)
    result = compare(cfg, progress=False, executor=fake_executor)
    rows = {r["agent"]: r for r in result["table"]}
    assert set(rows) == {"mcts", "random"} and rows["mcts"]["runs"] == 2
    for name, summaries in result["runs"].items():
        finals = [s["best_scaled_score_curve"][-1] for s in summaries]
        assert rows[name]["best_scaled_mean"] == pytest.approx(sum(finals) / 2)
    assert "mcts" in format_table(result["table"])
    png = plot_curves([result], tmp_path / "curves.png")
    assert png.stat().st_size > 1000
    saved = json.loads((tmp_path / "cartpole-swingup-results.json").read_text())
    assert saved["table"] == result["table"]


def test_human_normalized_score():
    assert human_normalized(60.0, {"human": 110.0, "sparse": 10.0}) == pytest.approx(0.5)
    assert human_normalized(0.7, {"human": None, "sparse": 0.2}) == pytest.approx(0.5)
    assert math.isnan(human_normalized(1.0, {"human": 5.0, "sparse": 5.0}))


def test_ablation_switches_reach_the_env_and_agent(tmp_path, fake_executor):
    cfg = RunConfig(agent="mcts", budget=8, self_verify=False, thought_align=False,
                    feedback={"tips": False}, operators=("init", "mutation"),
                    run_dir=tmp_path / "a")
    agent = agents.make("mcts", **cfg.agent_kwargs())
    run_search(cfg, agent, progress=False, executor=fake_executor)
    tree = SearchTree.load(cfg.folder())
    assert {n.operator for n in tree.candidates} == {"init", "mutation"}
    assert all(n.self_verify == 0.0 for n in tree.candidates)
    assert all("Analysis tips" not in n.feedback for n in tree.candidates)
    assert load_config(cfg.folder()) == cfg

"""The calibration searchers (``agents/calibration.py``): best-first refines the best trained
candidate, worst-first the worst, init-only only draws inits; through ``rf-gym compare`` with
real trainings, and over a longer search with the training double (search logic only)."""

from __future__ import annotations

import functools
import json

import gymnasium as gym

import agents
import rf_gym
from agents.calibration import FIRST_INITS, REFINEMENTS, refinement_at, worst_of
from rf_gym import SearchTree, best_of
from rf_gym.lab import stats
from rf_gym.lab.cli import main

CALIBRATION = ("best-first", "worst-first", "init-only")


def check_defining_rule(name: str, tree: SearchTree) -> None:
    """Every node of ``tree`` is what searcher ``name`` should have made at its step."""
    nodes = tree.candidates
    if name == "init-only":
        assert {n.operator for n in nodes} == {"init"}
        return
    assert [n.operator for n in nodes[:FIRST_INITS]] == ["init"] * FIRST_INITS
    pick = best_of if name == "best-first" else worst_of
    for n in nodes[FIRST_INITS:]:
        target = pick(nodes[:n.id - 1])  # the trained candidates before this step
        assert (n.parent, n.operator) == (target.id, refinement_at(n.id - 1)), (name, n.id)


def test_calibration_searchers_through_compare(tmp_path, monkeypatch):
    """A real comparison of the three (budget 4, 1,024 frames a training, one fresh seed)."""
    for name in ("aggregates", "improvement"):  # bootstrap resamples: fewer, for speed
        monkeypatch.setattr(stats, name, functools.partial(getattr(stats, name), reps=50))
    out = tmp_path / "cmp"
    argv = ["compare", "--task", "cartpole-swingup", "--agents", *CALIBRATION, "--budget", "4",
            "--slots", "1", "--seeds", "0", "--frames-per-candidate", "1024", "--reeval-seeds", "1",
            "--executor", "inline", "--workers", "1",
            "--run-dir", str(out), "--no-progress"]
    assert main(argv) == 0
    trees = {name: SearchTree.load(out / "cartpole-swingup" / f"{name}-s0")
             for name in CALIBRATION}
    for name, tree in trees.items():
        assert len(tree) == 5 and not any(n.status == "failed" for n in tree.candidates)
        check_defining_rule(name, tree)
    first = [n.code for n in trees["init-only"].candidates[:FIRST_INITS]]
    assert all([n.code for n in t.candidates[:FIRST_INITS]] == first for t in trees.values())
    assert trees["best-first"].nodes[3].parent != trees["worst-first"].nodes[3].parent
    arms = {row["arm"] for row in json.loads((out / "results.json").read_text())["per_task"]}
    assert arms == set(CALIBRATION)


def test_climbers_rotate_the_operators_on_their_target(fake_executor):
    """Over 14 candidates (the training double: search logic only) each climber's refinements
    take every operator in turn, three times, each on the best (worst) node at its step."""
    for name in CALIBRATION:
        env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=14,
                       executor=fake_executor)
        agent = agents.make(name, seed=1)
        obs, info = env.reset(seed=1)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(agent.act(obs, info))
            assert "illegal_action" not in info, info["illegal_action"]
            done = term or trunc
        tree = env.unwrapped.tree
        check_defining_rule(name, tree)
        ops = [n.operator for n in tree.candidates[FIRST_INITS:]]
        if name != "init-only":
            assert ops == list(REFINEMENTS) * 3
            assert len({n.parent for n in tree.candidates[FIRST_INITS:]}) > 1  # it climbs


def test_a_climber_with_nothing_trained_draws_an_init():
    tree = SearchTree("cartpole-swingup", 8)
    for i in (1, 2):
        tree.add(rf_gym.Node(i, 0, "init", status="failed", depth=1))
    obs = {"budget_left": [5]}
    for name in ("best-first", "worst-first"):
        action = agents.make(name).plan(obs, {"tree": tree}, 1)[0]
        assert action["operator"] == rf_gym.operator("init").index and action["node"] == 0

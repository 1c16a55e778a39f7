"""``benchmarks/landscape.py``: its statistics on constructed trees (what each figure
measures), and its ``--quick`` run end to end (slow)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import landscape  # noqa: E402

OPS = landscape.REFINEMENTS
TASK_KEYS = {"heritability", "gain_over_init", "p_improvement", "native_mean",
             "best_first_reeval_mean", "init_only_reeval_mean", "frames"}


@pytest.fixture(autouse=True)
def _fewer_resamples(monkeypatch):
    monkeypatch.setattr(landscape, "REPS", 100)  # bootstrap resamples: fewer, for speed


def node(i, parent, op, score, ok=True):
    return {"id": i, "parent": parent, "operator": op, "ok": ok,
            "score": score if ok else None, "seed_scores": []}


def climb(parents: list[float], gain: float, seed: int = 0) -> list[dict]:
    """A tree of inits scoring ``parents``, each with one child per operator scoring its
    parent's score plus ``gain`` (plus a little per operator)."""
    nodes = [node(i + 1, 0, "init", s + seed) for i, s in enumerate(parents)]
    for p in list(nodes):
        for j, op in enumerate(OPS):
            nodes.append(node(len(nodes) + 1, p["id"], op, p["score"] + gain + 0.1 * j))
    return nodes


def test_heritability_follows_the_parent_and_ignores_inits():
    rho, families = landscape.heritability([climb([10, 50, 30, 70], 5.0)], floor=0.0)
    assert rho == {op: pytest.approx(1.0) for op in (*OPS, "all")}
    assert families == {op: 4 for op in (*OPS, "all")}
    shuffled = climb([10, 50, 30, 70], 5.0)
    for n in shuffled[4:]:  # children that ignore their parents
        n["score"] = float([9, 1, 5, 3][n["parent"] - 1])
    assert landscape.heritability([shuffled], 0.0)[0]["mutation"] < 0.5


def test_heritability_within_seeds_removes_what_a_seed_shares():
    """Two seeds whose every score is shifted by the seed's own offset: pooled, the offset
    alone makes parents and children agree; taken relative to each seed's init-only mean,
    children that ignore their parent show no heritability."""
    trees = []
    for offset in (0.0, 100.0):
        tree = [node(i + 1, 0, "init", offset + s) for i, s in enumerate([1.0, 3.0, 2.0])]
        for p, kid in zip(list(tree), [3.0, 1.0, 2.0], strict=True):
            tree.append(node(len(tree) + 1, p["id"], "mutation", offset + kid))
        trees.append(tree)
    pooled = landscape.heritability(trees, 0.0)[0]["mutation"]
    within = landscape.heritability(trees, 0.0, [0.0, 100.0])[0]["mutation"]
    assert pooled > 0.5 and within < 0


def test_gain_over_init_pairs_each_child_with_the_fresh_init_at_its_step():
    climber = [node(1, 0, "init", 10.0), node(2, 0, "init", 20.0),
               node(3, 2, "mutation", 30.0), node(4, 2, "crossover", 5.0, ok=False)]
    inits = [node(i, 0, "init", s) for i, s in [(1, 10.0), (2, 20.0), (3, 12.0), (4, 7.0)]]
    gains = landscape.gains([climber], [inits], floor=0.0)
    assert gains["mutation"] == [18.0] and gains["crossover"] == [-7.0]  # failed: the floor
    assert gains["path_reasoning"] == []
    ci = landscape.interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert ci["mean"] == pytest.approx(3.0) and ci["lo"] < 3.0 < ci["hi"] and ci["n"] == 5
    assert landscape.interval([2.0]) == {"mean": 2.0, "lo": None, "hi": None, "n": 1}


def cells(better: float) -> dict:
    """Finished cells of one task, 4 seeds: best-first's runs ``better`` above the rest."""
    out = {}
    for seed in range(4):
        for arm in landscape.ARMS:
            up = better if arm in ("best_first",) else 0.0
            out[(arm, seed)] = {"frames": 1000, "reeval_mean": 100.0 + seed + up,
                                "search_best": 120.0 + up, "nodes": climb([30, 40, 25], 8.0)
                                if arm != "init_only" else climb([30, 40, 25], 0.0)[:3]
                                + [node(i, 0, "init", 20.0) for i in range(4, 16)]}
    return out


def test_a_task_summary_carries_every_figure_and_the_goals_read_them():
    native = {"mean": 90.0, "scores": [90.0]}
    good = landscape.task_summary("cartpole-swingup", cells(50.0), native, [0, 1, 2, 3])
    assert TASK_KEYS <= set(good)
    assert set(good["p_improvement"]) == {"best_first>worst_first", "best_first>init_only",
                                          "feedback>no_feedback"}
    assert good["p_improvement"]["best_first>init_only"]["p"] == pytest.approx(1.0)
    assert good["heritability"]["all"] == pytest.approx(1.0)
    assert good["gain_over_init"]["mutation"]["lo"] > 0
    tasks = {"cartpole-swingup": good, "cheetah-run": good}
    agg = landscape.aggregate_over_tasks(tasks)
    assert agg["tasks"] == 2 and agg["p_improvement"]["best_first>worst_first"]["p"] == 1.0
    assert all(g["met"] for g in landscape.goals(tasks, agg).values())
    flat = landscape.task_summary("cartpole-swingup", cells(0.0), native, [0, 1, 2, 3])
    goals = landscape.goals({"a": flat, "b": flat}, landscape.aggregate_over_tasks(
        {"a": flat, "b": flat}))
    assert not goals["best_first_over_worst_first"]["met"]
    assert not goals["refinement_pays_on_2_tasks"]["met"]
    partial = landscape.task_summary("cartpole-swingup", {}, None, [0])
    assert partial["seeds_complete"] == [] and "heritability" not in partial


@pytest.mark.slow
def test_the_quick_landscape_runs_end_to_end(tmp_path):
    done = subprocess.run([sys.executable, str(BENCHMARKS / "landscape.py"), "--quick",
                           "--work", str(tmp_path / "landscape")], capture_output=True,
                          text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["quick"] and result["cells_done"] == result["cells_total"]
    for row in result["tasks"].values():
        assert TASK_KEYS <= set(row) and row["seeds_complete"] == [0, 1]
    assert {"best_first_over_worst_first", "refinement_pays_on_2_tasks"} <= set(result["goals"])
    again = subprocess.run([sys.executable, str(BENCHMARKS / "landscape.py"), "--quick",
                            "--work", str(tmp_path / "landscape")], capture_output=True,
                           text=True, timeout=300)  # everything is done: nothing reruns
    assert json.loads(again.stdout.strip().splitlines()[-1])["tasks"] == result["tasks"]

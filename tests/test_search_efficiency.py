"""``benchmarks/search_efficiency.py``: the comparison table is ``rf-gym compare``'s design
(one re-evaluation length and score per task for every searcher), and a cell of another
design is refused rather than mixed into the statistics; its ``--quick`` run end to end
(slow)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

import envs

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import search_efficiency as se  # noqa: E402


def table_args(**changes) -> argparse.Namespace:
    values = {"agents": list(se.AGENTS), "seeds": [0, 1], "budget": 48, "frames": se.FRAMES,
              "reeval_seeds": 5, "workers": 1, **changes}
    return argparse.Namespace(**values)


def test_the_table_has_the_calibration_rows_and_the_shaping_task():
    assert {"best-first", "worst-first", "init-only"} <= set(se.AGENTS)
    assert "pendulum-swingup" in se.TASKS  # the landscape's shaping task
    for pair in se.CALIBRATION:
        first, second = pair.split(" > ")
        assert first in se.AGENTS and second in se.AGENTS


@pytest.mark.parametrize("task", se.TASKS)
def test_every_searcher_is_re_evaluated_at_one_length_and_score(task):
    """The paper profiles re-evaluate at the task's default frames, the controlled ones at
    the search's: the table trains every searcher's best at the longer, scored one way."""
    args = table_args()
    plan = se.design(args, task)
    assert plan["reeval_frames"] == envs.make_task(task).frames(None) > args.frames
    assert plan["reeval_score"] == "final"  # peak (mcts, greedy), window (evolutionary), final
    cfg = se.compare_config(args, task)
    for agent in args.agents:
        run = cfg.run_config(task, se.arm(cfg, agent), 0, plan["reeval_frames"],
                             plan["reeval_score"])
        assert (run.reeval_frames, run.reeval_score) == (plan["reeval_frames"], "final")
        assert run.search_config().score_kind == plan["search_score"] == "final"  # not peak
        assert run.search.frames_per_candidate == args.frames


def test_controlled_searchers_alone_are_re_evaluated_at_the_search_length():
    args = table_args(agents=["random", "init-only"])
    plan = se.design(args, "pendulum-swingup")
    assert plan["reeval_frames"] == args.frames and plan["reeval_score"] == "final"


def test_a_cell_keeps_its_design_beside_what_it_measured():
    """The design's keys are none of the measured ones (a design key named ``score`` would
    hide the re-evaluated score)."""
    plan = se.design(table_args(), "pendulum-swingup")
    assert not set(plan) & {"task", "agent", "seed", "profile", "score", "reeval_scores",
                            "search_best", "best_scaled_score_curve", "candidates", "failed",
                            "tokens", "wall_s"}


def test_a_cell_of_another_design_is_refused(tmp_path):
    args = table_args(agents=["random", "init-only"], seeds=[0], tasks=["pendulum-swingup"])
    plan = se.design(args, "pendulum-swingup")
    path = se.cell_path(tmp_path, "pendulum-swingup", "random", 0)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({**plan, "frames": 40_000, "task": "pendulum-swingup"}))
    with pytest.raises(SystemExit, match="frames=40000, here 100000"):
        se.summarize(tmp_path, args, {})
    refs = tmp_path / "references-pendulum-swingup.json"
    refs.write_text(json.dumps({"task": "pendulum-swingup", "frames": 40_000}))
    with pytest.raises(SystemExit, match="another design"):
        se.references(tmp_path, "pendulum-swingup", args, executor=None)


@pytest.mark.slow
def test_the_quick_table_runs_end_to_end_two_cells_at_a_time(tmp_path):
    """``--quick`` (2 searchers, 2 seeds) in two processes: every cell is done, re-evaluated
    at the task's default frames with one score, and a second call reruns nothing."""
    command = [sys.executable, str(BENCHMARKS / "search_efficiency.py"), "--quick",
               "--work", str(tmp_path / "table")]
    done = subprocess.run(command, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["cells_done"] == result["cells_total"] == 4
    assert result["seeds_complete"] == [0, 1] and set(result["ranking"]) == {"mcts", "greedy"}
    assert result["reeval_frames"] == {"pendulum-swingup": 200_000}
    assert result["sittings"][-1]["processes"] == 2
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert json.loads(again.stdout.strip().splitlines()[-1])["per_task"] == result["per_task"]

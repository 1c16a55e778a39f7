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

import numpy as np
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


def test_the_power_statement_is_on_the_random_normalized_scale(tmp_path):
    """Constructed cells (made-up search results, for the statistics alone): pendulum-swingup
    scores fill a twentieth of its 0-1000 range, so its difference and spread are read
    relative to the native reward's gain over a random policy, as the aggregates are."""
    from rf_gym.lab.references import References

    args = table_args(agents=["random", "init-only"], seeds=[0, 1, 2],
                      tasks=["pendulum-swingup"])
    plan = se.design(args, "pendulum-swingup")
    scores = {"random": [40.0, 50.0, 60.0], "init-only": [30.0, 30.0, 45.0]}
    for agent, values in scores.items():
        for seed, score in enumerate(values):
            path = se.cell_path(tmp_path, "pendulum-swingup", agent, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({**plan, "task": "pendulum-swingup", "agent": agent,
                                        "seed": seed, "profile": "controlled", "score": score,
                                        "search_best": score, "best_scaled_score_curve": [0.05],
                                        "tokens": 0, "failed": 0, "wall_s": 1.0}))
    refs = {"pendulum-swingup": References("pendulum-swingup", 200_000, [0, 1], [30.0, 40.0],
                                           [0.0, 0.0], [0.0, 10.0])}
    out = se.summarize(tmp_path, args, refs)
    gap = 35.0 - 5.0  # native mean over random mean
    spread = [np.std(np.array(v) / gap, ddof=1) for v in scores.values()]
    power = out["seeds_for_difference"]["pendulum-swingup"]
    assert power["difference"] == se.DIFFERENCE
    assert power["pooled_std_normalized"] == pytest.approx(np.sqrt(np.mean(np.square(spread))))
    want = 2 * (se.Z_ALPHA + se.Z_POWER) ** 2 * power["pooled_std_normalized"] ** 2 / 0.1 ** 2
    assert power["seeds_per_searcher"] == int(np.ceil(want)) > 10
    assert out["ranking"] == ["random", "init-only"]
    assert out["calibration"] == {}  # the calibration pairs need best-first
    assert out["per_task"][0]["normalized_mean"] == pytest.approx((50.0 - 5.0) / gap)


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

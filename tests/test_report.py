"""The HTML report, checked in a real headless Chromium (Debian's package), and the live view.

``.ci/run`` installs Chromium when it is missing and sets ``RF_GYM_REQUIRE_CHROMIUM=1``, so
there these tests cannot be skipped; elsewhere they are skipped without it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import numpy as np
import pytest
from doubles import fake_train

import agents
from rf_gym import InlineExecutor, ProcessExecutor, TrainJob
from rf_gym.lab.compare import CompareConfig, compare
from rf_gym.lab.live import LiveView
from rf_gym.lab.report import ReportError, write_report
from rf_gym.lab.runs import RunConfig, run_search
from rf_gym.search.tree import SearchTree
from rf_gym.training import PPOConfig, TrainingPlan

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None and os.environ.get("RF_GYM_REQUIRE_CHROMIUM") != "1",
    reason="Chromium is not installed (.ci/run installs it)")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--virtual-time-budget=4000"]


def chromium(tmp_path, *args: str) -> str:
    assert CHROMIUM, "RF_GYM_REQUIRE_CHROMIUM=1 but no chromium on PATH"
    out = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


@pytest.fixture
def run_folder(tmp_path):
    cfg = RunConfig.of(task="cartpole-swingup", agent="mcts", budget=14, reeval_seeds=0,
                       run_dir=tmp_path / "run")
    run_search(cfg, agents.make("mcts"), progress=False,
               executor=InlineExecutor(train_fn=fake_train))
    return cfg.folder()


@needs_chromium
def test_the_page_renders_every_node_and_shows_a_diff(run_folder, tmp_path):
    page = write_report(run_folder)
    tree = SearchTree.load(run_folder)
    crossover = next(n for n in tree.candidates if n.operator == "crossover")
    dom = chromium(tmp_path, "--dump-dom", f"{page.as_uri()}#node={crossover.id}")
    ids = {int(i) for i in re.findall(r'<circle class="node[^"]*" data-id="(\d+)"', dom)}
    assert ids == {n.id for n in tree.candidates}
    assert f"Node {crossover.id}: crossover" in dom
    assert '<span class="add">+' in dom and f"--- node {crossover.parent}" in dom
    other = next(p for p in crossover.partners if p != crossover.parent)
    assert f"Diff against partner #{other}" in dom
    assert "task score" in dom  # the feedback, in the panel


@needs_chromium
def test_a_k_seed_node_shows_a_dot_per_seed_with_its_mean_and_standard_error(tmp_path):
    from doubles import noisy_train

    cfg = RunConfig.of(task="cartpole-swingup", agent="mcts", budget=3, reeval_seeds=0,
                       seeds_per_candidate=3, run_dir=tmp_path / "run")
    run_search(cfg, agents.make("mcts"), progress=False,
               executor=InlineExecutor(train_fn=noisy_train))
    page = write_report(cfg.folder())
    node = SearchTree.load(cfg.folder())[1]
    dom = chromium(tmp_path, "--dump-dom", f"{page.as_uri()}#node=1")
    assert len(re.findall(r'<circle class="seed" cx="\d', dom)) == 3  # drawn, not the script
    assert f"mean {round(node.score, 3)} ± {node.score_se:.2f} (standard error)" in dom
    for score in node.seed_scores:
        assert f"{score:.1f}" in dom


@needs_chromium
def test_a_screenshot_of_the_page_is_not_blank(run_folder, tmp_path):
    from PIL import Image

    page = write_report(run_folder)
    shot = tmp_path / "shot.png"
    chromium(tmp_path, f"--screenshot={shot}", "--window-size=1280,900", f"{page.as_uri()}#node=7")
    pixels = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert pixels.shape == (900, 1280)
    assert pixels.std() > 20 and len(np.unique(pixels)) > 50


@needs_chromium
def test_a_comparison_page_links_every_run(tmp_path):
    cfg = CompareConfig.of(agents=("greedy", "random"), budget=4, seeds=(0, 1), reeval_seeds=0,
                           references=False, run_dir=tmp_path / "cmp")
    compare(cfg, progress=False, executor=InlineExecutor(train_fn=fake_train))
    page = write_report(cfg.folder())
    text = page.read_text()
    links = re.findall(r'href="([^"]+report\.html)"', text)
    assert len(links) == 4 and all((cfg.folder() / link).is_file() for link in links)
    dom = chromium(tmp_path, "--dump-dom", page.as_uri())
    assert "re-evaluated score" in dom and "curves" in dom


def test_bad_folders_get_a_message_and_a_killed_run_a_partial_report(run_folder, tmp_path,
                                                                      capsys):
    with pytest.raises(ReportError, match="neither a run folder"):
        write_report(tmp_path)
    (run_folder / "summary.json").unlink()  # as if killed before it finished
    text = write_report(run_folder).read_text()
    assert "This run is incomplete: 14 of 14 candidates finished" in text
    from rf_gym.lab.cli import main

    assert main(["report", "--run", str(tmp_path / "nothing")]) == 2
    assert "neither a run folder" in capsys.readouterr().err


def test_workers_report_progress_to_the_live_view():
    seen = []
    with ProcessExecutor(workers=1) as executor:
        executor.progress = lambda job, frames, score: seen.append((job, frames))
        cfg = PPOConfig(num_envs=4, frames_per_batch=256, epochs=1, eval_episodes=1)
        (result,) = executor.run([TrainJob("pendulum-swingup", None, TrainingPlan(1024, ppo=cfg),
                                           reward_source="native", job_id=7)])
    assert result.ok and [f for _, f in seen] == [256, 512, 768, 1024]
    assert {j for j, _ in seen} == {7}
    view = LiveView("test", 4, 1024, enabled=False)
    view.planned({1: ("#1", "mutation"), 2: ("#2", "crossover")})
    view.on_progress(2, 512, 10.0)
    assert view.running[2] == {"cells": ("#2", "crossover"), "frames": 512, "score": 10.0,
                               "result": None}


def test_the_report_and_the_comparison_name_each_runs_profile(run_folder, tmp_path):
    text = write_report(run_folder).read_text()
    assert "profile: rf-agent; 9 attempts a candidate (feedback: fix, trainings retried)" \
        in text and "score: peak" in text  # the rf-agent profile scores a curve's peak
    cfg = CompareConfig.of(agents=("greedy", "random"), budget=4, seeds=(0,), reeval_seeds=0,
                           references=False, run_dir=tmp_path / "cmp")
    result = compare(cfg, progress=False, executor=InlineExecutor(train_fn=fake_train))
    assert {r["arm"]: r["profile"] for r in result["per_task"]} == {"greedy": "eureka",
                                                                   "random": "controlled"}
    assert "| profile |" in (cfg.folder() / "per_task.md").read_text()


def test_a_parent_drawn_as_a_partner_is_listed_and_diffed_once():
    """RF-Agent draws crossover partners from the elites with replacement, the parent
    included: the panel names the parent once and diffs against it once."""
    from rf_gym.lab.report import _node_record
    from rf_gym.search.tree import Node

    tree = SearchTree("cartpole-swingup", 5)
    for i, code in ((1, "a = 1\n"), (2, "b = 2\n")):
        tree.add(Node(i, 0, "init", code=code, score=1.0))
    tree.add(Node(3, 1, "crossover", partners=(1, 2, 2), code="c = 3\n", score=2.0))
    record = _node_record(tree, 3)
    assert record["partners"] == [2] and record["parent_drawn"] is True
    assert list(record["partner_diffs"]) == [2] and "--- node 1" in record["diff"]

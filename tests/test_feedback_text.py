"""The feedback a designer reads adds up: the point count it states is the number of values
each line shows (a line with fewer says so), which values are scaled is said, and the tips
fit the reward (none about components for a reward that has none). One real short training
of the native reward, as ``rf-gym train`` prints it; the rest on results built here."""

from __future__ import annotations

import re

import pytest

from rf_gym.lab.cli import main
from rf_gym.training import TrainingResult, build_feedback
from rf_gym.training.feedback_view import feedback_view


def result(curves: dict) -> TrainingResult:
    return TrainingResult("cartpole-swingup", "program", True, 300.0, 0.3, [300.0], curves,
                          65_536, 1.0, 0)


def points(line: str) -> int:
    return len(re.search(r"\[([^\]]*)\]", line)[1].split(","))


def test_the_stated_point_count_is_the_one_shown_and_fewer_are_said():
    per_batch = [(i * 4096, 0.1 * i) for i in range(1, 17)]
    text = build_feedback(result({"component/up": per_batch,
                                  "reward": [(f, v / 3) for f, v in per_batch],
                                  "score": [(f, 10.0 * i) for i, (f, _) in
                                            enumerate(per_batch[-5:])]}))
    lines = text.splitlines()
    assert "Values at 10 evenly spaced points of training" in lines[0]
    up = next(line for line in lines if line.startswith("up (mean per step):"))
    score = next(line for line in lines if line.startswith("task score"))
    assert points(up) == 10 and "points logged" not in up
    assert points(score) == 5 and "(5 points logged)" in score
    view = feedback_view(result({"component/up": per_batch}).curves, 0.3)
    shown = [float(x) for x in up.split("[")[1].split("]")[0].split(",")]
    assert [v for _, v in view.components["up"].points] == pytest.approx(shown, rel=1e-2)


def test_which_values_are_scaled_is_said():
    text = build_feedback(result({"component/up": [(1, 1.0), (2, 2.0), (3, 3.0)],
                                  "reward": [(1, 0.1), (2, 0.2), (3, 0.3)]}))
    assert "Values at 3 evenly spaced points" in text
    assert "The components are the reward code's own values, unscaled" in text
    assert "total reward as PPO learned from it (mean per step, scaled):" in text


def test_the_native_reward_trains_and_gets_tips_that_fit_a_reward_without_components(capsys):
    assert main(["train", "--reward", "native", "--frames", "4096"]) == 0
    out = capsys.readouterr().out
    assert "No component is flat or dominant" not in out
    assert "The reward reports no components" in out or "near zero" in out
    assert "The components are" not in out and "divided by a running scale" in out
    stated = int(re.search(r"Values at (\d+) evenly spaced points", out)[1])
    total = next(line for line in out.splitlines() if line.startswith("total reward"))
    assert points(total) == stated

"""The surrogate executor: features read from code, a model fitted on the packaged real
trainings, outputs that say they are predictions, and the errors a user can hit."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import envs
import rf_gym
from rf_gym.executors.base import TrainJob
from rf_gym.executors.cache import CachedExecutor, TrainingCache
from rf_gym.lab.compare import CompareConfig, compare
from rf_gym.meta.config import ConfigError
from rf_gym.surrogate import (
    FEEDBACK_NOTE,
    SurrogateExecutor,
    collect,
    fitted,
    records,
    surrogate_tasks,
)
from rf_gym.surrogate.features import code_features, feature_names
from rf_gym.training import TrainingPlan

TASKS = surrogate_tasks()
CODE = '''import torch

def compute_reward(state, action):
    up = torch.exp(-torch.abs(state["pole_angle_cos"] - 1.0) / 0.25)
    still = -0.01 * torch.sum(action ** 2, dim=-1)
    return up + still + 0.5 * torch.tanh(state["pole_angle_cos"]), {"up": up, "still": still}
'''


def test_the_packaged_records_cover_several_tasks():
    assert len(TASKS) >= 4
    assert {"cartpole-swingup", "reacher-easy", "finger-spin"} <= set(TASKS)


def test_features_count_what_the_code_reads_and_calls():
    names = feature_names(["pole_angle_cos", "cart_position"])
    x = dict(zip(names, code_features(CODE, ["pole_angle_cos", "cart_position"], 2),
                 strict=True))
    assert x["reads/pole_angle_cos"] == 2 and x["reads/cart_position"] == 0
    assert x["call/exp"] == x["call/abs"] == x["call/tanh"] == x["call/sum"] == 1
    assert x["power_ops"] == 1 and x["action_reads"] == 1 and x["components"] == 2
    assert x["log_constant_min"] == pytest.approx(np.log10(0.01))
    assert x["log_constant_max"] == pytest.approx(np.log10(2))


@pytest.mark.parametrize("task", TASKS)
def test_held_out_splits_keep_each_code_on_one_side(task):
    """Every training of one code is in one held-out group, and no training is recorded
    twice (runs of one comparison share their first candidates)."""
    mine = [r for r in records.load() if r.task == task]
    assert len({(r.code, r.seed) for r in mine}) == len(mine)
    model = fitted(envs.make_task(task))
    _, _, groups = model.dataset(mine)
    by_code: dict[str, set] = {}
    for r, g in zip(mine, groups.tolist(), strict=True):
        by_code.setdefault(r.code, set()).add(g)
    assert all(len(g) == 1 for g in by_code.values())
    real, predicted = model.held_out
    assert len(real) == model.records == len(mine) and np.all((0 <= predicted) & (predicted <= 1))


def test_a_signal_in_the_code_is_learned_held_out():
    """Scores that follow the code (here: how many times it calls exp, and whether it reads
    the cart velocity) are predicted well for runs the model never saw; the README gives the
    real tasks' figures, which are far lower."""
    from rf_gym.surrogate import Surrogate

    task = envs.make_task("cartpole-swingup")
    rng = np.random.default_rng(0)
    made = []
    for r in records.load():
        if r.task != task.name:
            continue
        signal = 0.05 * r.code.count("exp(") + 0.1 * ('"cart_velocity"' in r.code)
        made.append(dataclasses.replace(r, scaled_score=float(np.clip(
            signal + rng.normal(0, 0.01), 0, 1))))
    assert Surrogate(task, made).rank_correlation() > 0.8

def test_a_prediction_repeats_for_a_seed_and_varies_across_seeds():
    task = envs.make_task("cartpole-swingup")
    run = SurrogateExecutor().run
    jobs = [TrainJob(task, CODE, TrainingPlan(61_440, seeds=(seed,)), components=("up", "still"))
            for seed in range(6)]
    first, again = run(jobs), run(jobs)
    assert [r.scaled_score for r in first] == [r.scaled_score for r in again]
    assert len({r.scaled_score for r in first}) > 1
    assert all(r.ok and 0 <= r.scaled_score <= 1 and r.score_name.endswith("(surrogate)")
               for r in first)
    low, high = task.score_range
    assert first[0].score == pytest.approx(low + (high - low) * first[0].scaled_score)


def test_curves_are_copied_from_the_nearest_recorded_trainings():
    """Each component's curve is a recorded training's curve of that component, nearest
    first; the reward's is a recorded training's too (scaled as PPO learned from it, as a
    training logs it); a name no training recorded gets no curve (nor a reward curve)."""
    task = envs.make_task("cartpole-swingup")
    model = fitted(task)
    record = next(r for r in records.load() if r.task == task.name and len(r.curves) > 2)
    names = tuple(k.split("/", 1)[1] for k in record.curves if k.startswith("component/"))
    plan = TrainingPlan(61_440, seeds=(3,))
    result = SurrogateExecutor().run([TrainJob(task, record.code, plan, components=names)])[0]
    assert sorted(result.curves) == sorted(["reward", *(f"component/{n}" for n in names)])
    recorded = {r.curves.get(k) for r in model.nearest.records for k in r.curves}
    for points in result.curves.values():
        assert len(points) == 10 and points[-1][0] == 61_440
        assert tuple(v for _, v in points) in recorded
    assert all(f"{n} (mean per step)" in rf_gym.training.build_feedback(result) for n in names)
    odd = SurrogateExecutor().run([TrainJob(task, record.code, plan,
                                            components=(*names, "never_recorded"))])[0]
    assert "component/never_recorded" not in odd.curves and "reward" not in odd.curves


def test_the_held_out_flag_check_covers_most_components():
    """It compares flags for most recorded components, and reports shares in [0, 1]."""
    for task in TASKS:
        found = fitted(envs.make_task(task)).flag_agreement()
        assert found["components"] > 100 and 0.5 < found["covered"] <= 1.0
        for flag in ("flat", "dominant"):
            assert 0.0 <= found[flag]["agreement"] <= 1.0
            assert 0.5 <= found[flag]["base"] <= 1.0


def test_records_are_read_from_run_folders(tmp_path, fake_executor):
    env = rf_gym.RewardDesignEnv(task="cartpole-swingup", budget=4, executor=fake_executor,
                                 run_dir=tmp_path / "run")
    obs, info = env.reset(seed=0)
    for _ in range(4):
        obs, *_, info = env.step({"operator": 0, "node": 0})
    tree = env.tree
    env.close()
    found = collect([tmp_path])
    assert [r.code for r in found] == [n.code for n in tree.candidates if n.status == "ok"]
    assert all(r.task == "cartpole-swingup" and r.run == str(tmp_path / "run") for r in found)
    path = tmp_path / "records.jsonl.gz"
    assert records.save(found, path) == len(found) and records.load(path) == found
    with pytest.raises(FileNotFoundError, match="no run under"):
        collect([tmp_path / "nothing"])


def test_run_outputs_say_they_are_predictions(tmp_path):
    cache = tmp_path / "cache"
    out = subprocess.run(
        [sys.executable, "-m", "rf_gym.lab.cli", "run", "--executor", "surrogate",
         "--task", "cartpole-swingup", "--budget", "5", "--frames-per-candidate", "61440",
         "--reeval-seeds", "2", "--run-dir", str(tmp_path / "run"), "--cache-dir", str(cache),
         "--no-progress"], capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["executor"] == "surrogate" and summary["simulated"] == FEEDBACK_NOTE
    assert summary["candidates"] == 5 and summary["reevaluation"]["scores"]
    feedback = sorted((tmp_path / "run" / "candidates").glob("*/feedback.txt"))
    assert len(feedback) == 5
    assert all(f.read_text().startswith(FEEDBACK_NOTE) for f in feedback)
    assert "Not trained" in (tmp_path / "run" / "report.html").read_text()
    assert not (cache / "trainings.sqlite").exists()  # predictions never enter the cache


def test_compare_tables_say_so_and_train_no_references(tmp_path):
    """The surrogate implies no references (they are real trainings): the default
    ``references=True`` trains none, and the tables say the scores are predictions."""
    cfg = CompareConfig.of(tasks=("cartpole-balance",), agents=("greedy", "random"), seeds=(0,),
                           budget=4, executor="surrogate", reeval_seeds=1, run_dir=tmp_path)
    assert cfg.references
    result = compare(cfg, progress=False)
    assert result["simulated"] == FEEDBACK_NOTE
    assert result["references"] == {}
    for name in ("per_task.md", "per_task.csv"):
        assert FEEDBACK_NOTE in (tmp_path / name).read_text().splitlines()[0]


def test_bad_input_gets_a_clear_error(tmp_path):
    missing = next(t for t in envs.list_tasks() if t not in TASKS)
    with pytest.raises(ConfigError, match=f"task='{missing}'.*recorded trainings of"):
        rf_gym.RewardDesignEnv(task=missing, executor="surrogate")
    with pytest.raises(ValueError, match="must not enter the training cache"):
        CachedExecutor(SurrogateExecutor(), TrainingCache(tmp_path))
    job = TrainJob("cartpole-swingup", None, TrainingPlan(1000), reward_source="native")
    result = SurrogateExecutor().run([job])[0]
    assert not result.ok and "reward programs only" in result.error


def test_too_few_records_or_runs_are_refused():
    from rf_gym.surrogate import Surrogate

    task = envs.make_task("cartpole-swingup")
    mine = [r for r in records.load() if r.task == task.name]
    with pytest.raises(ValueError, match="at least 40 recorded trainings"):
        Surrogate(task, mine[:10])
    one_run = [r for r in mine if r.run == mine[0].run] * 4
    with pytest.raises(ValueError, match="from at least 2 runs"):
        Surrogate(task, one_run)

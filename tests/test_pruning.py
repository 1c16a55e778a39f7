"""Early stopping (the median pruner): its rule, a real pruned training, and a real search."""

from __future__ import annotations

import statistics

import numpy as np
import pytest

import agents
import rf_gym
from rf_gym import InlineExecutor, ProcessExecutor
from rf_gym.training import PPOConfig, TrainingPlan, train
from rf_gym.training.pruning import CHECKPOINT_CURVE, MedianPruner

SMALL = PPOConfig(num_envs=8, frames_per_batch=512, minibatch_size=256, epochs=1,
                  eval_episodes=2)
TASK = "cartpole-balance"


def test_checkpoints_sit_on_batch_boundaries_before_the_end():
    assert MedianPruner(checkpoints=3).checkpoint_frames(4096, 512) == (1024, 2048, 3072)
    assert MedianPruner(checkpoints=1).checkpoint_frames(100_000, 4096) == (12 * 4096,)  # of 25
    assert MedianPruner(checkpoints=5).checkpoint_frames(1024, 512) == (512,)
    assert MedianPruner(checkpoints=2).checkpoint_frames(512, 512) == ()


@pytest.mark.parametrize("n", [1, 2, 5, 6, 9])
def test_thresholds_are_the_median_once_enough_candidates_reached_a_checkpoint(n):
    rng = np.random.default_rng(n)
    history = [{512: float(rng.normal()), 1024: float(rng.normal())} for _ in range(n)]
    history += [{512: 9.0}]  # a candidate pruned at 512 keeps its value there (as Optuna's)
    got = dict(MedianPruner(startup_candidates=3).thresholds((512, 1024), history))
    assert got.get(512) == (statistics.median(h[512] for h in history) if n + 1 >= 3 else None)
    assert got.get(1024) == (statistics.median(h[1024] for h in history[:n])
                             if n >= 3 else None)


def test_bad_pruner_options_say_what_is_allowed():
    with pytest.raises(rf_gym.ConfigError, match="invalid option pruner='optuna': must be one "
                                                 "of none, median"):
        rf_gym.SearchConfig(pruner="optuna")
    with pytest.raises(rf_gym.ConfigError, match="pruner_startup=0: must be an integer >= 1"):
        rf_gym.SearchConfig(pruner="median", pruner_startup=0)


def test_training_below_the_threshold_stops_there_and_keeps_its_checkpoint_score():
    full = train(TASK, "native",
                 TrainingPlan(frames=4096, seeds=(0,), ppo=SMALL, checkpoint_frames=(1024, 2048)))
    at_1024 = dict(full.curves[CHECKPOINT_CURVE])[1024]
    kept = train(TASK, "native", TrainingPlan(frames=4096, seeds=(0,), ppo=SMALL,
                                              prune_below=((1024, at_1024 - 1.0),)))
    stopped = train(TASK, "native", TrainingPlan(frames=4096, seeds=(0,), ppo=SMALL,
                                                 prune_below=((1024, at_1024 + 1.0),)))
    assert full.pruned is None and kept.pruned is None and kept.score == full.score
    assert stopped.ok and stopped.pruned == (1024, at_1024 + 1.0)
    assert stopped.frames == 1024 and stopped.score == at_1024
    assert "stopped early, after 1024 frames" in stopped.feedback


def run_search(pruner: str, workers: int | None = None, budget: int = 8):
    executor = InlineExecutor() if workers is None else ProcessExecutor(workers=workers)
    env = rf_gym.parallel_env(task=TASK, slots=2, budget=budget, frames_per_candidate=4096,
                              ppo=SMALL, pruner=pruner, pruner_startup=2, cache=False,
                              executor=executor)
    agent = agents.make("greedy", seed=0)
    obs, infos = env.reset(seed=0)
    agent.reset(seed=0)
    while env.agents:
        first = env.agents[0]
        actions = dict(zip(env.agents, agent.plan(obs[first], infos[first], len(env.agents)),
                           strict=False))
        obs, rewards, terms, truncs, infos = env.step(actions)
        for name in actions:
            agent.observe(obs[name], rewards[name], terms[name], truncs[name], infos[name])
    tree = env.tree
    env.close()
    return tree


@pytest.mark.slow  # 24 s of real trainings; the default suite tests a stop and its score
def test_search_with_the_median_pruner_stops_some_candidates_and_saves_frames():
    off, on = run_search("none"), run_search("median")
    assert not any(n.pruned for n in off.candidates)
    assert all(CHECKPOINT_CURVE not in n.curves for n in off.candidates)  # off: no extra work
    pruned = [n for n in on.candidates if n.pruned]
    assert pruned and sum(n.frames for n in on.candidates) < sum(n.frames for n in off.candidates)
    assert all(n.ok and n.score == n.score and "stopped early" in n.feedback for n in pruned)
    assert on.best() is not None and not on.best().pruned
    obs_status = on.arrays(rf_gym.search.operators.OPERATOR_INDEX)["status"]
    assert {int(obs_status[n.id]) for n in pruned} == {3}


@pytest.mark.slow  # 21 s of real trainings: the default suite keeps the pruner's own decisions
def test_pruning_decisions_do_not_depend_on_the_number_of_workers():
    one, two = run_search("median", workers=1, budget=6), run_search("median", workers=2,
                                                                       budget=6)
    assert [(n.code, n.status, n.frames, n.score) for n in one.candidates] == \
           [(n.code, n.status, n.frames, n.score) for n in two.candidates]

"""The training cache: exact keys, hits instead of trainings, failures never stored."""

from __future__ import annotations

import pytest
from doubles import fake_train

from rf_gym import InlineExecutor, TrainJob
from rf_gym.executors.cache import CachedExecutor, TrainingCache, canonical_code, job_key
from rf_gym.training import PPOConfig, TrainingPlan

CODE = "def compute_reward(state, action):\n    return state['x'], {}\n"


class Counting(InlineExecutor):
    """An inline executor that counts the trainings it really runs."""

    def __init__(self):
        super().__init__(train_fn=fake_train)
        self.trained = 0

    def run_iter(self, jobs):
        self.trained += len(jobs)
        yield from super().run_iter(jobs)


def job(task: str = "cartpole-swingup", code: str | None = CODE, reward_source="program",
        seed: int = 3, frames: int = 1000, config: PPOConfig | None = None) -> TrainJob:
    plan = TrainingPlan(frames, (seed,), ppo=config or PPOConfig())
    return TrainJob(task, code, plan, reward_source=reward_source)


def test_the_key_is_the_reward_not_its_formatting():
    reformatted = "# a comment\ndef compute_reward(state,action):\n\n    return (state['x'], {})\n"
    assert canonical_code(CODE) == canonical_code(reformatted)
    assert job_key(job()) == job_key(job(code=reformatted))
    for change in ({"seed": 4}, {"frames": 2000}, {"task": "cartpole-balance"},
                   {"config": PPOConfig(lr=3e-4)}, {"code": CODE.replace("'x'", "'y'")},
                   {"code": None, "reward_source": "native"}):
        assert job_key(job(**change)) != job_key(job()), change


def test_the_key_is_the_ppo_settings_the_training_runs_with():
    """cartpole-swingup's own clip is 0.1, every other task's 0.2 (and cheetah-run's own
    discount 0.995): leaving a value to the task and naming that value train alike and share
    a key; another value does not."""
    swingup = {"task": "cartpole-swingup"}
    assert job_key(job(**swingup, config=None)) == job_key(job(**swingup))
    assert job_key(job(**swingup, config=PPOConfig(clip_epsilon=0.1))) == job_key(job(**swingup))
    assert job_key(job(**swingup, config=PPOConfig(clip_epsilon=0.2))) != job_key(job(**swingup))
    balance = {"task": "cartpole-balance"}
    assert job_key(job(**balance, config=PPOConfig(clip_epsilon=0.2))) == \
        job_key(job(**balance))
    cheetah = {"task": "cheetah-run"}  # its own discount is 0.995, every other task's 0.99
    assert job_key(job(**cheetah, config=PPOConfig(gamma=0.995))) == job_key(job(**cheetah))
    assert job_key(job(**cheetah, config=PPOConfig(gamma=0.99))) != job_key(job(**cheetah))
    assert job_key(job(**balance, config=PPOConfig(gamma=0.99))) == job_key(job(**balance))


def test_hits_return_the_stored_result_without_training(tmp_path):
    inner = Counting()
    executor = CachedExecutor(inner, TrainingCache(tmp_path))
    first = executor.run([job(), job(seed=4)])
    again = executor.run([job(seed=4), job(), job(seed=5)])
    assert inner.trained == 3  # two, then only the new seed
    assert again[0].score == first[1].score and again[1].curves == first[0].curves
    stats = executor.cache.stats
    assert (stats.hits, stats.misses) == (2, 3) and stats.hit_rate == pytest.approx(0.4)
    shared = TrainingCache(tmp_path)  # another process's view of the same file
    assert len(shared) == 3 and shared.get(job()).score == first[0].score


def test_failed_trainings_are_not_stored(tmp_path):
    inner = Counting()
    executor = CachedExecutor(inner, TrainingCache(tmp_path))
    bad = job(code=CODE + "# FAIL_TRAINING\n")
    assert not executor.run([bad])[0].ok
    executor.run([bad])
    assert inner.trained == 2 and len(executor.cache) == 0

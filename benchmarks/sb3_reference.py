"""Stable-Baselines3 PPO on rf_gym's tasks, the reference of ``inner_loop.py``.

SB3 sees each task as a Gymnasium env made from the task's per-copy reference instance (the
native reward, the same observation, the time limit counted here), one env per copy in a
``DummyVecEnv``, and is scored by the same deterministic evaluation as rf_gym.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import torch

import envs


class TaskEnv(gym.Env):
    """One copy of a task as a Gymnasium env with its native reward."""

    def __init__(self, task: str, seed: int) -> None:
        self.spec_ = envs.make_task(task)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.spec_.observation_dim,),
                                                np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.spec_.action_dim,), np.float32)
        self.inst, self.seed_, self.t = self.spec_.make(), seed, 0

    def reset(self, *, seed=None, options=None):
        obs, _ = self.inst.reset(seed=self.seed_ if seed is None else seed)
        self.seed_, self.t = None, 0
        return obs.astype(np.float32), {}

    def step(self, action):
        r = self.inst.step(np.clip(action, -1, 1))
        self.t += 1
        truncated = r.truncated or self.t >= self.spec_.episode_length
        return r.observation.astype(np.float32), r.native_reward, r.terminated, truncated, {}


def evaluate(model, task: str, episodes: int = 8, seed: int = 10_000) -> float:
    """Mean task score of ``episodes`` deterministic episodes."""
    spec = envs.make_task(task)
    sim = envs.make_simulator(spec, episodes)
    obs = sim.reset(range(episodes), [seed + i for i in range(episodes)])
    score, running = np.zeros(episodes), np.ones(episodes, bool)
    for _ in range(spec.episode_length):
        action, _ = model.predict(obs.astype(np.float32), deterministic=True)
        out = sim.step(np.clip(action, -1, 1))
        fitness = np.where(running, out.fitness, 0.0)
        score = score + fitness if spec.score_reduction == "sum" else np.maximum(score, fitness)
        running &= ~out.done
        if not running.any():
            break
        obs = out.observation.copy()
        if out.done.any():
            done = np.flatnonzero(out.done)
            obs[done] = sim.reset(done, [0] * len(done))
    sim.close()
    return float(np.mean(score))


def train(task: str, frames: int, seed: int, n_envs: int = 1, matched: bool = False,
          eval_every: int | None = None, target: float | None = None) -> dict:
    """SB3 PPO: its defaults (``n_envs`` envs, 2048 steps per env between updates), or with
    ``matched`` 2048 frames per batch over ``n_envs`` envs. Returns the training frames/s
    (evaluations excluded), the final score, and the training seconds to ``target``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    vec = DummyVecEnv([lambda i=i: TaskEnv(task, seed * 100 + i) for i in range(n_envs)])
    n_steps = 2048 // n_envs if matched else 2048
    model = PPO("MlpPolicy", vec, n_steps=n_steps, seed=seed, verbose=0, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # no empty tempdir/SB3-* folder
    clock = {"train": 0.0, "tick": 0.0, "hit": None}

    class Checkpoint(BaseCallback):
        def _on_step(self) -> bool:
            if eval_every and self.num_timesteps % eval_every < n_envs:
                clock["train"] += time.perf_counter() - clock["tick"]
                if clock["hit"] is None and evaluate(self.model, task) >= target:
                    clock["hit"] = clock["train"]
                    return False
                clock["tick"] = time.perf_counter()
            return True

    clock["tick"] = start = time.perf_counter()
    model.learn(total_timesteps=frames, callback=Checkpoint())
    clock["train"] += time.perf_counter() - clock["tick"]
    elapsed = clock["train"] if eval_every else time.perf_counter() - start
    score = None if eval_every else evaluate(model, task)
    return {"fps": model.num_timesteps / elapsed, "score": score,
            "seconds_to_target": clock["hit"]}

"""Inner-loop benchmark: rf_gym's TorchRL PPO against the raw simulator and Stable-Baselines3.

Everything is measured in this run, on this machine, and printed as ratios:

1. raw dm-control ``env.step`` frames/s with random actions (the ceiling);
2. rf_gym collection frames/s (TorchRL collector over the batched env, policy included);
3. PPO training frames/s of rf_gym and of SB3 at matched hyperparameters (8 envs,
   2048 frames per batch, 10 epochs, minibatch 64, 64x64 tanh MLPs, MSE value loss), with
   the final deterministic score of each over several seeds;
4. wall time (training only, evaluations excluded) to reach a target score with rf_gym's
   default hyperparameters versus SB3's defaults (one env).

The last line is one JSON object with the ratios per task. Usage:
    python benchmarks/inner_loop.py [--tasks cartpole-swingup cheetah-run] [--seeds 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "disable")

import envs  # noqa: E402
from rf_gym.training import BatchedTaskEnv, PPOConfig, train  # noqa: E402
from rf_gym.training.ppo import make_actor_critic, make_collector  # noqa: E402

DM_NAMES = {"cartpole-swingup": ("cartpole", "swingup"), "cheetah-run": ("cheetah", "run")}
TARGETS = {"cartpole-swingup": 200.0, "cheetah-run": 100.0}
MATCHED = PPOConfig(num_envs=8, frames_per_batch=2048, epochs=10, minibatch_size=64,
                    hidden_sizes=(64, 64), activation="tanh", critic_loss="l2")


def raw_fps(task: str, steps: int = 5000) -> float:
    from dm_control import suite

    domain, name = DM_NAMES[task]
    env = suite.load(domain, name, task_kwargs={"random": 0})
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    actions = rng.uniform(spec.minimum, spec.maximum, size=(steps, *spec.shape))
    env.reset()
    start = time.perf_counter()
    for a in actions:
        if env.step(a).last():
            env.reset()
    return steps / (time.perf_counter() - start)


def collection_fps(task: str, frames: int = 32768) -> float:
    cfg = PPOConfig()
    spec = envs.make_task(task)
    env = BatchedTaskEnv(spec, cfg.num_envs)
    actor, _ = make_actor_critic(env, cfg, torch.device("cpu"))
    collector = make_collector(env, actor, cfg, frames + cfg.frames_per_batch,
                               torch.device("cpu"))
    it = iter(collector)
    next(it)  # warm-up batch
    start, done = time.perf_counter(), 0
    while done < frames:
        done += next(it).numel()
    fps = done / (time.perf_counter() - start)
    collector.shutdown()
    return fps


class TaskGymEnv:
    """A Gymnasium view of one rf_gym task instance, for SB3 (native reward)."""

    def __new__(cls, task: str, seed: int):
        import gymnasium as gym

        spec = envs.make_task(task)

        class _Env(gym.Env):
            observation_space = gym.spaces.Box(-np.inf, np.inf, (spec.observation_dim,),
                                               np.float32)
            action_space = gym.spaces.Box(-1.0, 1.0, (spec.action_dim,), np.float32)

            def __init__(self):
                self.inst, self.seed_ = spec.make(), seed

            def reset(self, *, seed=None, options=None):
                obs, _ = self.inst.reset(seed=self.seed_ if seed is None else seed)
                self.seed_ = None
                return obs.astype(np.float32), {}

            def step(self, action):
                r = self.inst.step(np.clip(action, -1, 1))
                return (r.observation.astype(np.float32), r.native_reward, r.terminated,
                        r.truncated, {})

        return _Env()


def sb3_evaluate(model, task: str, episodes: int = 8, seed: int = 10_000) -> float:
    spec = envs.make_task(task)
    scores = []
    for ep in range(episodes):
        inst = spec.make()
        obs, _ = inst.reset(seed=seed + ep)
        score, done = 0.0, False
        while not done:
            action, _ = model.predict(obs.astype(np.float32), deterministic=True)
            r = inst.step(np.clip(action, -1, 1))
            score = score + r.fitness if spec.score_reduction == "sum" else max(score, r.fitness)
            obs, done = r.observation, r.terminated or r.truncated
        scores.append(score)
    return float(np.mean(scores))


def sb3_train(task: str, frames: int, seed: int, n_envs: int, eval_every: int | None = None,
              target: float | None = None):
    """SB3 PPO (defaults but for n_envs); returns (train fps, final score, time to target)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    vec = DummyVecEnv([lambda i=i: TaskGymEnv(task, seed * 100 + i) for i in range(n_envs)])
    model = PPO("MlpPolicy", vec, n_steps=2048 // n_envs, seed=seed, verbose=0, device="cpu")
    hit = {"time": None, "train": 0.0, "tick": None}

    class Checkpoint(BaseCallback):
        def _on_rollout_end(self) -> None:
            pass

        def _on_step(self) -> bool:
            if eval_every and self.num_timesteps % eval_every < n_envs:
                hit["train"] += time.perf_counter() - hit["tick"]
                if sb3_evaluate(self.model, task) >= target and hit["time"] is None:
                    hit["time"] = hit["train"]
                    return False
                hit["tick"] = time.perf_counter()
            return True

    hit["tick"] = start = time.perf_counter()
    model.learn(total_timesteps=frames, callback=Checkpoint())
    elapsed = time.perf_counter() - start
    score = sb3_evaluate(model, task) if not eval_every else None
    return frames / elapsed, score, hit["time"]


def rf_time_to_target(task: str, frames: int, seed: int, target: float, every: int):
    result = train(task, "native", frames=frames, seed=seed, eval_every=every,
                   stop_score=target)
    for _frames, t, score in result.checkpoints:
        if score >= target:
            return t
    return None


def bench_task(task: str, seeds: int, frames: int, ttt_frames: int) -> dict:
    out: dict = {"task": task}
    out["raw_fps"] = raw_fps(task)
    out["collect_fps"] = collection_fps(task)
    rf = [train(task, "native", frames=frames, seed=s, config=MATCHED) for s in range(seeds)]
    sb = [sb3_train(task, frames, s, n_envs=8) for s in range(seeds)]
    out["rf_train_fps"] = float(np.mean([r.frames / r.train_time for r in rf]))
    compiled = train(task, "native", frames=frames, seed=0,
                     config=dataclasses.replace(MATCHED, compile=True))
    out["rf_compiled_train_fps"] = compiled.frames / compiled.train_time
    out["rf_compiled_score"] = round(compiled.score, 1)
    out["sb3_train_fps"] = float(np.mean([s[0] for s in sb]))
    out["rf_scores"] = [round(r.score, 1) for r in rf]
    out["sb3_scores"] = [round(s[1], 1) for s in sb]
    target, every = TARGETS[task], 16384
    rf_t = [rf_time_to_target(task, ttt_frames, s, target, every) for s in range(seeds)]
    sb_t = [sb3_train(task, ttt_frames, s, 1, every, target)[2] for s in range(seeds)]
    out.update(target=target, rf_time_to_target=rf_t, sb3_time_to_target=sb_t)
    out["ratios"] = ratios(out)
    return out


def ratios(r: dict) -> dict:
    rf_t = [t for t in r["rf_time_to_target"] if t is not None]
    sb_t = [t for t in r["sb3_time_to_target"] if t is not None]
    return {
        "collect_vs_raw": r["collect_fps"] / r["raw_fps"],
        "train_fps_vs_sb3": r["rf_train_fps"] / r["sb3_train_fps"],
        "compiled_train_fps_vs_sb3": r["rf_compiled_train_fps"] / r["sb3_train_fps"],
        "score_vs_sb3": float(np.mean(r["rf_scores"]) / max(np.mean(r["sb3_scores"]), 1e-9)),
        "time_to_target_vs_sb3": (float(np.median(rf_t) / np.median(sb_t))
                                  if rf_t and sb_t else None),
        "reached_target": {"rf_gym": f"{len(rf_t)}/{len(r['rf_time_to_target'])}",
                           "sb3": f"{len(sb_t)}/{len(r['sb3_time_to_target'])}"},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(DM_NAMES))
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--ttt-frames", type=int, default=300_000,
                        help="frame cap for the time-to-target runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = {}
    for task in args.tasks:
        r = bench_task(task, args.seeds, args.frames, args.ttt_frames)
        results[task] = r["ratios"]
        print(json.dumps(r, default=float), flush=True)
    print(json.dumps(results, default=float))


if __name__ == "__main__":
    main()

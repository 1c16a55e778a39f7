"""Inner-loop benchmark: one candidate's training against the physics, dm-control and SB3.

Everything is measured in this run, on this machine, and printed as ratios (one worker, one
core, unless ``--physics-threads`` says otherwise), per task:

1. ``raw_fps``: dm-control ``env.step`` with random actions, one copy (the old ceiling);
   ``physics_fps``: the chosen backend (``mujoco.batch``) stepping the default copies with
   random controls, nothing else; ``collect_fps``: rf_gym's collection (policy, simulator,
   reward, bookkeeping) at the same copies; ``collector_fps``: TorchRL's ``Collector`` over
   the same simulator wrapped as a TorchRL env (the alternative the tight loop replaced);
2. ``train_fps_vs_sb3``, ``score_vs_sb3``: PPO at SB3's settings (8 envs, 2048 frames per
   batch, 10 epochs, minibatch 64, 64x64 tanh, MSE value loss), frames/s and final score;
   ``train_fps_vs_sb3_compiled``: the same with the update compiled (``compile=True``), once
   for all the seeds as a worker would, the compiling counted in the first seed's time (not
   with ``--quick``);
3. ``time_to_target_vs_sb3``: training seconds to a target score, rf_gym's defaults against
   SB3's defaults (one env), median over seeds, with every seed's time shown (with
   ``--quick``, on cartpole-swingup only);
4. the plateau (``benchmarks/plateau.py``, on the machine's two cores as a search's two
   workers): ``plateau_target``, ``plateau_seconds_median``, ``plateau_reached`` of
   ``plateau_seeds`` (a candidate-length native training per seed, evaluated along the way),
   ``native_std_default_frames`` at ``default_frames``, and ``candidate_vs_floor`` (one
   candidate's wall time over the physics and gradients it cannot avoid);
   ``candidate_seconds_100k``: wall time of a whole 100k-frame candidate (evaluation
   included) with the defaults;
5. the compiled update: a default-length candidate with ``compile=True``, the first one
   (compiling) and a second one (reusing the compiled step), against eager;
6. memory per simulator copy;
7. ``sampler_us``: the collection sampler's microseconds per call with its network as numpy
   ops (the CPU default) and as torch ops, and their ratio ``sampler_numpy_vs_torch``;
   ``collect_vs_torch_sampler``: the collection with the default sampler against the same
   collection with the torch-ops one.

Usage: python benchmarks/inner_loop.py [--seeds 5] [--quick] [--device cpu] [--physics-threads 1]
       [--copies 64]
The last line is one JSON object: every figure per task, its ratios and their goals.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import os
import time

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "disable")

import plateau  # noqa: E402
import sb3_reference as sb3  # noqa: E402
from physics_backends import dm_control_rate  # noqa: E402

import envs  # noqa: E402
from rf_gym.training import BatchedTaskEnv, PPOConfig, TrainingPlan, train  # noqa: E402
from rf_gym.training.ppo import make_actor_critic  # noqa: E402
from rf_gym.training.sampler import GaussianSampler  # noqa: E402
from rf_gym.training.trainer import training_rollout  # noqa: E402

TASKS = ("cartpole-swingup", "cheetah-run", "walker-walk")
TARGETS = {"cartpole-swingup": 200.0, "cheetah-run": 100.0, "walker-walk": 150.0}
GOALS = {"collect_vs_physics": (">=", 0.5), "collect_vs_raw": (">=", 3.0),
         "train_fps_vs_sb3": (">=", 1.0), "time_to_target_vs_sb3": ("<=", 0.1),
         "candidate_seconds_100k": ("<=", 8.0), "candidate_vs_floor": ("<=", plateau.FLOOR_GOAL)}
"""Ratio -> (comparison, goal), for the tasks :data:`GOAL_TASKS` names (every task where it
names none); the plateau's goals are ``plateau.py``'s, carried in each task's figures."""
GOAL_TASKS = {"collect_vs_raw": ("cartpole-swingup", "cheetah-run")}
"""The tasks a goal holds for, where not every task: on walker-walk the batched physics alone
is under 3x raw dm-control (``physics_fps`` against ``raw_fps``), so no collection can be."""
MATCHED = PPOConfig(num_envs=8, frames_per_batch=2048, epochs=10, minibatch_size=64,
                    hidden_sizes=(64, 64), activation="tanh", critic_loss="l2", lr=3e-4,
                    anneal_lr=False, normalize_observations=False, scale_rewards=False,
                    clip_epsilon=0.2, gamma=0.99)
"""SB3's PPO defaults, but for 8 envs."""


def at_copies(copies: int, threads: int = 1) -> PPOConfig:
    """The default PPO settings at ``copies`` and ``threads``, with at least 16 steps of
    every copy per batch (the default: 4,096 frames, 64 steps of 64 copies)."""
    default = PPOConfig()
    return dataclasses.replace(default, num_envs=copies, physics_threads=threads,
                               frames_per_batch=max(default.frames_per_batch, 16 * copies))


def raw_fps(task: str, steps: int = 5000) -> float:
    """Plain dm-control ``env.step`` with random actions (``physics_backends``' reference)."""
    return dm_control_rate(task, steps)


def physics_fps(task: str, copies: int, steps: int = 1000, threads: int = 1) -> float:
    """``mujoco.batch`` alone: the copies reset to the task's initial states, then stepped
    with fresh uniform random controls every control step, through the stage the task's
    observations need (``mjSTAGE_VEL`` for dm-control's, as dm-control's own step computes),
    and ``qpos`` read back."""
    sim = envs.make_simulator(envs.make_task(task), copies, threads=threads)
    sim.reset(np.arange(copies), list(range(copies)))
    controls = np.random.default_rng(0).uniform(-1, 1, (steps, *sim.ctrl.shape))
    qpos = sim.batch.bind("qpos")
    start = time.perf_counter()
    for ctrl in controls:
        sim.ctrl[:] = ctrl
        if sim.stage is None:
            sim.batch.step(nstep=sim.substeps)
        else:
            sim.batch.step(nstep=sim.substeps, stage=sim.stage)
        qpos.copy()
    fps = steps * copies / (time.perf_counter() - start)
    sim.close()
    return fps


def collect_fps(task: str, cfg: PPOConfig, device: str, frames: int = 65536,
                numpy: bool | None = None) -> float:
    """The collection a training runs (``training_rollout``: observation normalizer and
    reward scaler included), with the trainer's sampler, native reward; ``numpy=False``
    runs the sampler's network as torch ops instead of its CPU default."""
    spec = envs.make_task(task)
    rollout = training_rollout(spec, "native", cfg, seed=0, device=device)
    actor, _ = make_actor_critic(spec.observation_dim, spec.action_dim,
                                 cfg.for_task(spec.ppo_defaults), torch.device(device))
    sampler = GaussianSampler(actor, numpy=numpy)  # numpy=None: what the trainer collects with
    steps = cfg.frames_per_batch // cfg.num_envs
    rollout.collect(sampler, steps)
    start, done = time.perf_counter(), 0
    while done < frames:
        done += rollout.collect(sampler, steps)[0].numel()
    fps = done / (time.perf_counter() - start)
    rollout.close()
    return fps


def sampler_us(task: str, cfg: PPOConfig, calls: int = 2000) -> dict[str, float]:
    """Microseconds per call of the collection sampler at the default copies, its network as
    numpy ops (the CPU default) and as torch ops (other devices), alternated five times;
    medians."""
    spec = envs.make_task(task)
    actor, _ = make_actor_critic(spec.observation_dim, spec.action_dim,
                                 cfg.for_task(spec.ppo_defaults), torch.device("cpu"))
    obs = torch.randn(cfg.num_envs, spec.observation_dim)
    times: dict[str, list[float]] = {"numpy": [], "torch": []}
    with torch.no_grad():
        for _ in range(5):
            for name in times:
                sampler = GaussianSampler(actor, numpy=name == "numpy")
                sampler(obs)
                start = time.perf_counter()
                for _ in range(calls):
                    sampler(obs)
                times[name].append((time.perf_counter() - start) / calls * 1e6)
    return {name: float(np.median(values)) for name, values in times.items()}


def collector_fps(task: str, cfg: PPOConfig, frames: int = 32768) -> float:
    from torchrl.collectors import Collector

    spec = envs.make_task(task)
    env = BatchedTaskEnv(spec, cfg.num_envs, threads=cfg.physics_threads)
    actor, _ = make_actor_critic(spec.observation_dim, spec.action_dim,
                                 cfg.for_task(spec.ppo_defaults), torch.device("cpu"))
    collector = Collector(env, actor, frames_per_batch=cfg.frames_per_batch,
                          total_frames=frames + cfg.frames_per_batch,
                          auto_register_policy_transforms=False)
    it = iter(collector)
    next(it)
    start, done = time.perf_counter(), 0
    while done < frames:
        done += next(it).numel()
    fps = done / (time.perf_counter() - start)
    collector.shutdown()
    return fps


def _rss_growth(task: str, copies: int, queue) -> None:
    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    spec = envs.make_task(task)
    warm = envs.make_simulator(spec, 1)  # pay the model's one-off allocations first
    warm.reset([0], [0])
    before = rss()
    sim = envs.make_simulator(spec, copies)
    sim.reset(range(copies), list(range(copies)))
    sim.step(np.zeros((copies, spec.action_dim)))
    queue.put(rss() - before)
    sim.close()
    warm.close()


def memory_per_copy(task: str, copies: int = 256) -> float:
    """Resident memory a simulator copy costs, in KiB, measured in a fresh interpreter (in
    this one, memory freed by earlier measurements would be reused and hide the cost)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_rss_growth, args=(task, copies, queue))
    proc.start()
    used = queue.get(timeout=600)
    proc.join()
    return used / copies / 1024


def time_to_target(task: str, seed: int, cfg: PPOConfig, device: str, cap: int) -> float | None:
    result = train(task, "native", TrainingPlan(frames=cap, seeds=(seed,), ppo=cfg,
                                                eval_every=16384, stop_score=TARGETS[task],
                                                device=device))
    return next((t for _, t, score in result.checkpoints if score >= TARGETS[task]), None)


def compile_costs(task: str, cfg: PPOConfig, device: str) -> dict[str, float]:
    """Wall seconds of a default-length candidate: eager, first compiled, second compiled."""
    compiled = dataclasses.replace(cfg, compile=True)
    eager = train(task, "native", TrainingPlan(seeds=(0,), ppo=cfg, device=device)).wall_time
    first = train(task, "native", TrainingPlan(seeds=(0,), ppo=compiled, device=device)).wall_time
    second = train(task, "native", TrainingPlan(seeds=(1,), ppo=compiled, device=device)).wall_time
    return {"eager_s": eager, "compiled_first_s": first, "compiled_reused_s": second}


PLATEAU_KEYS = ("plateau_target", "plateau_seconds_median", "plateau_reached", "plateau_seeds",
                "candidate_vs_floor", "native_std_default_frames", "default_frames")
"""The plateau's figures each task's result carries at its top level."""


def bench(task: str, seeds: list[int], quick: bool, device: str, workers, threads: int = 1,
          copies: int | None = None) -> dict:
    cfg = PPOConfig(physics_threads=threads)
    cc = cfg if copies is None else at_copies(copies, threads)  # the collection figures
    out: dict = {"task": task, "copies": cc.num_envs, "physics_threads": threads}
    out["raw_fps"] = raw_fps(task)
    trials = [(physics_fps(task, cc.num_envs, threads=threads), collect_fps(task, cc, device),
               collector_fps(task, cc), collect_fps(task, cc, device, numpy=False))
              for _ in range(1 if quick else 3)]
    # interleaved, so that the machine's drift hits all four alike; medians
    (out["physics_fps"], out["collect_fps"], out["collector_fps"],
     out["collect_fps_torch_sampler"]) = (float(np.median(column))
                                          for column in zip(*trials, strict=True))
    out["memory_kib_per_copy"] = memory_per_copy(task)
    out["sampler_us"] = sampler_us(task, cfg)
    matched_frames = 32768 if quick else 102400
    compiled = dataclasses.replace(MATCHED, compile=True)
    rf, rf_compiled, sb = [], [], []
    for s in seeds:  # seed by seed, so that the machine's drift hits the three alike
        plan = TrainingPlan(frames=matched_frames, seeds=(s,), ppo=MATCHED, device=device)
        rf.append(train(task, "native", plan))
        if not quick:  # compiled once in this process (its first training's time includes
            # compiling)
            rf_compiled.append(train(task, "native", dataclasses.replace(plan, ppo=compiled)))
        sb.append(sb3.train(task, matched_frames, s, n_envs=8, matched=True))
    out["matched"] = {"rf_fps": [r.frames / r.train_time for r in rf],
                      "rf_compiled_fps": [r.frames / r.train_time for r in rf_compiled],
                      "sb3_fps": [s["fps"] for s in sb], "rf_scores": [r.score for r in rf],
                      "rf_compiled_scores": [r.score for r in rf_compiled],
                      "sb3_scores": [s["score"] for s in sb]}
    cap = 300_000 if quick else 600_000
    sb3_seeds = seeds if not quick or task == "cartpole-swingup" else []  # SB3 is slow
    out["time_to_target"] = {
        "target": TARGETS[task],
        "rf_gym": [time_to_target(task, s, cfg, device, cap) for s in sb3_seeds],
        "sb3": [sb3.train(task, cap, s, eval_every=16384, target=TARGETS[task])
                ["seconds_to_target"] for s in sb3_seeds]}
    out["plateau"] = plateau.measure(task, list(range(3 if quick else 10)), workers)
    out |= {key: out["plateau"][key] for key in PLATEAU_KEYS}
    if task == "cartpole-swingup":
        out["candidate_seconds_100k"] = train(task, "native",
                                              TrainingPlan(frames=100_000, seeds=(0,), ppo=cfg,
                                                           device=device)).wall_time
        if not quick:
            out["compile"] = compile_costs(task, cfg, device)
    out["ratios"] = ratios(out)
    return out


def _median(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.median(kept)) if len(kept) == len(values) and kept else None


def ratios(r: dict) -> dict:
    m, ttt = r["matched"], r["time_to_target"]
    rf_t, sb_t = _median(ttt["rf_gym"]), _median(ttt["sb3"])
    out = {
        "collect_vs_physics": r["collect_fps"] / r["physics_fps"],
        "collect_vs_raw": r["collect_fps"] / r["raw_fps"],
        "collect_vs_collector": r["collect_fps"] / r["collector_fps"],
        "sampler_numpy_vs_torch": r["sampler_us"]["numpy"] / r["sampler_us"]["torch"],
        "collect_vs_torch_sampler": r["collect_fps"] / r["collect_fps_torch_sampler"],
        "train_fps_vs_sb3": float(np.mean(m["rf_fps"]) / np.mean(m["sb3_fps"])),
        "train_fps_vs_sb3_compiled": float(np.mean(m["rf_compiled_fps"])
                                           / np.mean(m["sb3_fps"])) if m["rf_compiled_fps"]
        else None,
        "score_vs_sb3": float(np.mean(m["rf_scores"]) / max(np.mean(m["sb3_scores"]), 1e-9)),
        "time_to_target_vs_sb3": rf_t / sb_t if rf_t is not None and sb_t else None,
        "candidate_vs_floor": r["candidate_vs_floor"],
    }
    if "candidate_seconds_100k" in r:
        out["candidate_seconds_100k"] = r["candidate_seconds_100k"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--physics-threads", type=int, default=1,
                        help="threads of the batched physics in the physics-alone figure and "
                             "in the default-settings trainings (SB3-matched ones keep 1)")
    parser.add_argument("--copies", type=int, default=None,
                        help="copies of the collection figures (physics alone, collection, "
                             "TorchRL's Collector; default: the PPO default's 64); the "
                             "trainings keep the default")
    parser.add_argument("--quick", action="store_true",
                        help="one seed (three for the plateau), shorter runs, SB3's time to "
                             "target on cartpole-swingup only, no compiled update (under 10 "
                             "minutes)")
    args = parser.parse_args()
    if args.physics_threads < 1:
        parser.error(f"--physics-threads must be >= 1, got {args.physics_threads}")
    if args.copies is not None and args.copies < 1:
        parser.error(f"--copies must be >= 1, got {args.copies}")
    torch.set_num_threads(1)
    seeds = [0] if args.quick else list(range(args.seeds))
    results = {}
    with plateau.pool() as workers:
        for task in args.tasks:
            results[task] = bench(task, seeds, args.quick, args.device, workers,
                                  args.physics_threads, args.copies)
            print(plateau.summary(task, results[task]["plateau"]), flush=True)
            print(json.dumps(results[task]["ratios"], default=float), flush=True)
    print(json.dumps({"benchmark": "inner_loop", "quick": args.quick, "seeds": seeds,
                      "goals": GOALS, "goal_tasks": GOAL_TASKS, "tasks": results},
                     default=float))


if __name__ == "__main__":
    main()

"""The meta-environment's own cost per step, training excluded, at 64 and 512 nodes.

Training is replaced by an instant stand-in (this measures everything else: the designer's
proposal, the sandbox's compile and smoke test (in the reused smoke-test child),
self-verify, partner choice, the SQLite commit, the mask and the observation). The mask,
the observation arrays and a fresh smoke test are also timed on their own, and the step is
reported against its goal (:data:`GOAL_MS`). Usage:
    python benchmarks/meta_env_overhead.py [--sizes 64 512] [--steps 30]
    python benchmarks/meta_env_overhead.py --quick     # 64 nodes, 10 steps
    python benchmarks/meta_env_overhead.py --seeds-per-candidate 4 [--intensify]  # one setting
By default it measures one seed a candidate, 4 seeds, and 4 seeds with racing.
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import zlib

import numpy as np

import agents
import rf_gym
from rf_gym import InlineExecutor
from rf_gym.training import TrainingResult, combine_seeds

GOAL_MS = 5.0
"""The meta-step's goal, training excluded, at up to 512 nodes (every benchmark reads it)."""


def instant_train(job):
    """No training: a score drawn from each job seed (and the code), so the tree grows
    realistically; several seeds are combined as a k-seed training's are."""
    parts = []
    for seed in job.training_seeds:
        rng = np.random.default_rng([seed, zlib.crc32((job.code or "").encode())])
        scaled = float(rng.uniform())
        parts.append(TrainingResult(job.task_name, "program", True, scaled * 1000, scaled,
                                    [scaled * 1000],
                                    {"score": [(1, scaled)], "reward": [(1, 0.1)]}, 1, 0.0,
                                    seed))
    return combine_seeds(parts, lambda score: score / 1000)


def grow(env, agent, n_nodes: int):
    obs, info = env.reset(seed=0)
    while len(env.unwrapped.tree) < n_nodes:
        obs, _, _, _, info = env.step(agent.act(obs, info))
    return obs, info


def time_steps(env, agent, obs, info, steps: int) -> tuple[list[float], dict, dict]:
    """Seconds per ``env.step`` (the agent's choice excluded), and the last obs and info."""
    times = []
    for _ in range(steps):
        action = agent.act(obs, info)
        start = time.perf_counter()
        obs, _, _, _, info = env.step(action)
        times.append(time.perf_counter() - start)
    return times, obs, info


def time_parts(core, steps: int) -> dict[str, float]:
    tree = core.tree
    parts = {}
    start = time.perf_counter()
    for _ in range(steps):
        core.action_mask()
    parts["mask_ms"] = (time.perf_counter() - start) / steps * 1e3
    start = time.perf_counter()
    for _ in range(steps):
        tree.arrays(rf_gym.OPERATOR_INDEX)
    parts["tree_arrays_ms"] = (time.perf_counter() - start) / steps * 1e3
    from rf_gym.reward import compile_reward, sandbox

    codes = [n.code for n in tree.candidates[-steps:]]
    start = time.perf_counter()
    for code in codes:  # each a smoke test in the child: its outcome is not kept yet
        sandbox.forget_smoke_outcomes()
        compile_reward(code, core.task)
    parts["sandbox_compile_and_smoke_ms"] = (time.perf_counter() - start) / len(codes) * 1e3
    return parts


SETTINGS = {"k1": (1, False), "k4": (4, False), "k4_intensify": (4, True)}
"""The settings measured by default: one seed a candidate, 4 seeds, 4 seeds with racing."""


def measure(size: int, steps: int, agent_name: str, seeds: int, intensify: bool) -> dict:
    """The meta-step at ``size`` nodes, median and 90th percentile, with its parts."""
    with tempfile.TemporaryDirectory() as run_dir:
        env = rf_gym.RewardDesignEnv(task="cartpole-swingup", budget=size + steps + 1,
                                     executor=InlineExecutor(instant_train), run_dir=run_dir,
                                     seeds_per_candidate=seeds, intensify=intensify)
        agent = agents.make(agent_name, seed=0)
        obs, info = grow(env, agent, size)
        step_ms = np.array(time_steps(env, agent, obs, info, steps)[0]) * 1e3
        parts = time_parts(env.core, steps)
        env.close()
    return {"step_ms_median": float(np.median(step_ms)),
            "step_ms_p90": float(np.percentile(step_ms, 90)), **parts,
            "ratio_to_goal": float(np.median(step_ms)) / GOAL_MS}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", type=int, default=[64, 512])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--agent", default="mcts")
    parser.add_argument("--quick", action="store_true", help="64 nodes, 10 steps")
    parser.add_argument("--seeds-per-candidate", type=int, default=None,
                        help="measure this one setting instead of the three of SETTINGS")
    parser.add_argument("--intensify", action="store_true")
    args = parser.parse_args()
    if args.quick:
        args.sizes, args.steps = [64], 10
    settings = SETTINGS if args.seeds_per_candidate is None and not args.intensify else {
        "custom": (args.seeds_per_candidate or 1, args.intensify)}
    report = {}
    for name, (seeds, intensify) in settings.items():
        sizes = {}
        for size in args.sizes:
            sizes[size] = measure(size, args.steps, args.agent, seeds, intensify)
            print(f"{name}, {size} nodes: {json.dumps(sizes[size])}", flush=True)
        report[name] = {"seeds_per_candidate": seeds, "intensify": intensify, "sizes": sizes}
    print(json.dumps({"benchmark": "meta_env_overhead", "agent": args.agent,
                      "steps": args.steps, "goal_ms": GOAL_MS, "settings": report}))


if __name__ == "__main__":
    main()

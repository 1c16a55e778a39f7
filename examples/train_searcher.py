"""Train a reward-design searcher by RL on the surrogate meta-environment, and save it.

The searcher is ``sb3_contrib.MaskablePPO`` with the node-sharing policy of
``agents.learned_policy``, on ``rf_gym.rl.FlatActions`` over the surrogate executor (a
meta-step costs milliseconds: no policy is trained inside), one env per training task. The
episode's return is the surrogate's noise-free estimate of the best node's score when the
budget is spent (paid step by step, as it changes): the analogue of the re-evaluated score a
real run reports, so the searcher cannot profit from a lucky draw. The saved file is what
``--agent learned --agent-file`` loads, for ``rf-gym run`` and ``rf-gym compare`` with real
trainings.

    python examples/train_searcher.py                       # ~10 min on 2 cores
    python examples/train_searcher.py --steps 512 --eval-seeds 8 --out /tmp/s.zip

It ends by scoring the saved searcher against the random agent on each training task, on
the surrogate (estimates, not trainings); the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import rf_gym
from rf_gym.rl import FlatActions
from rf_gym.surrogate import SurrogateExecutor

TASKS = ("cartpole-swingup", "reacher-easy", "finger-spin")


class ReEvaluatedReturn(gym.Wrapper):
    """Each step's reward is the change in the surrogate's noise-free estimate of the best
    node, so an episode's return is that estimate when the budget is spent."""

    def reset(self, **kwargs):
        self.last = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        core = self.env.unwrapped.core
        now = core.executor.best_estimate(core.tree, core.task)
        reward, self.last = now - self.last, now
        return obs, reward, terminated, truncated, info


def make_env(task: str, budget: int) -> gym.Env:
    executor = SurrogateExecutor()
    frames = executor.surrogate(task).frames
    env = gym.make(rf_gym.ENV_ID, task=task, budget=budget, executor=executor,
                   frames_per_candidate=frames)
    return FlatActions(ReEvaluatedReturn(env))


def train(tasks, budget: int, steps: int, seed: int, out: Path) -> Path:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.learned_policy import learner

    venv = DummyVecEnv([lambda t=t: make_env(t, budget) for t in tasks])
    model = learner(venv, budget, seed)
    model.learn(total_timesteps=steps)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    venv.close()
    return out


def evaluate(agent: agents.Agent, task: str, budget: int, seeds) -> list[float]:
    """The surrogate's estimate of the best node after a search, one per seed."""
    values = []
    for seed in seeds:
        env = make_env(task, budget).env  # the plain meta-env, as rf-gym run drives it
        obs, info = env.reset(seed=int(seed))
        agent.reset(seed=int(seed))
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            done = terminated or truncated
        core = env.unwrapped.core
        values.append(core.executor.best_estimate(core.tree, core.task))
        env.close()
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--budget", type=int, default=16)
    parser.add_argument("--steps", type=int, default=30_000, help="meta-steps of training")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, default=20)
    parser.add_argument("--against", nargs="*", default=["random"],
                        help="agents to score beside the learned one (e.g. mcts greedy)")
    parser.add_argument("--out", type=Path, default=Path("runs/learned_searcher.zip"))
    args = parser.parse_args()
    start = time.perf_counter()
    path = train(args.tasks, args.budget, args.steps, args.seed, args.out)
    trained_s = time.perf_counter() - start
    print(f"trained {args.steps} meta-steps in {trained_s:.0f} s; saved {path}")
    seeds = range(1000, 1000 + args.eval_seeds)  # not the training episodes' seeds
    report = {"steps": args.steps, "train_seconds": trained_s, "budget": args.budget,
              "path": str(path), "scores": "surrogate estimates, not trainings", "tasks": {}}
    for task in args.tasks:
        row = {}
        for name in ("learned", *args.against):
            agent = agents.make(name, path=path) if name == "learned" else agents.make(name)
            row[name] = float(np.mean(evaluate(agent, task, args.budget, seeds)))
        report["tasks"][task] = row
        print(f"{task}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items()) +
              f" (mean estimated best over {args.eval_seeds} searches)")
    print(json.dumps(report))


if __name__ == "__main__":
    main()

"""Recorded trees: every agent builds exactly the tree it built when the goldens were recorded.

``golden/trees/fake_trees.json``: every agent on every task with the real programmatic
designer and the training test double (``doubles.fake_train``), through both front ends.
``golden/trees/real_trees.json``: every agent on cartpole-swingup with short real PPO
trainings in worker processes, with pinned float kernels (``rf-gym pinned``), so that the
recording holds on any x86-64 machine; with this machine's own kernels, the same search
gives the same tree twice. A refactor must reproduce them exactly; a change that means to
alter behaviour re-records them (``python tests/test_golden_trees.py --record fake``,
``rf-gym pinned -- python tests/test_golden_trees.py --record real``) and says why in its
commit. The training-double trees use no float kernel but this machine's ``libm`` (the same
on every x86-64 machine with FMA), so they run in the test process.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from doubles import fake_train

import agents
import envs
import rf_gym
from rf_gym.training import PPOConfig, numerics

GOLDEN = Path(__file__).parent / "golden" / "trees"
AGENTS = ("mcts", "greedy", "evolutionary", "random")
REAL_PPO = PPOConfig(num_envs=4, frames_per_batch=1024, minibatch_size=256, epochs=4,
                     eval_episodes=2)


def signature(tree: rf_gym.SearchTree) -> list[dict]:
    return [{"id": n.id, "parent": n.parent, "operator": n.operator,
             "partners": list(n.partners), "depth": n.depth, "status": n.status,
             "error": n.error, "score": None if math.isnan(n.score) else n.score,
             "scaled_score": n.scaled_score, "self_verify": n.self_verify, "seed": n.seed,
             "frames": n.frames, "variant": n.variant, "thought": n.thought, "code": n.code}
            for n in tree.nodes]


def parallel_tree(agent: str, task: str, budget: int, seed: int, **options) -> list[dict]:
    env = rf_gym.parallel_env(task=task, slots=8, budget=budget, **options)
    obs, infos = env.reset(seed=seed)
    searcher = agents.make(agent, seed=seed)
    searcher.reset(seed=seed)
    while env.agents:
        first = env.agents[0]
        plan = searcher.plan(obs[first], infos[first], len(env.agents))
        obs, _, _, _, infos = env.step(dict(zip(env.agents, plan, strict=False)))
    out = signature(env.tree)
    env.close()
    return out


def gym_tree(agent: str, task: str, budget: int, seed: int, **options) -> list[dict]:
    env = gym.make(rf_gym.ENV_ID, task=task, budget=budget, **options)
    obs, info = env.reset(seed=seed)
    searcher = agents.make(agent, seed=seed)
    searcher.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(searcher.act(obs, info))
        done = terminated or truncated
    out = signature(env.unwrapped.tree)
    env.close()
    return out


def fake_cases() -> dict[str, tuple]:
    cases = {f"{task}|{agent}|parallel": (parallel_tree, agent, task, 30, 1)
             for task in envs.list_tasks() for agent in AGENTS}
    cases.update({f"walker-walk|{agent}|gym": (gym_tree, agent, "walker-walk", 22, 2)
                  for agent in AGENTS})
    return cases


def run_fake(key: str) -> list[dict]:
    fn, *args = fake_cases()[key]
    return fn(*args, executor=rf_gym.InlineExecutor(train_fn=fake_train))


def run_real(agent: str, budget: int = 14) -> list[dict]:
    return parallel_tree(agent, "cartpole-swingup", budget, 0, frames_per_candidate=1024,
                         ppo=REAL_PPO, workers=2, reproducible=numerics.is_pinned())


IMITATIONS = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2",
              "OPENBLAS_CORETYPE": "Prescott", "NPY_DISABLE_CPU_FEATURES": "X86_V3",
              "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-FMA,-AVX2"}
"""Variables that make this machine's libraries pick other kernels, as another CPU would:
each changes a native training's floats."""


def run_real_pinned(agents: list[str], imitate: bool = False) -> dict[str, list[dict]]:
    """``run_real`` in a process started pinned (``rf-gym pinned``), optionally from an
    environment that imitates another CPU."""
    env = {**os.environ, **(IMITATIONS if imitate else {})}
    command = [sys.executable, "-m", "rf_gym.lab.cli", "pinned", "--", sys.executable,
               __file__, "--print-real", *agents]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600,
                          cwd=Path(__file__).parents[1])
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def _load(name: str) -> dict:
    return json.loads((GOLDEN / name).read_text())


def _assert_same(got: list[dict], want: list[dict]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g == w, f"node {w['id']} differs: " + ", ".join(
            f"{k}: {g[k]!r} != {w[k]!r}" for k in w if g.get(k) != w[k])


@pytest.mark.parametrize("key", sorted(fake_cases()))
def test_tree_with_the_training_double_is_the_recorded_one(key):
    _assert_same(run_fake(key), _load("fake_trees.json")[key])


def test_trees_with_real_pinned_training_are_the_recorded_ones():
    got = run_real_pinned(list(AGENTS))
    for agent in AGENTS:
        _assert_same(got[agent], _load("real_trees.json")[f"cartpole-swingup|{agent}|parallel"])


def test_a_pinned_tree_is_the_same_whatever_cpu_the_environment_imitates():
    got = run_real_pinned(["greedy"], imitate=True)["greedy"]
    _assert_same(got, _load("real_trees.json")["cartpole-swingup|greedy|parallel"])


def test_a_native_tree_is_the_same_twice_on_this_machine():
    first = run_real("mcts", budget=8)
    assert all(n["status"] == "ok" for n in first[1:]), first
    _assert_same(run_real("mcts", budget=8), first)


def record(which: str) -> None:
    """Re-records ``fake`` (in this process, as the test runs them) or ``real`` (pinned),
    with a fresh training cache, as the tests run (the cache's key holds rf_gym's version,
    not its code, so the user's cache may hold trainings of the code before a change)."""
    import tempfile

    os.environ["RF_GYM_CACHE_DIR"] = tempfile.mkdtemp(prefix="rf_gym_record_cache_")
    GOLDEN.mkdir(parents=True, exist_ok=True)
    if which == "fake":
        fake = {key: run_fake(key) for key in sorted(fake_cases())}
        (GOLDEN / "fake_trees.json").write_text(json.dumps(fake, indent=1))
        return
    if not numerics.is_pinned():
        raise SystemExit("record the real trees pinned: rf-gym pinned -- python "
                         "tests/test_golden_trees.py --record real")
    real = {f"cartpole-swingup|{a}|parallel": run_real(a) for a in AGENTS}
    (GOLDEN / "real_trees.json").write_text(json.dumps(real, indent=1))


if __name__ == "__main__" and "--record" in sys.argv:
    record(sys.argv[sys.argv.index("--record") + 1])
elif __name__ == "__main__" and "--print-real" in sys.argv:
    agents_asked = sys.argv[sys.argv.index("--print-real") + 1:]
    print(json.dumps({agent: run_real(agent) for agent in agents_asked}))

"""What pinned float kernels cost, and that they hold: native against pinned, in one run.

Every measurement runs in a fresh process, as a training worker is one, alternately with
this machine's own kernels (``native``) and with ``rf_gym.training.numerics.PINNED_ENV``
(``pinned``), on the same seeds:

1. ``candidate_s``: one candidate's training wall time (its evaluation included, the
   process start not), native reward at the task's default frames; ``pinned_vs_native`` is
   the ratio of the medians;
2. ``identical_under_imitation``: a pinned training started from an environment that makes
   the libraries pick other kernels (as another CPU would: ``IMITATIONS``) gives the same
   curves, bit for bit, as one started from a clean environment; ``native_changes`` says
   the imitation does change a native training (so the check is not empty);
3. ``meta_step_ms``: the meta-environment's own step (``meta_env_overhead.py``, 64 nodes,
   median of 60 steps), native and pinned, for a search process started pinned
   (``rf-gym run --reproducible``);
4. ``worker_start_s``: building a two-worker executor and running one tiny job, forked
   (native) against spawned with pinned kernels;
5. with ``--baseline DIR`` (a checkout of earlier code): ``vs_baseline``, this code's
   candidate (a reward program, so the sandbox's per-call work counts; cartpole-swingup at
   its default frames) and meta-step against the same from DIR, native kernels, alternating.

Usage: python benchmarks/numerics.py [--quick] [--tasks cartpole-swingup ...] [--repeats 3]
       [--baseline DIR]
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
TASKS = ("cartpole-swingup", "cheetah-run", "walker-walk")
IMITATIONS = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2", "OPENBLAS_CORETYPE": "Prescott",
              "NPY_DISABLE_CPU_FEATURES": "X86_V3", "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-FMA"}


EXAMPLE_REWARD = """
def compute_reward(state, action):
    upright_temperature = 0.5
    upright = torch.exp((state["pole_angle_cos"] - 1.0) / upright_temperature)
    centred = torch.exp(-torch.abs(state["cart_position"]))
    effort = -0.01 * (action ** 2).sum(dim=-1)
    return upright * centred + effort, {"upright": upright, "centred": centred,
                                        "effort": effort}
"""
"""The README's example reward (cartpole), with one more term."""


def one_training(task: str, frames: int | None, seed: int, reward: str = "native") -> dict:
    """Runs in the child: one training, its time and a digest of its curves."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    import envs
    from rf_gym.reward import compile_reward
    from rf_gym.training import TrainingPlan, train

    try:
        from rf_gym.training.numerics import mode
    except ImportError:  # a baseline checkout from before pinned kernels existed
        def mode() -> str:
            return "native"

    if reward == "program":
        reward = compile_reward(EXAMPLE_REWARD, envs.make_task(task))
    result = train(task, reward, TrainingPlan(frames=frames, seeds=(seed,)))
    digest = hashlib.sha256(json.dumps(result.curves, sort_keys=True).encode()).hexdigest()
    assert result.ok, result.error
    return {"wall_s": result.wall_time, "score": result.score, "curves": digest[:16],
            "numerics": mode()}


def child(args: list[str], env: dict[str, str]) -> dict:
    done = subprocess.run([sys.executable, __file__, *args], env=env, capture_output=True,
                          text=True, timeout=1800, check=False)
    if done.returncode:
        raise RuntimeError(done.stderr[-2000:])
    return json.loads(done.stdout.splitlines()[-1])


def environments() -> dict[str, dict[str, str]]:
    from rf_gym.training import numerics

    return {"native": dict(os.environ), "pinned": numerics.pinned_environ()}


def bench_task(task: str, frames: int | None, repeats: int) -> dict:
    envs_ = environments()
    times: dict[str, list[float]] = {"native": [], "pinned": []}
    digests: dict[str, set[str]] = {"native": set(), "pinned": set()}
    for rep in range(repeats):
        order = ("native", "pinned") if rep % 2 == 0 else ("pinned", "native")
        for mode in order:
            out = child(["--one", task, str(frames or 0), "0"], envs_[mode])
            assert out["numerics"] == mode, out
            times[mode].append(out["wall_s"])
            digests[mode].add(out["curves"])
    imitated = {**os.environ, **IMITATIONS}
    pinned_imitated = child(["--one", task, str(frames or 0), "0"],
                            {**imitated, **_pinned_over(imitated)})
    native_imitated = child(["--one", task, str(frames or 0), "0"], imitated)
    return {
        "candidate_s": {mode: [round(t, 2) for t in ts] for mode, ts in times.items()},
        "pinned_vs_native": statistics.median(times["pinned"]) /
        statistics.median(times["native"]),
        "repeatable": {mode: len(d) == 1 for mode, d in digests.items()},
        "identical_under_imitation": {pinned_imitated["curves"]} == digests["pinned"],
        "native_changes": native_imitated["curves"] not in digests["native"],
    }


def _pinned_over(base: dict[str, str]) -> dict[str, str]:
    from rf_gym.training import numerics

    return numerics.pinned_environ(base)


def meta_step_ms(env: dict[str, str], code: Path = HERE.parent) -> float:
    done = subprocess.run([sys.executable, str(code / "benchmarks" / "meta_env_overhead.py"),
                           "--sizes", "64", "--steps", "60"], env=env, capture_output=True,
                          text=True, timeout=900, check=True)
    return json.loads(done.stdout.splitlines()[-1])["64"]["step_ms_median"]


def meta_step() -> dict:
    out = {mode: meta_step_ms(env) for mode, env in environments().items()}
    out["pinned_vs_native"] = out["pinned"] / out["native"]
    return out


def vs_baseline(baseline: Path, repeats: int, frames: int | None) -> dict:
    """This code against ``baseline``'s, native kernels, alternating, in fresh processes."""
    trees = {"this": dict(os.environ),
             "baseline": {**os.environ, "PYTHONPATH": str(baseline.resolve())}}
    times: dict[str, list[float]] = {name: [] for name in trees}
    steps: dict[str, list[float]] = {name: [] for name in trees}
    scores: dict[str, set[float]] = {name: set() for name in trees}
    for rep in range(repeats):
        for name in (("this", "baseline") if rep % 2 == 0 else ("baseline", "this")):
            out = child(["--one", "cartpole-swingup", str(frames or 0), "0", "program"],
                        trees[name])
            times[name].append(out["wall_s"])
            scores[name].add(out["score"])
            code = HERE.parent if name == "this" else baseline
            steps[name].append(meta_step_ms(trees[name], code))
    median = statistics.median
    return {"candidate_s": {k: [round(t, 2) for t in v] for k, v in times.items()},
            "candidate_this_vs_baseline": median(times["this"]) / median(times["baseline"]),
            "meta_step_ms": {k: [round(t, 2) for t in v] for k, v in steps.items()},
            "meta_step_this_vs_baseline": median(steps["this"]) / median(steps["baseline"]),
            "same_score": scores["this"] == scores["baseline"]}


def worker_start() -> dict:
    from rf_gym.executors.base import TrainJob
    from rf_gym.executors.process_executor import ProcessExecutor
    from rf_gym.training import PPOConfig, TrainingPlan

    cfg = PPOConfig(num_envs=4, frames_per_batch=256, minibatch_size=128, epochs=1,
                    eval_episodes=1)
    job = TrainJob("cartpole-swingup", None, TrainingPlan(256, ppo=cfg), reward_source="native")
    out = {}
    for mode, reproducible in (("native", False), ("pinned", True)):
        start = time.perf_counter()
        with ProcessExecutor(workers=2, reproducible=reproducible) as executor:
            (result,) = executor.run([job])
        assert result.ok, result.error
        out[mode] = round(time.perf_counter() - start, 2)
    return out


def machine() -> dict:
    import platform

    cpu = next((line.split(":", 1)[1].strip() for line in
                Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    return {"platform": platform.platform(), "cpu": cpu, "cores": os.cpu_count()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="cartpole-swingup only, 50,000 frames, 2 repeats (about 2 min)")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path,
                        help="a checkout of earlier code to measure this code against")
    parser.add_argument("--one", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        task, frames, seed, *reward = args.one
        print(json.dumps(one_training(task, int(frames) or None, int(seed), *reward)))
        return
    tasks = ["cartpole-swingup"] if args.quick else args.tasks
    frames = 50_000 if args.quick else None
    repeats = 2 if args.quick else args.repeats
    report = {"command": " ".join(["python", "benchmarks/numerics.py", *sys.argv[1:]]),
              "machine": machine(), "frames": frames or "the task's default",
              "tasks": {}}
    for task in tasks:
        report["tasks"][task] = bench_task(task, frames, repeats)
        print(task, json.dumps(report["tasks"][task]), flush=True)
    report["meta_step_ms"] = meta_step()
    report["worker_start_s"] = worker_start()
    if args.baseline:
        report["vs_baseline"] = vs_baseline(args.baseline, repeats, frames)
        print("vs_baseline", json.dumps(report["vs_baseline"]), flush=True)
    print(json.dumps(report))


if __name__ == "__main__":
    main()

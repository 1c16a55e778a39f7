"""Batched MuJoCo stepping: which library steps B copies of a task fastest, one call per
control step (what PPO needs: the policy acts between two calls).

Candidates, each stepping B copies with random controls and reading ``qpos`` back:
``mujoco.batch.Batch`` (in mujoco >= 3.17, the backend rf_gym uses), ``mujoco.rollout``
(a persistent ``Rollout`` thread pool; it carries no warm start between calls), a Python loop
of ``mj_step`` over B ``MjData``, and ``mjbatch`` if it is importable (it pins mujoco 3.14,
so it needs a separate environment: run this script there too). The reference is one
dm-control ``env.step`` in a loop (when dm-control is installed). Models are read from
dm-control's suite XML files, so this script needs only ``mujoco`` to run.

Usage: python benchmarks/physics_backends.py [--copies 64 256] [--threads 1 2] [--quick]
The last line is one JSON object (control steps per second).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import mujoco
import numpy as np

TASKS = {"cartpole-swingup": ("cartpole", 1), "cheetah-run": ("cheetah", 1),
         "walker-walk": ("walker", 10)}
"""Task -> (suite XML, substeps per control step)."""


def suite_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    import dm_control.suite

    return Path(dm_control.suite.__file__).parent


def rate(fn, steps: int, copies: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    return steps * copies / (time.perf_counter() - start)


def measure(model, nsub: int, copies: int, threads: int, steps: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1, 1, (copies, model.nu))
    out = {}
    try:
        from mujoco import batch as mjb  # a submodule: not an attribute until imported
    except ImportError:
        mjb = None
    if mjb is not None:
        b = mjb.Batch(model, copies, nthread=threads)
        qpos, bctrl = b.bind("qpos"), b.bind("ctrl")

        def batch_step():
            bctrl[:] = ctrl
            b.step(nstep=nsub)
            qpos.copy()
        out["mujoco.batch"] = rate(batch_step, steps, copies)
    from mujoco import rollout

    datas = [mujoco.MjData(model) for _ in range(max(threads, 1))]
    state0 = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, datas[0], state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    states = np.tile(state0, (copies, 1))
    control = np.repeat(ctrl[:, None], nsub, axis=1)
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        def rollout_step():
            nonlocal states
            st, _ = pool.rollout(model, datas if threads > 1 else datas[0], states, control)
            states = st[:, -1]
        out["mujoco.rollout"] = rate(rollout_step, steps, copies)
    loop = [mujoco.MjData(model) for _ in range(copies)]

    def loop_step():
        for d, u in zip(loop, ctrl, strict=True):
            d.ctrl[:] = u
            mujoco.mj_step(model, d, nsub)
        np.stack([d.qpos for d in loop])
    out["python loop of mj_step"] = rate(loop_step, max(steps // 4, 5), copies)
    try:
        import mjbatch
    except ImportError:
        pass
    else:
        mb = mjbatch.Batch(model, num_sims=copies)
        mqpos, mctrl = mb.bind("qpos"), mb.bind("ctrl")

        def mjbatch_step():
            mctrl[:] = ctrl
            mb.step(nstep=nsub)
            mqpos.copy()
        out["mjbatch"] = rate(mjbatch_step, steps, copies)
    return out


def dm_control_rate(task: str, steps: int) -> float | None:
    try:
        from dm_control import suite
    except ImportError:
        return None
    env = suite.load(*task.split("-"), task_kwargs={"random": 0})
    spec = env.action_spec()
    actions = np.random.default_rng(0).uniform(spec.minimum, spec.maximum, (steps, *spec.shape))
    env.reset()
    start = time.perf_counter()
    for a in actions:
        if env.step(a).last():
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", nargs="+", type=int, default=[64, 256])
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--suite-dir", help="dm-control's suite folder (default: installed)")
    parser.add_argument("--quick", action="store_true", help="64 copies, 1 thread, 60 steps")
    args = parser.parse_args()
    if args.quick:
        args.copies, args.threads, args.steps = [64], [1], 60
    os.environ.setdefault("MUJOCO_GL", "disable")
    folder = suite_dir(args.suite_dir)
    report: dict = {"mujoco": mujoco.__version__}
    for task, (xml, nsub) in TASKS.items():
        model = mujoco.MjModel.from_xml_path(str(folder / f"{xml}.xml"))
        entry: dict = {"dm_control_env_step": dm_control_rate(task, 4 * args.steps)}
        for copies in args.copies:
            for threads in args.threads:
                rates = measure(model, nsub, copies, threads, args.steps)
                entry[f"B={copies} threads={threads}"] = rates
                ref = entry["dm_control_env_step"]
                shown = ", ".join(f"{k} {v:,.0f}/s" + (f" ({v / ref:.1f}x)" if ref else "")
                                  for k, v in rates.items())
                print(f"{task} B={copies} threads={threads}: {shown}", flush=True)
        report[task] = entry
    print(json.dumps(report))


if __name__ == "__main__":
    main()

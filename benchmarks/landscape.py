"""The search landscape: whether refining a reward carries information a searcher can use.

Per task, four arms run on the same search seeds, budget, frames and seeds per candidate, with
the default offline designer, under the ``controlled`` profile:

* ``best_first``, ``worst_first``, ``init_only``: the calibration searchers
  (``agents/calibration.py``: two inits, then the best or the worst trained candidate
  refined with mutation, crossover, path reasoning and different thought in turn; or inits
  only);
* ``no_feedback``: ``best_first`` with the feedback hidden: the designer's ``use_feedback``
  off and the feedback text shows no curves, statistics or tips.

Every candidate trains on :data:`SEEDS_PER_CANDIDATE` seeds in one job (the seeds every
candidate of the search shares), so a node's score is a mean over seeds; each run's best is
re-evaluated on :data:`REEVAL_SEEDS` fresh seeds (``rf-gym reeval``'s), and the native
reward trains on the same fresh seeds at the same frames as the reference. From these:

* ``heritability``: per refinement operator, Spearman's rho between a parent's score and the
  mean score of its children by that operator, one point per (parent, operator), over the
  climbers' trees of every seed (``all``: a parent against all its children);
  ``heritability_within_seeds`` the same with every score taken relative to the mean of the
  init-only search on the same training seeds (what a search's seeds share drops out);
* ``gain_over_init``: per operator, a best-first child at step t minus the init-only node at
  step t of the same search seed (the fresh init a search would have drawn there, on the
  same training seeds), mean with rliable's 95% bootstrap interval over those pairs;
* ``p_improvement``: rliable's probability of improvement between arms, over the search
  seeds' re-evaluated bests (per task, and over all tasks under ``aggregate``);
* ``goals``: the targets of a designer whose refinements carry information, each a boolean
  with its figures. A failed candidate counts at the bottom of its task's score range.

It is resumable: each (task, arm, seed) search and each task's native reference is one JSON
file under ``--work``/cells, written when it is done (an interrupted search resumes from its
run folder; every training is kept in the training cache under ``--work``/cache); a rerun
skips what is done. Two searches run at a time (a climber's step waits for its last result).

    python benchmarks/landscape.py                # 3 tasks at their default frames, ~2.5 h
    python benchmarks/landscape.py --quick        # cartpole-swingup, short trainings, ~5 min
    python benchmarks/landscape.py --summarize    # the statistics of what is done

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from agents.calibration import REFINEMENTS  # noqa: E402
from rf_gym.lab import stats  # noqa: E402

TASKS = ("cartpole-swingup", "cheetah-run", "pendulum-swingup")
"""pendulum-swingup is the task where shaping matters most: its score (and its native
reward) is sparse, 1 only near upright, so a reward that pays for swinging up climbs where
the task's own reward gives no gradient; and it is cheap (200,000 frames a candidate)."""
ARMS = {"best_first": ("best-first", True), "worst_first": ("worst-first", True),
        "init_only": ("init-only", True), "no_feedback": ("best-first", False)}
"""Arm -> (agent, designer reads the feedback)."""
PAIRS = (("best_first", "worst_first"), ("best_first", "init_only"),
         ("feedback", "no_feedback"))
"""The probabilities of improvement reported."""
SEEDS = (0, 1, 2, 3)
BUDGET = 10
"""Two inits and two children by each refinement operator a climber search."""
SEEDS_PER_CANDIDATE = 2
REEVAL_SEEDS = 3
QUICK = {"tasks": ["cartpole-swingup"], "seeds": [0, 1], "budget": 6, "frames": 50_000,
         "seeds_per_candidate": 2, "reeval_seeds": 2}
"""--quick: one task, two search seeds, one child per operator, 50,000 frames a training
(pendulum-swingup learns nothing in so few: every score is 0)."""
REPS = stats.REPS  # bootstrap resamples of every interval
GOAL_HERITABILITY, GOAL_TASKS = 0.5, 2
GOAL_P = {"best_first>worst_first": 0.8, "best_first>init_only": 0.7,
          "feedback>no_feedback": 0.7}


# ------------------------------------------------------------------ the statistics
def spearman(x, y) -> float | None:
    """Spearman's rho of two samples (None with fewer than 3 pairs or a constant one)."""
    from scipy.stats import spearmanr

    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    return float(spearmanr(x, y).statistic)


def scores_of(nodes: list[dict], floor: float, offset: float = 0.0) -> dict[int, float]:
    """Node id -> its score minus ``offset`` (a failed node counts ``floor``)."""
    return {n["id"]: (n["score"] if n["ok"] else floor) - offset for n in nodes}


def families(nodes: list[dict], floor: float, offset: float = 0.0
             ) -> list[tuple[str, float, float]]:
    """``(operator, parent score, mean score of its children by it)`` per trained parent
    and refinement operator of one tree, and ``("all", parent, all its children)``."""
    score, ok = scores_of(nodes, floor, offset), {n["id"] for n in nodes if n["ok"]}
    kids: dict[tuple[str, int], list[float]] = {}
    for n in nodes:
        if n["operator"] in REFINEMENTS and n["parent"] in ok:
            for op in (n["operator"], "all"):
                kids.setdefault((op, n["parent"]), []).append(score[n["id"]])
    return [(op, score[p], float(np.mean(v))) for (op, p), v in sorted(kids.items())]


def heritability(trees: list[list[dict]], floor: float, offsets: list[float] | None = None
                 ) -> tuple[dict, dict]:
    """Per operator (and ``all``) Spearman's rho over the families of ``trees``, and the
    number of families behind each."""
    points: dict[str, list[tuple[float, float]]] = {op: [] for op in (*REFINEMENTS, "all")}
    for i, nodes in enumerate(trees):
        for op, parent, kids in families(nodes, floor, offsets[i] if offsets else 0.0):
            points[op].append((parent, kids))
    rho = {op: spearman(*zip(*p, strict=True)) if p else None for op, p in points.items()}
    return rho, {op: len(p) for op, p in points.items()}


def gains(climbs: list[list[dict]], inits: list[list[dict]], floor: float
          ) -> dict[str, list[float]]:
    """Per operator: each child of a climber tree minus the node of the same id in the
    init-only tree of the same seed (``climbs[i]`` and ``inits[i]``)."""
    out: dict[str, list[float]] = {op: [] for op in REFINEMENTS}
    for climb, init in zip(climbs, inits, strict=True):
        fresh = scores_of(init, floor)
        for node_id, value in scores_of(climb, floor).items():
            op = next(n["operator"] for n in climb if n["id"] == node_id)
            if op in out and node_id in fresh:
                out[op].append(value - fresh[node_id])
    return out


def interval(values: list[float]) -> dict:
    """Mean with rliable's 95% bootstrap interval (None bounds with fewer than 2 values)."""
    if len(values) < 2:
        mean = float(values[0]) if values else None
        return {"mean": mean, "lo": None, "hi": None, "n": len(values)}
    mean, lo, hi = stats.aggregates({"x": np.asarray(values, float)[:, None]},
                                    reps=REPS)["x"]["Mean"]
    return {"mean": mean, "lo": lo, "hi": hi, "n": len(values)}


def improvement(a: np.ndarray, b: np.ndarray) -> dict:
    """rliable's P(a > b) with its 95% interval; rows are runs, columns tasks."""
    p, lo, hi = stats.improvement({"a": np.asarray(a, float), "b": np.asarray(b, float)},
                                  reps=REPS)[("a", "b")]
    return {"p": p, "lo": lo, "hi": hi}


def arm_of(name: str) -> str:  # the feedback arm is best-first's
    return "best_first" if name == "feedback" else name


def task_summary(task: str, cells: dict, native: dict | None, seeds: list[int]) -> dict:
    """Every figure of one task from its finished cells (``(arm, seed) -> cell``), on the
    seeds every arm finished."""
    import envs

    spec = envs.make_task(task)
    floor = spec.score_range[0]
    done = [s for s in seeds if all((a, s) in cells for a in ARMS)]
    out: dict = {"frames": next((c["frames"] for c in cells.values()), None),
                 "seeds_complete": done, "native_mean": native and native["mean"],
                 "native_scores": native and native["scores"]}
    if not done:
        return out
    trees = {a: [cells[(a, s)]["nodes"] for s in done] for a in ARMS}
    base = [float(np.mean(list(scores_of(t, floor).values()))) for t in trees["init_only"]]
    climbs = trees["best_first"] + trees["worst_first"]
    out["heritability"], out["heritability_families"] = heritability(climbs, floor)
    out["heritability_within_seeds"], _ = heritability(climbs, floor, base + base)
    out["gain_over_init"] = {op: interval(v) for op, v in
                             gains(trees["best_first"], trees["init_only"], floor).items()}
    best = {a: np.array([[cells[(a, s)]["reeval_mean"]] for s in done]) for a in ARMS}
    out["p_improvement"] = {f"{a}>{b}": improvement(best[arm_of(a)], best[b])
                            for a, b in PAIRS}
    for arm in ARMS:
        out[f"{arm}_reeval_mean"] = float(np.mean(best[arm]))
        out[f"{arm}_search_best_mean"] = float(np.mean(
            [cells[(arm, s)]["search_best"] for s in done]))
    out["reeval_means"] = {a: best[a][:, 0].tolist() for a in ARMS}
    out["failed"] = {a: sum(not n["ok"] for t in trees[a] for n in t) for a in ARMS}
    return out


def goals(tasks: dict[str, dict], aggregate: dict) -> dict:
    """The targets of a designer whose refinements carry information, each met or not."""
    full = {t: r for t, r in tasks.items() if "heritability" in r}
    rho = {t: r["heritability"]["all"] for t, r in full.items()}
    out = {"heritability_ge_0.5_each_task": {
        "met": bool(full) and all(v is not None and v >= GOAL_HERITABILITY
                                  for v in rho.values()), "rho": rho}}
    for op in ("mutation", "crossover", "path_reasoning"):
        lows = {t: r["gain_over_init"][op]["lo"] for t, r in full.items()}
        above = [t for t, lo in lows.items() if lo is not None and lo > 0]
        out[f"{op}_gains_over_init_on_2_tasks"] = {"met": len(above) >= GOAL_TASKS,
                                                   "tasks_above_0": above}
    for pair, least in GOAL_P.items():
        p = aggregate.get("p_improvement", {}).get(pair)
        met = p is not None and p["p"] >= least
        if pair == "best_first>worst_first":
            met = met and p["lo"] > 0.5
        out[pair.replace(">", "_over_")] = {"met": bool(met), "goal": least, **(p or {})}
    pays = {t: {"best_first": r["best_first_reeval_mean"], "init_only":
                r["init_only_reeval_mean"], "native": r["native_mean"]} for t, r in full.items()}
    won = [t for t, v in pays.items() if v["native"] is not None
           and v["best_first"] > v["init_only"] and v["best_first"] >= v["native"]]
    out["refinement_pays_on_2_tasks"] = {"met": len(won) >= GOAL_TASKS, "tasks": won,
                                         "means": pays}
    return out


def aggregate_over_tasks(tasks: dict[str, dict]) -> dict:
    """rliable's probability of improvement over every task, on the seeds every task has."""
    full = [r for r in tasks.values() if r.get("seeds_complete")]
    common = sorted(set.intersection(*(set(r["seeds_complete"]) for r in full))) if full else []
    if not common:
        return {"seeds": []}
    def matrix(arm):  # noqa: E306 - [seeds, tasks]
        return np.array([[r["reeval_means"][arm][r["seeds_complete"].index(s)] for r in full]
                         for s in common])
    return {"seeds": common, "tasks": len(full), "p_improvement": {
        f"{a}>{b}": improvement(matrix(arm_of(a)), matrix(b)) for a, b in PAIRS}}


# ------------------------------------------------------------------ the runs
def cell_path(work: Path, task: str, name: str) -> Path:
    return work / "cells" / task / f"{name}.json"


def _write(path: Path, record: dict) -> dict:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1, default=float))
    return record


def run_cell(job: dict) -> dict:
    """One search (``job``: task, arm, seed and the sizes), its best re-evaluated on fresh
    seeds; its JSON is written when it is done."""
    import torch

    import envs
    from rf_gym.designers import ProgrammaticDesigner
    from rf_gym.lab.runs import RunConfig, run_search
    from rf_gym.search.tree import DB_NAME, SearchTree

    torch.set_num_threads(1)
    work, task, arm, seed = Path(job["work"]), job["task"], job["arm"], job["seed"]
    agent, feedback = ARMS[arm]
    folder = work / "runs" / task / f"{arm}-s{seed}"
    hidden = {} if feedback else {"feedback": dict.fromkeys(("trajectories", "statistics",
                                                             "tips"), False)}
    cfg = RunConfig.of(task=task, agent=agent, seed=seed, budget=job["budget"],
                       frames_per_candidate=job["frames"], seeds_per_candidate=job["k"],
                       profile="controlled", slots=2, workers=1, cache_dir=work / "cache",
                       reeval_seeds=job["reeval_seeds"], run_dir=folder, report=False, **hidden)
    parts = {} if feedback else {"designer": ProgrammaticDesigner(use_feedback=False)}
    start = time.perf_counter()
    summary = run_search(cfg, resume=(folder / DB_NAME).exists(), progress=False, **parts)
    nodes = [{"id": n.id, "parent": n.parent, "operator": n.operator, "ok": n.ok and not
              n.pruned, "score": n.score if n.ok else None, "seed_scores": n.seed_scores}
             for n in SearchTree.load(folder).candidates]
    reeval = summary.get("reevaluation") or {}
    return _write(cell_path(work, task, f"{arm}-s{seed}"), {
        "task": task, "arm": arm, "agent": agent, "feedback": feedback, "seed": seed,
        "budget": job["budget"], "frames": envs.make_task(task).frames(job["frames"]),
        "seeds_per_candidate": job["k"], "reeval_mean": reeval.get("mean", math.nan),
        "reeval_scores": reeval.get("scores", []), "reeval_node": reeval.get("node"),
        "search_best": (summary.get("best") or {}).get("score", math.nan), "nodes": nodes,
        "wall_s": time.perf_counter() - start})


def run_native(job: dict) -> dict:
    """The native reward on the re-evaluation seeds, at the searches' frames, in one job."""
    import torch

    import envs
    from rf_gym.executors.base import TrainJob
    from rf_gym.lab.reeval import eval_seeds
    from rf_gym.meta.config import RuntimeConfig, SearchConfig
    from rf_gym.meta.factories import make_executor
    from rf_gym.training import TrainingPlan

    torch.set_num_threads(1)
    spec, seeds = envs.make_task(job["task"]), eval_seeds(job["reeval_seeds"])
    runtime = RuntimeConfig(workers=1, cache_dir=Path(job["work"]) / "cache")
    start, executor = time.perf_counter(), make_executor(runtime, spec.name, 1)
    try:
        plan = TrainingPlan(spec.frames(job["frames"]), seeds=tuple(seeds),
                            ppo=SearchConfig().ppo)
        result = executor.run([TrainJob(spec, None, plan, reward_source="native")])[0]
    finally:
        executor.close()
    scores = result.seed_scores or [result.score]
    return _write(cell_path(Path(job["work"]), spec.name, "native"), {
        "task": spec.name, "frames": spec.frames(job["frames"]), "seeds": seeds,
        "scores": scores, "mean": float(np.mean(scores)), "ok": result.ok,
        "wall_s": time.perf_counter() - start})


def dispatch(job: dict) -> dict:  # a job of the process pool
    return run_native(job) if job["arm"] == "native" else run_cell(job)


def plan(args) -> list[dict]:
    """The jobs not done yet: the references, then seed by seed each task's init-only search
    (the climbers' first inits are its first nodes, from the training cache) and the rest."""
    base = {"work": str(args.work), "budget": args.budget, "frames": args.frames,
            "k": args.seeds_per_candidate, "reeval_seeds": args.reeval_seeds}
    jobs = [{**base, "task": t, "arm": "native", "seed": None} for t in args.tasks]
    for seed in args.seeds:
        for first in (True, False):
            jobs += [{**base, "task": t, "arm": a, "seed": seed} for t in args.tasks
                     for a in ARMS if (a == "init_only") == first]
    name = lambda j: "native" if j["arm"] == "native" else f"{j['arm']}-s{j['seed']}"  # noqa: E731
    return [j for j in jobs if not cell_path(args.work, j["task"], name(j)).exists()]


def summarize(args) -> dict:
    """The statistics of the finished cells."""
    tasks, done, hours = {}, 0, 0.0
    for task in args.tasks:
        paths = {(a, s): cell_path(args.work, task, f"{a}-s{s}") for a in ARMS for s in args.seeds}
        cells = {key: json.loads(p.read_text()) for key, p in paths.items() if p.exists()}
        path = cell_path(args.work, task, "native")
        native = json.loads(path.read_text()) if path.exists() else None
        done += len(cells) + (native is not None)
        hours += sum(c["wall_s"] for c in cells.values()) / 3600
        tasks[task] = task_summary(task, cells, native, list(args.seeds))
    aggregate = aggregate_over_tasks(tasks)
    return {"benchmark": "landscape", "quick": args.quick, "tasks": tasks,
            "aggregate": aggregate, "goals": goals(tasks, aggregate),
            "arms": {a: {"agent": agent, "feedback": fb} for a, (agent, fb) in ARMS.items()},
            "search_seeds": list(args.seeds), "budget": args.budget,
            "seeds_per_candidate": args.seeds_per_candidate,
            "reeval_seeds": args.reeval_seeds, "profile": "controlled",
            "refinements": list(REFINEMENTS), "cells_done": done,
            "cells_total": len(args.tasks) * (len(ARMS) * len(args.seeds) + 1),
            "search_hours": round(hours, 3),
            "note": QUICK_NOTE if args.quick else "the tasks' default frames per candidate"}


QUICK_NOTE = (f"--quick: {QUICK['tasks'][0]} only, {QUICK['frames']:,} frames a training "
              f"(not the task's default), {len(QUICK['seeds'])} search seeds, budget "
              f"{QUICK['budget']}, {QUICK['reeval_seeds']} fresh seeds: a check of the whole "
              "pipeline, too small for the goals")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("runs/landscape"),
                        help="cells, run folders and the training cache")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--budget", type=int, default=BUDGET)
    parser.add_argument("--frames", type=int, default=None,
                        help="frames a training (default: each task's own)")
    parser.add_argument("--seeds-per-candidate", type=int, default=SEEDS_PER_CANDIDATE)
    parser.add_argument("--reeval-seeds", type=int, default=REEVAL_SEEDS)
    parser.add_argument("--processes", type=int, default=2, help="searches at a time")
    parser.add_argument("--summarize", action="store_true",
                        help="run nothing: the statistics of the cells already done")
    parser.add_argument("--quick", action="store_true", help=QUICK_NOTE.split(": ", 1)[1])
    args = parser.parse_args()
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
        args.work = args.work.with_name(args.work.name + "-quick")
    start = time.perf_counter()
    jobs = [] if args.summarize else plan(args)
    if jobs:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(min(args.processes, len(jobs)), mp.get_context("spawn"),
                                 max_tasks_per_child=1) as pool:  # its workers may fork
            for done in as_completed([pool.submit(dispatch, j) for j in jobs]):
                cell = done.result()
                print(f"{cell['task']} {cell.get('arm', 'native')} s{cell.get('seed', '-')}: "
                      f"{cell.get('reeval_mean', cell.get('mean')):.1f} "
                      f"({cell['wall_s']:.0f} s)", flush=True)
    result = summarize(args)
    from numerics import machine  # benchmarks/numerics.py: platform, CPU model, cores

    result.update(command=" ".join(["python", "benchmarks/landscape.py", *sys.argv[1:]]),
                  machine=machine(), wall_s=round(time.perf_counter() - start, 1))
    print(json.dumps(result, default=float))


if __name__ == "__main__":
    main()

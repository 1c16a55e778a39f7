"""Searchers compared as their papers ran them, with enough seeds to separate them.

Every searcher (``mcts``, ``greedy``, ``evolutionary``, ``random``, ``learned``, and the three
calibration searchers ``best-first``, ``worst-first``, ``init-only`` of ``agents/calibration.py``)
runs its paper profile (``--profile paper``; the calibration searchers and ``random``,
``learned`` have none, so they run ``controlled``) on each task, at equal budget, frames and
run seeds, with the offline programmatic designer and real PPO trainings. Each run's best
reward is re-evaluated on 5 fresh seeds, and that mean is the run's score. The design is
``rf-gym compare``'s: every re-evaluation of a task, and its references (the native reward on
the same fresh seeds, a random policy), trains for one length, the longest any searcher's
profile asks (the task's default frames, as RF-Agent's, Eureka's and REvolve's final
evaluations did), and is scored by one definition (``final`` where the profiles' own differ);
scores are random-normalized (0 a random policy, 1 the native reward at those frames).

It is resumable: each (task, searcher, seed) cell and each task's references is one JSON
file under ``--cells`` (``docs/results/search_efficiency_cells/``, committed), written when
the cell is done (an interrupted cell resumes from its tree under ``--work``), so the table
can be filled over several sittings; seeds run outer-most, so a partial table has every
searcher on the same seeds. A cell records the design it ran (:func:`design`), and one of
another design is refused, never mixed in. The statistics use the seeds every searcher
finished on every task: rliable's IQM, mean and median with stratified-bootstrap 95% CIs,
the probability of improvement of every pair, performance profiles, candidates to reach the
native reward's score, tokens, and how many search seeds a 0.05 difference in scaled score
would need at the measured spread (two-sided 5% test, 80% power).

Usage:
    python benchmarks/search_efficiency.py [--hours 2]      # runs the cells not done yet
    python benchmarks/search_efficiency.py --summarize      # the statistics of those done
    python benchmarks/search_efficiency.py --quick      # 1 task, 2 searchers, budget 8
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import agents
import envs
from rf_gym.lab import stats
from rf_gym.lab.compare import Arm, CompareConfig, SharedExecutor, reeval_frames, reeval_score
from rf_gym.lab.reeval import eval_seeds
from rf_gym.lab.references import References, random_normalized, reference_scores
from rf_gym.lab.runs import run_search
from rf_gym.meta.config import RuntimeConfig
from rf_gym.meta.factories import make_executor
from rf_gym.search.tree import DB_NAME

TASKS = ("cheetah-run", "pendulum-swingup")
"""cheetah-run is the task where the landscape (``docs/landscape.md``) found the most for a
searcher to use (heritability 0.65, mutation and path reasoning above a fresh init);
pendulum-swingup is the landscape's shaping task (a sparse score)."""
AGENTS = ("mcts", "greedy", "evolutionary", "random", "learned",
          "best-first", "worst-first", "init-only")
"""The five searchers, then the calibration rows: a best-first hill climber must beat a
worst-first one where refinements carry information, so their gap tells how far the table
can separate searchers at all."""
FRAMES = 100_000
"""Frames per candidate during a search: the tasks' defaults (700,000 and 200,000) would make
the searches 7 and 2 times as long, beyond the sittings this table is meant to fit in; the
final re-evaluations still train at the defaults (``design``)."""
SCORE = "final"
"""How a search scores its candidates, for every searcher (``--score``, over the paper
profiles' ``peak`` and ``window``): at :data:`FRAMES` a training's ``score`` curve has one
point, the episodes every copy ends together at frame 64,000 of a policy barely trained, the
same for nearly every reward (0.6 for every pendulum-swingup candidate), so ``peak`` and
``window`` would search blind."""
BUDGET = 48
SEEDS = tuple(range(10))
REEVAL_SEEDS = 5
CELLS = Path(__file__).resolve().parents[1] / "docs" / "results" / "search_efficiency_cells"
"""The finished cells, kept with the repository so a later sitting goes on from them."""
DIFFERENCE = 0.1
"""The random-normalized difference (a tenth of what the native reward gains over a random
policy) whose required number of search seeds is reported: the scale the aggregates use, so
that a task whose scores fill little of its range is not held to a difference larger than its
native reward's whole gain."""
Z_ALPHA, Z_POWER = 1.959964, 0.841621  # two-sided 5% test, 80% power
CALIBRATION = ("best-first > worst-first", "best-first > init-only")
"""The calibration pairs: the table separates searchers only where the first's probability of
improvement has its 95% interval above 0.5."""
MIN_SEEDS = 3
"""Fewer complete seeds leave the bootstrap no spread to resample (one seed: an interval of
one point), so no pair is called separated."""


def cell_path(cells: Path, task: str, agent: str, seed: int) -> Path:
    return cells / task / f"{agent}-s{seed}.json"


def compare_config(args, task: str) -> CompareConfig:
    """The comparison this table is: ``rf-gym compare`` with these searchers, seeds, budget
    and frames under ``--profile paper``."""
    return CompareConfig.of(tasks=(task,), agents=tuple(args.agents), seeds=tuple(args.seeds),
                            budget=args.budget, frames_per_candidate=args.frames,
                            profile="paper", score=SCORE, slots=8,
                            reeval_seeds=args.reeval_seeds,
                            workers=args.workers)


def arm(cfg: CompareConfig, agent: str) -> Arm:
    return Arm(agents.label(agent), agent, cfg.lab.agent_kwargs(agent))


def design(args, task: str) -> dict:
    """What a cell of ``task`` must share with every other to enter one table: the search's
    budget and frames, and the re-evaluation's seeds, frames and score."""
    cfg = compare_config(args, task)
    arms = [arm(cfg, a) for a in args.agents]
    return {"budget": args.budget, "frames": args.frames, "search_score": SCORE,
            "reeval_seeds": args.reeval_seeds,
            "reeval_frames": reeval_frames(cfg, arms, task),
            "reeval_score": reeval_score(cfg, arms, task)}


def run_cell(cells: Path, task: str, agent: str, seed: int, args, executor) -> dict:
    """One search, re-evaluated as :func:`design` says; its JSON is written when it is done."""
    cfg, plan = compare_config(args, task), design(args, task)
    run = cfg.run_config(task, arm(cfg, agent), seed, plan["reeval_frames"],
                         plan["reeval_score"]).replace(
        run_dir=args.work / "runs" / task / f"{agent}-s{seed}", report=False)
    folder = run.folder()
    start = time.perf_counter()
    summary = run_search(run, agents.make(agent, seed=seed, **cfg.lab.agent_kwargs(agent)),
                         resume=(folder / DB_NAME).exists(), progress=False, executor=executor)
    reeval = summary.get("reevaluation") or {}
    measured = {"task": task, "agent": agent, "seed": seed, "profile": summary["profile"],
                "score": reeval.get("mean", math.nan),
                "reeval_scores": reeval.get("scores", []),
                "search_best": (summary["best"] or {}).get("score", math.nan),
                "best_scaled_score_curve": summary["best_scaled_score_curve"],
                "candidates": summary["candidates"], "failed": summary["failed"],
                "tokens": summary["tokens"], "wall_s": time.perf_counter() - start}
    cell = {**plan, **measured}
    if len(cell) != len(plan) + len(measured):  # a design key must never hide a measured one
        raise RuntimeError(f"design keys {sorted(plan.keys() & measured.keys())} collide")
    path = cell_path(cells, task, agent, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(cell, indent=1))
    return cell


def check_design(record: dict, plan: dict, path: Path) -> None:
    """Refuses a finished cell or reference of another design than this table's."""
    other = {k: (record.get(k), v) for k, v in plan.items() if record.get(k) != v}
    if other:
        raise SystemExit(f"{path} was run with another design than this table "
                         f"({', '.join(f'{k}={a!r}, here {b!r}' for k, (a, b) in other.items())});"
                         f" give another --cells folder, or move it away to run it again")


def references(cells: Path, task: str, args, executor) -> References:
    """The native reward and a random policy at the re-evaluations' frames, seeds and score."""
    plan = {k: v for k, v in design(args, task).items() if k.startswith("reeval_")}
    path = cells / f"references-{task}.json"
    if path.exists():
        record = json.loads(path.read_text())
        check_design(record.get("design", {}), plan, path)
        return References(**{k: record[k] for k in ("task", "frames", "seeds", "native",
                                                     "sparse", "random", "sparse_is_native")})
    cfg = compare_config(args, task)
    refs = reference_scores(task, plan["reeval_frames"], eval_seeds(args.reeval_seeds),
                            cfg.search.ppo, executor, plan["reeval_score"])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**refs.to_dict(), "design": plan}, indent=1))
    return refs


def record_sitting(cells: Path, args) -> None:
    """Appends where and from which commit this sitting runs to ``sittings.jsonl``."""
    import datetime
    import subprocess

    from numerics import machine  # benchmarks/numerics.py: platform, CPU model, cores

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip()
    cells.mkdir(parents=True, exist_ok=True)
    with (cells / "sittings.jsonl").open("a") as f:
        f.write(json.dumps({"commit": commit, "started": datetime.datetime.now(
            datetime.UTC).isoformat(timespec="seconds"), "machine": machine(),
            "workers": args.workers, "processes": args.processes}) + "\n")


def sittings(cells: Path) -> list[dict]:
    path = cells / "sittings.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def candidates_to(curve: list[float], threshold: float) -> int | None:
    """Candidates until the best scaled score so far reaches ``threshold`` (None: never)."""
    return next((i + 1 for i, v in enumerate(curve) if v >= threshold), None)


def summarize(cells: Path, args, refs: dict[str, References]) -> dict:
    """The statistics of the finished cells (seeds every searcher finished on every task)."""
    found, plans = {}, {t: design(args, t) for t in args.tasks}
    for t, plan in plans.items():
        for a in args.agents:
            for s in args.seeds:
                path = cell_path(cells, t, a, s)
                if path.exists():
                    found[(t, a, s)] = json.loads(path.read_text())
                    check_design(found[(t, a, s)], plan, path)
    complete = [s for s in args.seeds
                if all((t, a, s) in found for t in args.tasks for a in args.agents)]
    out: dict = {"tasks": list(args.tasks), "agents": list(args.agents),
                 "frames": args.frames, "budget": args.budget, "search_score": SCORE,
                 "reeval_seeds": args.reeval_seeds, "seeds_planned": list(args.seeds),
                 "reeval_frames": {t: plan["reeval_frames"] for t, plan in plans.items()},
                 "reeval_score": {t: plan["reeval_score"] for t, plan in plans.items()},
                 "seeds_complete": complete, "cells_done": len(found),
                 "cells_total": len(args.tasks) * len(args.agents) * len(args.seeds),
                 "profiles": sorted({c["profile"] for c in found.values()}),
                 "sittings": sittings(cells),
                 "references": {}, "per_task": [], "cell_hours": round(
                     sum(c["wall_s"] for c in found.values()) / 3600, 2)}
    for task in args.tasks:
        r = refs[task]
        native, random = r.mean("native"), r.mean("random")
        spread = float(np.std(r.native, ddof=1)) if r.native and len(r.native) > 1 else None
        out["references"][task] = {"native_mean": native, "native_std": spread,
                                   "random_mean": random, "native_over_random":
                                   native - random if native is not None else None}
    if not complete:
        return out
    scale = {t: envs.make_task(t).scale_score for t in args.tasks}
    matrix, sigmas = {}, {t: [] for t in args.tasks}
    for agent in args.agents:
        columns = []
        for task in args.tasks:
            runs = [found[(task, agent, s)] for s in complete]
            columns.append([random_normalized(c["score"], refs[task]) for c in runs])
            if len(runs) > 1:
                sigmas[task].append(float(np.std(columns[-1], ddof=1)))
            native_scaled = scale[task](refs[task].mean("native"))
            reach = [candidates_to(c["best_scaled_score_curve"], native_scaled) for c in runs]
            out["per_task"].append({
                "task": task, "agent": agent, "runs": len(runs),
                "score_mean": float(np.mean([c["score"] for c in runs])),
                "score_std": float(np.std([c["score"] for c in runs])),
                "search_best_mean": float(np.mean([c["search_best"] for c in runs])),
                "normalized_mean": float(np.mean(columns[-1])),
                "reached_native": sum(v is not None for v in reach),
                "candidates_to_native_median": _median_reach(reach, args.budget),
                "tokens": int(sum(c["tokens"] for c in runs)),
                "failed": int(sum(c["failed"] for c in runs))})
        matrix[agent] = np.array(columns, dtype=float).T  # [seeds, tasks]
    out["normalized"] = {a: m.tolist() for a, m in matrix.items()}
    out["aggregate"] = stats.aggregates(matrix)
    out["improvement"] = {f"{a} > {b}": v for (a, b), v in stats.improvement(matrix).items()}
    out["ranking"] = sorted(out["aggregate"], key=lambda a: -out["aggregate"][a]["IQM"][0])
    out["calibration"] = {pair: {"p": v[0], "lo": v[1], "hi": v[2], "seeds": len(complete),
                                 "separates": v[1] > 0.5 if len(complete) >= MIN_SEEDS else None}
                          for pair in CALIBRATION if (v := out["improvement"].get(pair))}
    out["seeds_for_difference"] = {}
    for task, values in sigmas.items():
        sigma = float(np.sqrt(np.mean(np.square(values)))) if values else math.nan
        n = 2 * (Z_ALPHA + Z_POWER) ** 2 * sigma ** 2 / DIFFERENCE ** 2
        out["seeds_for_difference"][task] = {"difference": DIFFERENCE,
                                             "pooled_std_normalized": sigma if values else None,
                                             "seeds_per_searcher": math.ceil(n)
                                             if math.isfinite(n) else None}
    return out


def _median_reach(reach: list[int | None], budget: int) -> float | None:
    """The median of the candidates needed, a run that never reached counting as beyond the
    budget (None when fewer than half reached)."""
    values = sorted(v if v is not None else budget + 1 for v in reach)
    median = float(np.median(values))
    return None if median > budget else median


def pending(args) -> list[tuple[str, str, int]]:
    """The cells not done yet, seeds outer-most (a partial table has every searcher on the
    same seeds)."""
    return [(task, agent, seed) for seed in args.seeds for task in args.tasks
            for agent in args.agents if not cell_path(args.cells, task, agent, seed).exists()]


def _report(cell: dict) -> None:
    print(f"{cell['task']} {cell['agent']} s{cell['seed']}: {cell['score']:.1f} "
          f"({cell['wall_s']:.0f} s)", flush=True)


def run_cells(cells: list[tuple[str, str, int]], args, executor) -> None:
    """The cells one after another in this process, none started past ``--hours``."""
    deadline = time.monotonic() + (args.hours or math.inf) * 3600
    for task, agent, seed in cells:
        if time.monotonic() > deadline:
            break
        _report(run_cell(args.cells, task, agent, seed, args, executor))


def _cell_in_process(task: str, agent: str, seed: int, args) -> dict:
    executor = make_executor(RuntimeConfig(workers=args.workers or 1,
                                           cache_dir=args.work / "cache"), task)
    try:
        return run_cell(args.cells, task, agent, seed, args, SharedExecutor(executor))
    finally:
        executor.close()


def run_cells_in_processes(cells: list[tuple[str, str, int]], args) -> None:
    """The cells ``--processes`` at a time, each in a fresh process with its own executor
    (``--workers`` trainings, default 1) over the one training cache; none started past
    ``--hours``. A climber trains one candidate at a time, so one search alone leaves a core
    idle."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    deadline, todo, running = time.monotonic() + (args.hours or math.inf) * 3600, \
        list(cells), set()
    with ProcessPoolExecutor(args.processes, mp.get_context("spawn"),
                             max_tasks_per_child=1) as pool:  # its workers may fork
        while todo or running:
            while todo and len(running) < args.processes and time.monotonic() < deadline:
                running.add(pool.submit(_cell_in_process, *todo.pop(0), args))
            if not running:
                break
            done, running = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                _report(future.result())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=Path, default=CELLS,
                        help="where each finished cell's JSON goes (committed)")
    parser.add_argument("--work", type=Path, default=Path("runs/search_efficiency"),
                        help="run folders of the cells and the training cache")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--agents", nargs="+", default=list(AGENTS))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--budget", type=int, default=BUDGET)
    parser.add_argument("--frames", type=int, default=FRAMES)
    parser.add_argument("--reeval-seeds", type=int, default=REEVAL_SEEDS)
    parser.add_argument("--processes", type=int, default=2,
                        help="cells at a time, each in its own process (1: in this one)")
    parser.add_argument("--workers", type=int, default=None,
                        help="parallel trainings of a cell (default: one per core with "
                        "--processes 1, else 1)")
    parser.add_argument("--hours", type=float, default=None,
                        help="start no new cell after this many hours (the sitting ends)")
    parser.add_argument("--summarize", action="store_true",
                        help="run nothing: the statistics of the cells already done")
    parser.add_argument("--quick", action="store_true", help="1 task, 2 searchers, 2 seeds, "
                        "budget 8, 16,384 frames")
    args = parser.parse_args()
    if args.quick:
        args.tasks, args.agents, args.seeds = ["pendulum-swingup"], ["mcts", "greedy"], [0, 1]
        args.budget, args.frames, args.reeval_seeds = 8, 16_384, 2
        args.cells = args.work = args.work.with_name(args.work.name + "-quick")
    executor = make_executor(RuntimeConfig(workers=args.workers, cache_dir=args.work / "cache"),
                             args.tasks[0])
    shared = SharedExecutor(executor)  # one executor and cache for the references
    if not args.summarize:
        record_sitting(args.cells, args)
    try:
        refs = {task: references(args.cells, task, args, shared) for task in args.tasks}
        if args.processes == 1 and not args.summarize:
            run_cells(pending(args), args, shared)
    finally:
        executor.close()
    if args.processes > 1 and not args.summarize:
        run_cells_in_processes(pending(args), args)
    result = summarize(args.cells, args, refs)
    from numerics import machine

    result["command"] = " ".join(["python", "benchmarks/search_efficiency.py",
                                  *sys.argv[1:]])
    result["machine"] = machine()
    print(json.dumps(result, default=float))


if __name__ == "__main__":
    main()

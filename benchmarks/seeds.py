"""What k seeds per candidate cost and buy, against one seed, in one run.

Per task:

1. ``wall_k4_vs_k1``: one k=4 job over one k=1 job (native reward, the task's default frames,
   one process, one thread), the median of ``--repeats``; ``sequential`` is 4, what four
   one-seed trainings one after another cost. ``parts_s`` says where a k=1 job's time goes
   (collection, updates, evaluation), from the training's own clocks. ``floor`` is the
   physics and gradient work a k-seed job cannot share (``benchmarks/seed_floor.py``), and
   ``floor_k4_vs_k1`` the least a k=4 job could cost against the measured k=1 job.
2. ``noise_k4_vs_k1``: the standard deviation of a candidate's score over ``--evaluations``
   independent evaluations, k=4 against k=1, for the native reward and two programmatic
   rewards. The k=4 evaluations are 4-seed jobs on fresh seeds; the k=1 values are the same
   jobs' seeds taken one by one (each is exactly its one-seed training), so the ratio checks
   that the seeds are independent: 0.5 is what independent seeds give.
3. For each setting (``k1``, ``k4``, ``intensify``: k=1 with racing), searches of the main job
   (``mcts``, programmatic designer) on ``--search-seeds`` seeds, the k=1 search with
   ``--budget`` candidates and the other two stopped at the k=1 search's wall time (equal
   wall time), cache off:
   ``selection_bias`` = search score of the best - its ``--reeval``-fresh-seed mean;
   ``reeval_best_equal_wall`` = the re-evaluated best, mean with a 95% bootstrap CI (rliable);
   ``spearman`` = rank correlation between every node's search score and its fresh-seed
   mean, over the first search seed's nodes, on the first search task.
4. ``stacking``: one ClipPPOLoss minibatch step of 4 members, as 4 losses one after another
   against one loss over a batched-linear ensemble (``torch.baddbmm``), ms per step.
(The meta-environment's own step with k seeds and racing is ``meta_env_overhead.py``'s.)

Usage: python benchmarks/seeds.py [--quick] [--tasks cartpole-swingup cheetah-run ...]
       [--cells DIR] [--skip wall noise searches stacking]
The last line is one JSON object. ``--quick``: cartpole-swingup only, noise and searches at
30k frames a candidate, budget 6, 2 search seeds (the wall ratio stays at default frames).
``--noise-frames`` / ``--search-frames`` shorten the trainings of the other parts.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import envs  # noqa: E402
from rf_gym import ProcessExecutor, RewardDesignEnv, TrainJob  # noqa: E402
from rf_gym.lab.reeval import eval_seeds, reevaluate  # noqa: E402
from rf_gym.training import TrainingPlan, train  # noqa: E402

TASKS = ("cartpole-swingup", "cheetah-run", "walker-walk")
SETTINGS = {"k1": dict(seeds_per_candidate=1), "k4": dict(seeds_per_candidate=4),
            "intensify": dict(seeds_per_candidate=1, intensify=True)}


def programmatic_rewards(task: envs.TaskSpec, n: int) -> list[str]:
    """The programmatic designer's first ``n`` fresh (init) designs for ``task``."""
    from rf_gym.designers import DesignRequest, ProgrammaticDesigner
    from rf_gym.search.seeding import derive_seed
    from rf_gym.search.tree import SearchTree

    designer, tree = ProgrammaticDesigner(), SearchTree(task.name, n + 1)
    return [designer.propose(DesignRequest("init", [tree[0]], task, derive_seed(0, i + 1, 0),
                                           None, i + 1), tree).code for i in range(n)]


CELLS: Path | None = None
"""With ``--cells DIR``: each measurement's JSON is kept there and a rerun skips it (a long
run can be stopped and continued)."""


def cell(name: str, measure, *args) -> dict:
    """``measure(*args)``, or what an earlier run of the same cell kept in ``CELLS``."""
    path = None if CELLS is None else CELLS / f"{name}.json"
    if path is not None and path.is_file():
        return json.loads(path.read_text())
    out = measure(*args)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, default=float))
    return out


def wall(task: str, frames: int | None, repeats: int) -> dict:
    out = {}
    for k in (1, 4):
        times, parts = [], None
        for r in range(repeats):
            tick = time.perf_counter()
            result = train(task, "native",
                           TrainingPlan(frames=frames, seeds=tuple(range(100 * r, 100 * r + k))))
            times.append(time.perf_counter() - tick)
            if k == 1 and parts is None:
                parts = {"train": round(result.train_time, 2),
                         "evaluation_and_setup": round(times[-1] - result.train_time, 2)}
        out[f"k{k}_s"] = round(statistics.median(times), 2)
        if parts:
            out["k1_parts_s"] = parts
    out["wall_k4_vs_k1"] = round(out["k4_s"] / out["k1_s"], 3)
    out["sequential"] = 4.0
    from seed_floor import floor  # benchmarks/seed_floor.py: the work that grows with k
    out["floor"] = {f"k{k}": floor(task, k, frames) for k in (1, 4)}
    out["floor_k4_vs_k1"] = round(out["floor"]["k4"]["floor_s"] / out["k1_s"], 3)
    return out


def noise(task: envs.TaskSpec, frames: int | None, evaluations: int, workers: int) -> dict:
    rewards = {"native": None}
    if task.has_native_reward is False:
        rewards = {}
    for i, code in enumerate(programmatic_rewards(task, 2)):
        rewards[f"programmatic-{i + 1}"] = code
    out = {}
    with ProcessExecutor(workers=workers) as executor:
        for name, code in rewards.items():
            jobs = [TrainJob(task, code, TrainingPlan(task.frames(frames),
                                                      tuple(range(1000 + 4 * e, 1004 + 4 * e))),
                             reward_source="program" if code else "native")
                    for e in range(evaluations)]
            results = executor.run(jobs)
            ok = [r for r in results if r.ok]
            singles = [s for r in ok for s in r.seed_scores]
            means = [r.score for r in ok]
            k1, k4 = float(np.std(singles, ddof=1)), float(np.std(means, ddof=1))
            out[name] = {"k1_std": round(k1, 2), "k4_std": round(k4, 2),
                         "noise_k4_vs_k1": round(k4 / k1, 3) if k1 else None,
                         "evaluations": len(ok)}
    ratios = [v["noise_k4_vs_k1"] for v in out.values() if v["noise_k4_vs_k1"]]
    return {"rewards": out, "noise_k4_vs_k1": round(float(np.mean(ratios)), 3)}


def search(task: str, setting: str, seed: int, budget: int, frames: int | None,
           wall_limit: float | None, workers: int, reeval: int, all_nodes: bool) -> dict:
    import agents
    options = SETTINGS[setting]
    executor = ProcessExecutor(workers=workers)
    env = RewardDesignEnv(task=task, budget=budget if wall_limit is None else 4 * budget,
                          frames_per_candidate=frames, executor=executor, **options)
    agent = agents.make("mcts", seed=seed)
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    start, done = time.perf_counter(), False
    while not done:
        obs, _, term, trunc, info = env.step(agent.act(obs, info))
        done = term or trunc or (wall_limit is not None and
                                 time.perf_counter() - start >= wall_limit)
    seconds = time.perf_counter() - start
    core = env.unwrapped.core
    tree, best = core.tree, core.tree.best()
    out = {"wall_s": round(seconds, 1), "nodes": len(tree) - 1,
           "trainings": sum(len(n.seeds) for n in tree.candidates if n.ok)}
    if best is not None:
        fresh = reevaluate(tree, core.task, best.id, core.frames_per_candidate, core.config.ppo,
                           eval_seeds(reeval), executor)
        out.update(best=best.id, search_score=best.score, reeval=fresh.mean,
                   reeval_scaled=fresh.scaled_mean, reeval_scores=fresh.scores,
                   selection_bias=best.score - fresh.mean)
    if all_nodes:
        from scipy.stats import spearmanr
        pairs = []
        for node in tree.ok_candidates():
            fresh = reevaluate(tree, core.task, node.id, core.frames_per_candidate,
                               core.config.ppo, eval_seeds(reeval), executor)
            pairs.append((node.score, fresh.mean))
        if len(pairs) >= 3:
            out["spearman"] = float(spearmanr(*zip(*pairs, strict=True)).statistic)
            out["spearman_nodes"] = len(pairs)
    env.close()
    return out


def searches(task: str, seeds: list[int], budget: int, frames: int | None, workers: int,
             reeval: int, spearman: bool = True) -> dict:
    from rf_gym.lab import stats
    runs: dict[str, list[dict]] = {s: [] for s in SETTINGS}
    for seed in seeds:
        tag = f"search-{task}-b{budget}-f{frames}-s{seed}"
        first = cell(f"{tag}-k1", search, task, "k1", seed, budget, frames, None, workers,
                     reeval, spearman and seed == seeds[0])
        runs["k1"].append(first)
        for setting in ("k4", "intensify"):
            runs[setting].append(cell(f"{tag}-{setting}", search, task, setting, seed, budget,
                                      frames, first["wall_s"], workers, reeval,
                                      spearman and seed == seeds[0]))
    out = {}
    scaled = {s: np.array([[r.get("reeval_scaled", 0.0)] for r in rs]) for s, rs in runs.items()}
    agg = stats.aggregates(scaled) if len(seeds) > 1 else {}
    poi = stats.improvement(scaled) if len(seeds) > 1 else {}
    for setting, rs in runs.items():
        biases = [r["selection_bias"] for r in rs if "selection_bias" in r]
        entry = {"selection_bias": round(float(np.mean(biases)), 2) if biases else None,
                 "spearman": rs[0].get("spearman"),
                 "reeval_best_equal_wall": {
                     "mean": round(float(np.mean([r.get("reeval", 0.0) for r in rs])), 2)},
                 "wall_s": [r["wall_s"] for r in rs], "nodes": [r["nodes"] for r in rs],
                 "runs": rs}
        if setting in agg:
            entry["reeval_best_equal_wall"]["scaled_ci"] = {
                "mean": agg[setting]["Mean"], "iqm": agg[setting]["IQM"]}
        if setting != "k1" and (setting, "k1") in poi:
            entry["p_better_than_k1"] = poi[(setting, "k1")]
        out[setting] = entry
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="one task, shorter trainings and searches (under 10 minutes)")
    parser.add_argument("--tasks", nargs="+", default=None,
                        help="tasks of the wall-time ratio (default: three; quick: cartpole)")
    parser.add_argument("--noise-tasks", nargs="+", default=None,
                        help="tasks of the noise ratio (default: cartpole-swingup)")
    parser.add_argument("--search-tasks", nargs="+", default=None,
                        help="tasks of the searches (default: cartpole-swingup, cheetah-run)")
    parser.add_argument("--noise-frames", type=int, default=None,
                        help="frames a noise evaluation's seed trains (default: the task's)")
    parser.add_argument("--search-frames", type=int, default=None,
                        help="frames a search's candidate trains (default: the task's)")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--evaluations", type=int, default=8)
    parser.add_argument("--search-seeds", type=int, default=None)
    parser.add_argument("--budget", type=int, default=16)
    parser.add_argument("--reeval", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--skip", nargs="*", default=[],
                        choices=["wall", "noise", "searches", "stacking"])
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--cells", type=Path, default=None,
                        help="keep each measurement here and skip those already kept")
    args = parser.parse_args(argv)
    global CELLS
    CELLS = args.cells
    quick = args.quick
    tasks = args.tasks or (["cartpole-swingup"] if quick else list(TASKS))
    noise_tasks = args.noise_tasks or ["cartpole-swingup"]
    search_tasks = args.search_tasks or (["cartpole-swingup"] if quick else
                                         ["cartpole-swingup", "cheetah-run"])
    repeats = args.repeats or (1 if quick else 3)
    noise_frames = args.noise_frames or (30_000 if quick else None)
    frames = args.search_frames or (30_000 if quick else None)
    search_seeds = list(range(args.search_seeds or (2 if quick else 5)))
    budget = 6 if quick else args.budget
    sys.path.insert(0, str(HERE))
    from numerics import machine  # benchmarks/numerics.py: platform, CPU model, cores
    from stacking import stacking  # benchmarks/stacking.py: the stacked update measured

    result: dict = {"benchmark": "seeds", "quick": quick,
                    "command": " ".join(["python", "benchmarks/seeds.py", *(argv or
                                                                              sys.argv[1:])]),
                    "machine": machine(), "settings_frames": frames or "the task's default",
                    "noise_frames": noise_frames or "the task's default",
                    "budget": budget, "search_seeds": search_seeds, "tasks": {}}
    if "stacking" not in args.skip:
        result["stacking"] = cell(f"stacking-{40 if quick else 200}", stacking,
                                  40 if quick else 200)
        print(json.dumps({"stacking": result["stacking"]}), flush=True)
    entries: dict[str, dict] = {t: {} for t in dict.fromkeys([*tasks, *noise_tasks,
                                                                 *search_tasks])}
    # phase by phase, the timed ones first: the noise phase times nothing
    for task in tasks if "wall" not in args.skip else []:
        entries[task].update(cell(f"wall-{task}-r{repeats}", wall, task, None, repeats))
        print(json.dumps({task: entries[task]}), flush=True)
    for task in search_tasks if "searches" not in args.skip else []:
        entries[task]["settings"] = searches(task, search_seeds, budget, frames, args.workers,
                                             args.reeval, task == search_tasks[0])
    for task in noise_tasks if "noise" not in args.skip else []:
        noise_entry = cell(f"noise-{task}-f{noise_frames}-e{args.evaluations}", noise,
                           envs.make_task(task), noise_frames, args.evaluations, args.workers)
        entries[task]["noise"] = noise_entry
        entries[task]["noise_k4_vs_k1"] = noise_entry["noise_k4_vs_k1"]
        print(json.dumps({task: noise_entry}), flush=True)
    result["tasks"] = entries
    line = json.dumps(result, default=float)
    if args.out:
        args.out.write_text(line + "\n")
    print(line)
    return result


if __name__ == "__main__":
    main()

"""How good, and how fast, the surrogate executor is.

1. Held-out quality, per task: Spearman's rank correlation between predicted and real scaled
   scores, each training predicted by a model fitted without its run (grouped 5-fold), and
   the mean absolute error, against a baseline that predicts the task's mean; and how often
   the curves copied from other runs' nearest trainings flag a component flat or dominant as
   its real curves do, against always answering the commoner flag.
2. Do the four built-in searchers rank the same on the surrogate as on real trainings? The
   real side is the packaged comparison (``searchers_real.json``: re-evaluated scores of
   real ``rf-gym compare`` runs); the surrogate side reruns the same comparison (same
   agents, seeds, budget and frames) with ``--executor surrogate``.
3. How much the search choices matter on the surrogate: the noise-free estimate of the best
   node after searches of budget 16, for single-operator rules (always that operator, on a
   best-scored node or on any node; init, on the root, its only node: fresh designs only)
   against uniformly random choices, on the same seeds: what a learned searcher could gain
   from such a rule.
4. The cost of one surrogate meta-step (designer, sandbox and bookkeeping included) at 256
   nodes, against the same step with an instant stand-in executor (the surrogate's own
   share is the difference).

    python benchmarks/surrogate.py                  # all tasks, ~3 min
    python benchmarks/surrogate.py --quick          # one task's searchers, MCTS steps only
    python benchmarks/surrogate.py --build-data DIR [DIR ...]  # (re)build the packaged
                                         # data from rf-gym compare folders

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
from meta_env_overhead import GOAL_MS, grow, time_steps  # same folder: run as a script
from scipy.stats import kendalltau

import agents
import envs
import rf_gym
from rf_gym.lab.compare import CompareConfig, compare, run_score
from rf_gym.meta.rl import best_estimates
from rf_gym.surrogate import SurrogateExecutor, collect, fitted, records, surrogate_tasks
from rf_gym.surrogate.model import load_records

REAL = Path(records.__file__).parent / "data" / "searchers_real.json"
AGENTS = ("mcts", "greedy", "evolutionary", "random")


def build_data(folders: list[Path]) -> None:
    """Packages the records and the real searcher scores of compare folders."""
    found = collect(folders)
    print(f"{records.save(found, records.PACKAGED)} records -> {records.PACKAGED}")
    real: dict = {}
    for path in sorted(p for folder in folders for p in folder.rglob("summary.json")):
        summary = json.loads(path.read_text())
        if not summary.get("reevaluation") or summary.get("simulated"):
            continue
        scaled = float(summary["reevaluation"]["scaled_mean"])
        runs = real.setdefault(summary["task"], {}).setdefault(summary["agent"], {})
        runs[str(summary["seed"])] = scaled
        real[summary["task"]].setdefault("_config", {"budget": summary["budget"]})
    REAL.write_text(json.dumps(real, indent=1, sort_keys=True))
    print(f"real searcher scores of {sorted(real)} -> {REAL}")


def held_out() -> dict:
    out = {}
    for task in surrogate_tasks():
        model = fitted(envs.make_task(task))
        real, predicted = model.held_out
        runs = {r.run for r in load_records(str(records.PACKAGED)) if r.task == task}
        out[task] = {"records": model.records, "runs": len(runs),
                     "spearman": model.rank_correlation(),
                     "mae": float(np.mean(np.abs(real - predicted))),
                     "mae_of_the_mean": float(np.mean(np.abs(real - real.mean()))),
                     "copied_curve_flags": model.flag_agreement(),
                     **hidden_quality(model, task)}
        print(f"{task}: {json.dumps(out[task])}", flush=True)
    return out


def hidden_quality(model, task: str) -> dict:
    """Is there code quality the model misses that nearby codes share? The correlation of
    each training's held-out error with that of its nearest training (standardized code
    features) from another run; and the spread of repeated trainings of one code (from
    other seeds), which is the training's own luck."""
    mine = [r for r in load_records(str(records.PACKAGED)) if r.task == task]
    x, y, groups = model.dataset(mine)
    real, predicted = model.held_out
    error = real - predicted
    z = (x - x.mean(0)) / np.where(x.std(0) > 0, x.std(0), 1.0)
    distance = np.sqrt(((z[:, None, :] - z[None, :, :]) ** 2).sum(-1))
    distance[groups[:, None] == groups[None, :]] = np.inf
    nearest = distance.argmin(1)
    repeats: dict[str, list[float]] = {}
    for record in mine:
        repeats.setdefault(record.code, []).append(record.scaled_score)
    spreads = [np.std(v, ddof=1) for v in repeats.values() if len(v) > 1]
    return {"error_sd": float(error.std()), "prediction_sd": float(predicted.std()),
            "nearest_error_corr": float(np.corrcoef(error, error[nearest])[0, 1]),
            "repeated_codes": len(spreads),
            "repeat_sd": float(np.sqrt(np.mean(np.square(spreads)))) if spreads else None}


def searcher_ranks(tasks: list[str], folder: Path) -> dict:
    real_all = json.loads(REAL.read_text())
    out = {}
    for task in tasks:
        real = real_all[task]
        seeds = sorted(int(s) for s in real["mcts"])
        budget = real["_config"]["budget"]
        cfg = CompareConfig.of(tasks=(task,), agents=AGENTS, seeds=tuple(seeds), budget=budget,
                               frames_per_candidate=fitted(envs.make_task(task)).frames,
                               executor="surrogate", references=False, reeval_seeds=3,
                               run_dir=folder / task, cache=False)
        result = compare(cfg, progress=False)
        low, high = envs.make_task(task).score_range
        sur = {a: float(np.mean([(run_score(r) - low) / (high - low) for r in result["runs"]
                                 if r["arm"] == a])) for a in AGENTS}
        rea = {a: float(np.mean(list(real[a].values()))) for a in AGENTS}
        order_real = sorted(AGENTS, key=lambda a: -rea[a])
        order_sur = sorted(AGENTS, key=lambda a: -sur[a])
        out[task] = {"real": rea, "surrogate": sur, "real_order": order_real,
                     "surrogate_order": order_sur, "same_order": order_real == order_sur,
                     "kendall_tau": float(kendalltau([rea[a] for a in AGENTS],
                                                     [sur[a] for a in AGENTS]).statistic),
                     "seeds": len(seeds)}
        print(f"{task}: {json.dumps(out[task])}", flush=True)
    return out


class Rule(agents.RandomAgent):
    """A fixed search rule: always ``operator`` on a best-scored node (``on_best``) or on
    any node; the random agent's uniform choice when it is None or not legal."""

    name = "rule"

    def __init__(self, seed: int | None = 0, operator: int | None = None,
                 on_best: bool = False) -> None:
        super().__init__(seed)
        self.operator, self.on_best = operator, on_best

    def plan(self, obs, info, slots: int) -> list:
        mask = obs["action_mask"]
        if self.operator is None or not mask[self.operator].any():
            return super().plan(obs, info, 1)
        legal = np.flatnonzero(mask[self.operator])
        if self.on_best:
            score = np.where(obs["status"][legal] > 0, obs["score"][legal], -np.inf)
            legal = legal[score >= score.max()]
        rng = self.rng(info["tree"])
        return [agents.make_action(self.operator, int(rng.choice(legal)), mask.shape[1])]


def rules(tasks: list[str], searches: int) -> dict:
    out = {}
    seeds = range(1000, 1000 + searches)
    for task in tasks:
        random = np.array(best_estimates(agents.RandomAgent(), task, 16, seeds))
        row: dict = {"random": float(random.mean()), "searches": searches}
        for op in rf_gym.OPERATOR_NAMES:
            # init acts on the root only: always init is a best-of-budget of fresh designs
            for on_best in (False,) if op == "init" else (True, False):
                rule = Rule(operator=rf_gym.OPERATOR_INDEX[op], on_best=on_best)
                gain = np.array(best_estimates(rule, task, 16, seeds)) - random
                name = "on the root" if op == "init" else \
                    f"on {'a best' if on_best else 'any'} node"
                row[f"{op} {name}"] = {"gain": float(gain.mean()),
                                       "se": float(gain.std() / np.sqrt(searches))}
        out[task] = row
        print(f"{task}: {json.dumps(row)}", flush=True)
    return out


def instant(job):
    from rf_gym.training import TrainingResult

    return TrainingResult(job.task_name, "program", True, 0.5, 0.5, [0.5], {}, job.frames, 0.0,
                          job.seed)


def step_ms(size: int, steps: int, agent_name: str, rounds: int = 5) -> dict:
    """Median step time with the surrogate and with the instant stand-in, both grown to
    ``size`` nodes, then timed in ``rounds`` alternating rounds (this VM's speed drifts by
    up to 2x within minutes, so both sides see the same drift). ``best_round`` is the
    lowest round median: what the step costs when the machine is not slowed down, the
    reading ``timeit`` recommends."""
    task = "cartpole-swingup"
    frames = fitted(envs.make_task(task)).frames
    sides = {}
    for label, executor in (("surrogate", SurrogateExecutor()),
                            ("instant", rf_gym.InlineExecutor(instant))):
        env = rf_gym.RewardDesignEnv(task=task, budget=size + steps + 1, executor=executor,
                                     frames_per_candidate=frames)
        agent = agents.make(agent_name, seed=0)
        agent.reset(seed=0)
        obs, info = grow(env, agent, size)
        sides[label] = {"env": env, "agent": agent, "obs": obs, "info": info, "times": [],
                        "rounds": []}
    for _ in range(rounds):
        for side in sides.values():
            timed, side["obs"], side["info"] = time_steps(
                side["env"], side["agent"], side["obs"], side["info"], max(1, steps // rounds))
            side["times"] += timed
            side["rounds"].append(float(np.median(timed)))
    out = {}
    for label, side in sides.items():
        side["env"].close()
        out[f"{label}_step_ms_median"] = float(np.median(side["times"]) * 1e3)
        out[f"{label}_step_ms_p90"] = float(np.percentile(side["times"], 90) * 1e3)
        out[f"{label}_step_ms_best_round"] = float(min(side["rounds"]) * 1e3)
    out["surrogate_share_ms"] = out["surrogate_step_ms_median"] - out["instant_step_ms_median"]
    out["goal_ms"] = GOAL_MS
    out["ratio_to_goal"] = out["surrogate_step_ms_median"] / GOAL_MS
    out["best_round_ratio_to_goal"] = out["surrogate_step_ms_best_round"] / GOAL_MS
    print(f"{agent_name} at {size} nodes: {json.dumps(out)}", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--build-data", type=Path, nargs="+", default=None,
                        help="rf-gym compare folders to package the records of")
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--searches", type=int, default=40,
                        help="searches per rule and task in the rules comparison")
    args = parser.parse_args()
    if args.build_data is not None:
        build_data(args.build_data)
        return
    real_tasks = sorted(t for t in json.loads(REAL.read_text()) if t in surrogate_tasks())
    report = {"held_out": held_out()}
    with tempfile.TemporaryDirectory() as folder:
        tasks = real_tasks[:1] if args.quick else real_tasks
        report["searchers"] = searcher_ranks(tasks, Path(folder))
    report["rules"] = rules(real_tasks[:1] if args.quick else real_tasks,
                            8 if args.quick else args.searches)
    report["step"] = {a: step_ms(args.size, args.steps, a)
                      for a in (("mcts",) if args.quick else ("mcts", "greedy", "random"))}
    print(json.dumps(report))


if __name__ == "__main__":
    main()

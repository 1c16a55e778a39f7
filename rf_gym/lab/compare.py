"""Comparing searchers (or variants of one): the same tasks, designer, budget and seeds.

Every (task, arm, seed) is one run; each run's best reward is re-evaluated on fresh seeds,
and that mean is the run's score. Every re-evaluation of a task trains for the same frames
(:func:`reeval_frames`: the task's default where any arm's profile re-evaluates at it, as a
paper profile does, else the searches') and is scored by one definition (:func:`reeval_score`:
the arms' own where they share one, else ``final``); the references (native, sparse, random
policy) are trained at those frames and seeds and scored so, through the same cached
executor. The comparison folder gets:

- ``results.json``: every run's summary, the references, the frames of each task's
  re-evaluations, the tables, the training cache's hit rate and the seconds it saved;
- ``per_task.{md,csv}``: per task and arm, the re-evaluated score (mean ± std over seeds),
  the searches' own (single-seed, biased) best, random- and human-normalized scores;
- ``aggregate.{md,csv}`` and ``improvement.{md,csv}``: rliable's IQM, mean and median of the
  random-normalized scores with stratified-bootstrap 95% CIs over seeds and tasks, and the
  probability of improvement between every pair of arms;
- ``curves.png`` (best scaled score against candidates), ``intervals.png``,
  ``profiles.png`` (performance profiles).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import agents
import envs
from rf_gym.executors.base import ExecutorWrapper
from rf_gym.lab import folders, stats
from rf_gym.lab.plots import plot_curves
from rf_gym.lab.reeval import eval_seeds, profile_frames
from rf_gym.lab.references import (
    HUMAN_NORMALIZED,
    RANDOM_NORMALIZED,
    References,
    human_normalized,
    random_normalized,
    reference_scores,
)
from rf_gym.lab.runs import (
    LabOptions,
    RunConfig,
    check_designer,
    executor_or_error,
    run_search,
)
from rf_gym.meta.config import ConfigError, RuntimeConfig, SearchConfig
from rf_gym.meta.factories import check_surrogate_tasks, default_workers
from rf_gym.meta.options import Composite, Flag
from rf_gym.training import jsonio

DEFAULT_FOLDER = Path("runs/compare")


@dataclasses.dataclass(frozen=True)
class Arm:
    """One side of a comparison: a searcher, with agent arguments and search options of its
    own (an ablation's variant)."""

    label: str
    agent: str
    agent_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class CompareConfig(Composite):
    """Several searchers on several tasks, with equal budgets, designer and seeds; the search
    options apply to every run, and ``run_dir`` is the comparison's folder."""

    tasks: Flag[tuple[str, ...]] = ()
    """Tasks to compare on (default: --task alone)."""
    agents: Flag[tuple[str, ...]] = ("mcts", "greedy", "evolutionary", "random")
    """Searchers to compare."""
    seeds: Flag[tuple[int, ...]] = (0, 1, 2, 3, 4)
    """Run seeds, the same for every searcher."""
    references: Flag[bool] = True
    """Train the native- and sparse-reward references and score a random policy (never with
    the surrogate executor: its references would be predictions too)."""
    search: SearchConfig = dataclasses.field(default_factory=SearchConfig)
    """What each search is: it changes the result."""
    runtime: RuntimeConfig = dataclasses.field(default_factory=RuntimeConfig)
    """Where and how they run: it changes no result."""
    lab: LabOptions = dataclasses.field(default_factory=LabOptions)
    """The lab's: slots, the final re-evaluation, the run folders."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if any(not isinstance(s, int) or s < 0 for s in self.seeds) or not self.seeds:
            raise ConfigError(f"invalid option seeds={self.seeds!r}: must be integers >= 0")
        self.lab.check_searchers(self.searchers())

    def searchers(self) -> tuple[str, ...]:
        return self.agents

    def folder(self) -> Path:
        """The comparison folder: ``run_dir``, or ``runs/compare``."""
        return self.runtime.run_dir or DEFAULT_FOLDER

    def task_list(self) -> tuple[str, ...]:
        return self.tasks or (self.search.task,)

    def run_config(self, task: str, arm: Arm, seed: int, reeval_frames: int | None = None,
                   reeval_score: str | None = None) -> RunConfig:
        """The config of one of the comparison's runs (its re-evaluation trains for
        ``reeval_frames`` and is scored by ``reeval_score``; None: as its profile says)."""
        return RunConfig.of(
            search=self.search, runtime=self.runtime, lab=self.lab, agent=arm.agent,
            seed=seed, reeval_frames=reeval_frames, reeval_score=reeval_score, task=task,
            run_dir=self.folder() / task / f"{arm.label}-s{seed}", **arm.overrides)


CompareConfig.NESTED = RunConfig.NESTED


def reeval_frames(cfg: CompareConfig, arms: Sequence[Arm], task: str) -> int:
    """The frames every run's re-evaluation on ``task`` and its references train for: the
    longest any arm's own would be (:func:`~rf_gym.lab.reeval.profile_frames` of its
    profile and frames: under ``--profile paper`` the task's default for mcts, greedy and
    evolutionary, the search's for the others), one length for all so that their scores
    compare; with re-evaluation off, the searches' own frames (a run's score is then its
    search's best)."""
    spec, lengths = envs.make_task(task), []
    for arm in arms:
        run = cfg.run_config(task, arm, cfg.seeds[0])
        rule = run.search_config().search_profile.reeval_frames if cfg.lab.reeval_seeds \
            else "search"
        lengths.append(profile_frames(rule, spec, spec.frames(run.search.frames_per_candidate)))
    return max(lengths)


def reeval_score(cfg: CompareConfig, arms: Sequence[Arm], task: str) -> str:
    """How every run's re-evaluation on ``task`` and its references are scored: the arms'
    own definition where they share one (every arm under one paper's profile), else
    ``final``, so that arms searched under different papers' scores are compared on one."""
    kinds = {cfg.run_config(task, arm, cfg.seeds[0]).search_config().score_kind
             for arm in arms}
    return kinds.pop() if len(kinds) == 1 else "final"


class SharedExecutor(ExecutorWrapper):
    """Shares one executor (and its cache) across the runs of a comparison: closing it
    leaves the inner one open."""

    def close(self) -> None:
        pass


def compare(cfg: CompareConfig, arms: Sequence[Arm] | None = None, progress: bool = True,
            on_warning: Callable[[str], None] | None = None, **parts: Any) -> dict[str, Any]:
    """Runs every (task, arm, seed), the references, the statistics; writes the folder.
    ``on_warning`` is told, once the options are checked, of what each run's
    :meth:`RunConfig.warnings` finds (a budget that leaves the searchers no part, a score
    that cannot tell candidates apart), each warning once."""
    arms = list(arms or [Arm(agents.label(a), a, cfg.lab.agent_kwargs(a)) for a in cfg.agents])
    if cfg.folder().exists() and not cfg.folder().is_dir():
        raise ConfigError(f"invalid option run_dir={str(cfg.folder())!r}: not a folder")
    check_designer(cfg.search)
    if not cfg.lab.overwrite:  # refused before any run starts, not half-way through
        for task in cfg.task_list():
            for arm in arms:
                for seed in cfg.seeds:
                    folders.claim(cfg.run_config(task, arm, seed).folder(), False, False)
    if cfg.runtime.executor == "surrogate":  # references are real trainings: none here
        check_surrogate_tasks(list(cfg.task_list()))
        cfg = cfg.replace(references=False)
    executor = parts.pop("executor", None) or executor_or_error(
        cfg.runtime, cfg.task_list()[0], default_workers(cfg.lab.slots))
    if on_warning is not None:  # each run's (RunConfig.warnings), each told once
        for warning in dict.fromkeys(w for task in cfg.task_list() for arm in arms
                                     for w in cfg.run_config(task, arm, cfg.seeds[0]).warnings()):
            on_warning(warning)
    shared = SharedExecutor(executor)
    runs: list[dict[str, Any]] = []
    refs: dict[str, References] = {}
    frames = {task: reeval_frames(cfg, arms, task) for task in cfg.task_list()}
    scored = {task: reeval_score(cfg, arms, task) for task in cfg.task_list()}
    try:
        for task in cfg.task_list():
            for arm in arms:
                for seed in cfg.seeds:
                    run_cfg = cfg.run_config(task, arm, seed, frames[task], scored[task])
                    agent = agents.make(arm.agent, seed=seed, **arm.agent_kwargs)
                    summary = run_search(run_cfg, agent, progress=progress, executor=shared,
                                         **parts)
                    runs.append({**summary, "arm": arm.label})
            if cfg.references:
                refs[task] = reference_scores(task, frames[task],
                                              eval_seeds(cfg.lab.reeval_seeds),
                                              cfg.search.ppo, shared, scored[task])
        result = {**summarize(cfg, arms, runs, refs), "reeval_frames": frames,
                  "reeval_score": scored}
        cache = getattr(executor, "cache", None)
        if cache is not None:
            result["training_cache"] = {**dataclasses.asdict(cache.stats),
                                        "hit_rate": cache.stats.hit_rate}
    finally:
        executor.close()
    write(cfg.folder(), result)
    return result


def run_score(summary: Mapping[str, Any]) -> float:
    """A run's score: its re-evaluated mean, else (re-evaluation off) the search's best."""
    reeval = summary.get("reevaluation")
    if reeval:
        return jsonio.number(reeval["mean"])
    best = summary.get("best")
    return float(best["score"]) if best else math.nan


def summarize(cfg: CompareConfig, arms: Sequence[Arm], runs: list[dict],
              refs: Mapping[str, References]) -> dict[str, Any]:
    """Tables and statistics of finished runs."""
    tasks, labels = list(cfg.task_list()), [a.label for a in arms]
    rows, matrix = [], {}
    for label in labels:
        per_task = []
        for task in tasks:
            mine = [r for r in runs if r["arm"] == label and r["task"] == task]
            rows.append(task_row(task, label, mine, refs.get(task)))
            if task in refs:
                per_task.append([random_normalized(run_score(r), refs[task]) for r in mine])
        if per_task and all(v is not None for col in per_task for v in col):
            matrix[label] = np.array(per_task, dtype=float).T  # [seeds, tasks]
    simulated = next((r["simulated"] for r in runs if r.get("simulated")), "")
    out: dict[str, Any] = {"config": cfg.to_flat(), "arms": [dataclasses.asdict(a) for a in arms],
                           "simulated": simulated, "runs": runs, "per_task": rows,
                           "references": {t: r.to_dict() for t, r in refs.items()}}
    if len(matrix) == len(labels) and matrix:
        out["aggregate"] = stats.aggregates(matrix)
        out["improvement"] = {f"{a} > {b}": v for (a, b), v in stats.improvement(matrix).items()}
        out["normalized"] = {k: v.tolist() for k, v in matrix.items()}
    return out


def _mean_std(values: list[float]) -> str:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return "n/a"
    return f"{np.mean(finite):.3g} ± {np.std(finite):.2g}"


def task_row(task: str, label: str, runs: list[dict], refs: References | None) -> dict:
    """One row of the per-task table."""
    scores = [run_score(r) for r in runs]
    search_best = [r["best"]["score"] if r.get("best") else math.nan for r in runs]
    profiles = sorted({r.get("profile", "controlled") for r in runs})
    row = {"task": task, "arm": label, "profile": ", ".join(profiles), "runs": len(runs),
           "re-evaluated score": _mean_std(scores), "search's own best": _mean_std(search_best),
           "failed candidates": sum(r["failed"] for r in runs),
           "tokens": sum(r["tokens"] for r in runs), "cost": round(sum(r["cost"] for r in runs),
                                                                  4)}
    if refs is not None:
        row["random-normalized"] = _mean_std([random_normalized(s, refs) for s in scores])
        hn = [human_normalized(s, refs) for s in scores]
        row["human-normalized"] = _mean_std(hn) if any(v is not None for v in hn) else \
            ("n/a (sparse = native)" if refs.sparse_is_native else "n/a (no native reward)")
    return row


def frames_note(result: Mapping[str, Any]) -> str:
    """What the re-evaluations and the references of each task trained for."""
    if not result.get("reeval_frames"):
        return ""
    trained = [w for w, on in (("every run's re-evaluation", result["config"]["reeval_seeds"]),
                               ("the references", result.get("references"))) if on]
    if not trained:
        return ""
    scored = result.get("reeval_score", {})
    each = "; ".join(f"{task} {n:,}" + (f", scored {scored[task]}" if task in scored else "")
                     for task, n in result["reeval_frames"].items())
    return f"frames of {' and '.join(trained)}, the same for every arm: {each}"


def write(folder: Path, result: dict[str, Any]) -> None:
    """The comparison folder's files (see the module docstring)."""
    folder.mkdir(parents=True, exist_ok=True)
    note = f"NOT TRAINED: {result['simulated']}" if result.get("simulated") else ""
    normalized = (RANDOM_NORMALIZED, HUMAN_NORMALIZED) if result.get("references") else ()
    stats.write_table(result["per_task"], stats.PER_TASK_COLUMNS, folder / "per_task",
                      "\n\n".join(filter(None, (note, frames_note(result), *normalized))))
    if "aggregate" in result:
        stats.write_table(stats.aggregate_rows(result["aggregate"]),
                          ["arm", "IQM", "Mean", "Median"], folder / "aggregate",
                          "\n\n".join(filter(None, (note, RANDOM_NORMALIZED))))
        poi = {tuple(k.split(" > ")): v for k, v in result["improvement"].items()}
        stats.write_table(stats.improvement_rows(poi), ["arm", "over", "P(improvement)"],
                          folder / "improvement", note)
        stats.plot_intervals(result["aggregate"], folder / "intervals.png")
        matrix = {k: np.array(v) for k, v in result["normalized"].items()}
        stats.plot_profiles(matrix, folder / "profiles.png")
    plot_curves(result["runs"], folder / "curves.png", result.get("simulated", ""))
    (folder / "results.json").write_text(jsonio.dumps(result, indent=2, default=str))

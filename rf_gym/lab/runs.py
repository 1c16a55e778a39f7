"""Running a search: an agent on the meta-environment, with a run folder and progress bar.

The run folder holds ``tree.sqlite`` (every finished node, committed as it finishes),
``config.json``, ``candidates/<id>/`` (reward code, feedback, curves) and ``summary.json``.
``run_search(..., resume=True)`` continues a killed run from its tree without redoing
finished candidates.
"""

from __future__ import annotations

import contextlib
import json
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import agents
import envs
from rf_gym.executors.base import Executor
from rf_gym.lab import folders
from rf_gym.lab.finished import keep_finished
from rf_gym.lab.folders import REPORT_NAME, SUMMARY_NAME
from rf_gym.lab.illegal import IllegalTally, legal_actions
from rf_gym.lab.live import LiveView
from rf_gym.lab.policies import keep_policies
from rf_gym.lab.reeval import (
    DEFAULT_SEEDS,
    ReEvaluation,
    eval_seeds,
    record,
    reeval_kind,
    reeval_plan,
    reevaluate,
)
from rf_gym.lab.report import write_report
from rf_gym.lab.run_config import LabOptions, RunConfig, load_config, save_config
from rf_gym.meta.config import ConfigError, EpisodeConfig, RuntimeConfig, SearchConfig
from rf_gym.meta.factories import default_workers, make_designer, make_executor
from rf_gym.meta.parallel_env import RewardDesignParallelEnv
from rf_gym.search.operators import operator
from rf_gym.search.scoring import rescore
from rf_gym.search.tree import Node, SearchTree
from rf_gym.training import TrainingResult, jsonio

__all__ = ["Interrupted", "LabOptions", "RunConfig", "check_designer", "executor_or_error",
           "load_config", "make_env", "reevaluate_run", "run_search", "save_config",
           "write_outputs"]


def make_env(cfg: RunConfig, resume: bool = False, **parts: Any) -> RewardDesignParallelEnv:
    """The parallel front end for ``cfg`` (one slot is the Gymnasium case), on the run
    folder; ``parts`` may give a designer or executor object instead of the configured one."""
    return RewardDesignParallelEnv(cfg.search_config(),
                                   runtime=cfg.runtime.replace(run_dir=cfg.folder()),
                                   episode=EpisodeConfig(resume=resume),
                                   slots=cfg.lab.slots, **parts)


class Interrupted(Exception):
    """Ctrl-C stopped a run; what had finished is in its folder (the nodes, and the
    trainings that finished before their turn to become nodes)."""

    def __init__(self, folder: Path) -> None:
        super().__init__(f"interrupted \N{EM DASH} rf-gym resume --run {folder} continues it")
        self.folder = folder


def run_search(cfg: RunConfig, agent: agents.Agent | None = None, *, resume: bool = False,
               progress: bool = True, on_warning: Callable[[str], None] | None = None,
               **parts: Any) -> dict[str, Any]:
    """Runs ``agent`` (default: the configured one) until the budget is spent, re-evaluates
    the best reward (``reeval_seeds``), writes the run folder and returns its summary.
    ``resume`` continues the folder's tree. ``on_warning`` is told, once the options are
    checked, of what :meth:`RunConfig.warnings` finds (a budget that leaves the searcher
    no part, a score that cannot tell candidates apart).

    Raises:
        Interrupted: Ctrl-C; the run folder holds what had finished, for ``rf-gym resume``.
    """
    agent = agent or cfg.make_agent()
    if parts.get("designer") is None:  # a bad designer option fails before the folder is used
        check_designer(cfg.search)
    inner = parts.pop("executor", None) or executor_or_error(
        cfg.runtime, cfg.search.task, default_workers(cfg.lab.slots))
    try:
        if not resume:
            folders.claim(cfg.folder(), cfg.lab.overwrite)
        save_config(cfg, agent)
    except BaseException:
        inner.close()
        raise
    for warning in cfg.warnings() if on_warning is not None else ():
        on_warning(warning)
    executor = keep_finished(keep_policies(inner, cfg.folder()), cfg.folder(), resume)
    env, tally, start = None, IllegalTally(), time.perf_counter()
    try:
        env = make_env(cfg, resume, executor=executor, **parts)
        _search(cfg, env, agent, tally, progress)
        summary = write_outputs(cfg, env.tree, time.perf_counter() - start,
                                getattr(env.core.designer, "ledger", None), tally)
        _reevaluate_best(cfg, env, summary, progress)
    except KeyboardInterrupt:
        with interrupts_held():
            if env is not None:
                write_outputs(cfg, env.tree, time.perf_counter() - start,
                              getattr(env.core.designer, "ledger", None), tally,
                              interrupted=True)
            _close(env, executor, cfg)
        raise Interrupted(cfg.folder()) from None
    except BaseException:
        _close(env, executor, cfg)
        raise
    _close(env, executor, cfg)
    return summary


def check_designer(search: SearchConfig) -> None:
    """Builds the configured designer once, away from any folder, so that a bad designer
    option (an LLM without a model) is refused before a run starts."""
    try:
        make_designer(search)
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"invalid option designer={search.designer!r}: {exc}") from None


def executor_or_error(runtime: RuntimeConfig, task: str, workers: int) -> Executor:
    """The configured executor for a search on ``task``; a training cache folder that
    cannot be made is a bad option."""
    try:
        return make_executor(runtime, task, workers)
    except OSError as exc:
        raise ConfigError(f"invalid option cache_dir={str(runtime.cache_dir)!r}: the training "
                          f"cache cannot be kept there ({exc.strerror or exc})") from None


def _close(env: RewardDesignParallelEnv | None, executor: Executor, cfg: RunConfig) -> None:
    if env is not None:
        env.close()
    else:
        executor.close()
    if cfg.report and (cfg.folder() / SUMMARY_NAME).is_file():
        write_report(cfg.folder())


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """A second Ctrl-C while a stopped run writes what it has is ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _search(cfg: RunConfig, env: RewardDesignParallelEnv, agent: agents.Agent,
            tally: IllegalTally, progress: bool) -> None:
    """The search loop, under its live view: plan, step, observe, until the budget is spent."""
    note = f"report: {cfg.folder() / REPORT_NAME} (rewritten after each step)" \
        if cfg.report else ""
    core = env.core
    view = LiveView(view_title(cfg.agent, cfg.search.task, core.executor), cfg.search.budget,
                    core.lifecycle.plan.frames, note=note,
                    score=scored_as(core.config.score_kind, core.task), enabled=progress)
    with view:
        view.watch(core.executor)
        obs, infos = env.reset(seed=cfg.seed)
        agent.reset(seed=cfg.seed)
        view.settle(len(env.tree) - 1, _best_score(env.tree))
        while env.agents:
            first = env.agents[0]
            plan = agent.plan(obs[first], infos[first], len(env.agents))
            actions = dict(zip(env.agents, plan, strict=False))
            legal = legal_actions(env, actions)
            view.planned({len(env.tree) + i: (f"#{len(env.tree) + i}",
                                              operator(a["operator"]).name)
                          for i, a in enumerate(legal)})
            obs, rewards, terms, truncs, infos = env.step(actions)
            tally.add(infos, actions)
            for name in actions:
                agent.observe(obs[name], rewards[name], terms[name], truncs[name],
                              infos[name])
            view.settle(len(env.tree) - 1, _best_score(env.tree))
            if cfg.report:
                write_report(cfg.folder())


def view_title(agent: str, task: str, executor: Executor) -> str:
    """The live view's label: searcher and task, and that nothing is trained with the
    surrogate."""
    simulated = " (surrogate: predicted, not trained)" if executor.simulated else ""
    return f"{agent} on {task}{simulated}"


def scored_as(kind: str, task: envs.TaskSpec) -> Callable[[TrainingResult], TrainingResult]:
    """A finished training scored by definition ``kind`` on ``task``, as the live view
    shows it (the tree and the re-evaluation score it so too)."""
    return lambda result: rescore(result, kind, task.scale_score)


def _best_score(tree: SearchTree) -> float | None:
    best = tree.best()
    return None if best is None else best.score


def announce_reevaluation(node: int, seeds: int, frames: int, executor: Executor) -> str:
    """What a re-evaluation is about to do, true for every executor."""
    work = (f"{seeds} surrogate predictions, nothing trained" if executor.simulated else
            f"{seeds} trainings of {frames:,} frames")
    return f"re-evaluating the best, node {node}, on {seeds} fresh seeds: {work}"


def _reevaluate_best(cfg: RunConfig, env: RewardDesignParallelEnv, summary: dict[str, Any],
                     progress: bool) -> None:
    """The best node retrained on fresh seeds (``reeval_seeds``), under its own view."""
    best, core = env.tree.best(), env.core
    seeds = cfg.lab.reeval_seeds
    if not seeds or best is None:
        return
    frames = reeval_plan(env.tree, core.task, core.frames_per_candidate, cfg.search.ppo,
                         cfg.reeval_frames)[1].frames
    if progress:
        print(announce_reevaluation(best.id, seeds, frames, core.executor), flush=True)
    view = LiveView(f"re-evaluating node {best.id}", seeds, frames, unit="seeds",
                    columns=("group", "seeds"),
                    score=scored_as(reeval_kind(env.tree, cfg.reeval_score), core.task),
                    enabled=progress)
    with view:
        view.watch(core.executor)
        result = reevaluate(env.tree, core.task, best.id, core.frames_per_candidate,
                            cfg.search.ppo, eval_seeds(seeds), core.executor, view.planned,
                            cfg.reeval_frames, cfg.reeval_score)
    record(cfg.folder(), result, is_best=True)
    summary["reevaluation"] = result.to_dict()
    (cfg.folder() / SUMMARY_NAME).write_text(jsonio.dumps(summary, indent=2))


def write_outputs(cfg: RunConfig, tree: SearchTree, wall_time: float,
                  llm_failures: Mapping[str, int] | None = None,
                  illegal: IllegalTally | None = None, interrupted: bool = False
                  ) -> dict[str, Any]:
    """Per-candidate files and ``summary.json`` (with the designer failure ledger of this
    process's part of the run, when it keeps one, its illegal actions, and whether Ctrl-C
    stopped it)."""
    root = cfg.folder()
    for node in tree.candidates:
        _write_candidate(root / "candidates" / f"{node.id:04d}", node)
    best = tree.best()
    summary = {
        "task": cfg.search.task, "agent": cfg.agent, "seed": cfg.seed,
        "budget": cfg.search.budget, "designer": cfg.search.designer,
        "executor": cfg.runtime.executor,
        "simulated": tree.settings.get("simulated", ""), "candidates": len(tree) - 1,
        "failed": sum(1 for n in tree.candidates if not n.ok),
        "pruned": sum(1 for n in tree.candidates if n.pruned),
        "frames": sum(n.frames * max(len(n.seeds), 1) for n in tree.candidates),
        "seeds_per_candidate": tree.settings.get("seeds_per_candidate", 1),
        "intensify": tree.settings.get("intensify", False),
        "profile": tree.settings.get("profile", {}).get("name", "controlled"),
        "score_kind": tree.score_kind,
        "best": None if best is None else {
            "id": best.id, "score": best.score, "scaled_score": best.scaled_score,
            "seed_scores": best.seed_scores,
            "score_se": best.score_se,
            "operator": best.operator, "thought": best.thought},
        "best_scaled_score_curve": best_so_far(tree),
        "tokens": sum(n.tokens for n in tree.candidates),
        "cost": sum(n.cost for n in tree.candidates),
        "wall_time_this_process": wall_time,
        "llm_failures_this_process": dict(llm_failures or {}),
        "illegal_actions_this_process": (illegal or IllegalTally()).to_dict(),
        "interrupted": interrupted,
        "nodes": [{"id": n.id, "parent": n.parent, "operator": n.operator,
                   "status": n.status, "score": None if not n.ok else n.score,
                   "scaled_score": n.scaled_score} for n in tree.candidates],
    }
    (root / SUMMARY_NAME).write_text(jsonio.dumps(summary, indent=2))
    return summary


def best_so_far(tree: SearchTree) -> list[float]:
    """Best scaled score after each candidate, in node order."""
    out, best = [], 0.0
    for node in tree.candidates:
        if node.ok:
            best = max(best, node.scaled_score)
        out.append(best)
    return out


def _write_candidate(folder: Path, node: Node) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "reward.py").write_text(node.code)
    (folder / "thought.txt").write_text(node.thought)
    (folder / "feedback.txt").write_text(node.feedback)
    (folder / "curves.json").write_text(jsonio.dumps(node.curves))


def reevaluate_run(run_dir: str | Path, executor: Executor, node: int | None = None,
                   seeds: int = DEFAULT_SEEDS) -> ReEvaluation:
    """Re-evaluates a node of a run folder (default: its best) and records it there, in
    ``reeval.json`` and, for the best node, in ``summary.json``."""
    run_dir = Path(run_dir)
    cfg = load_config(run_dir)
    tree = SearchTree.load(run_dir)
    try:
        best = tree.best()
        node_id = node if node is not None else (best.id if best else None)
        if node_id is None:
            raise ValueError(f"{run_dir}: no candidate trained successfully; nothing to "
                             "re-evaluate")
        if not 0 < node_id < len(tree):
            raise ValueError(f"{run_dir}: node {node_id} is not a candidate (the tree has "
                             f"nodes 1..{len(tree) - 1})")
        task = envs.make_task(cfg.search.task)
        frames = task.frames(cfg.search.frames_per_candidate)
        result = reevaluate(tree, task, node_id, frames, cfg.search.ppo, eval_seeds(seeds),
                            executor, fixed_frames=cfg.reeval_frames, kind=cfg.reeval_score)
    finally:
        tree.close()
    record(run_dir, result, is_best=best is not None and node_id == best.id)
    summary_path = run_dir / SUMMARY_NAME
    if summary_path.is_file() and best is not None and node_id == best.id:
        summary = json.loads(summary_path.read_text())
        summary["reevaluation"] = result.to_dict()
        summary_path.write_text(jsonio.dumps(summary, indent=2))
    return result

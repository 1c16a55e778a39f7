"""Running a search: an agent on the meta-environment, with a run folder and progress bar.

The run folder holds ``tree.sqlite`` (every finished node, committed as it finishes),
``config.json``, ``candidates/<id>/`` (reward code, feedback, curves) and ``summary.json``.
``resume=True`` continues a killed run from its tree without redoing finished candidates.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from rf_gym.parallel_env import RewardDesignParallelEnv
from rf_gym.training import FeedbackOptions
from rf_gym.tree import Node, SearchTree

CONFIG_NAME = "config.json"
SUMMARY_NAME = "summary.json"


@dataclasses.dataclass
class RunConfig:
    """One search run."""

    task: str = "cartpole-swingup"
    """Inner task."""
    agent: str = "mcts"
    """Searcher name (see `rf-gym agents`)."""
    budget: int = 16
    """Candidates to train."""
    seed: int = 0
    """Run seed: the tree, every candidate's training seed and the agent's choices follow."""
    frames: int | None = None
    """Training frames per candidate (default: the task's)."""
    workers: int | None = None
    """Parallel trainings (default: the number of cores)."""
    slots: int = 8
    """Expansion slots acting at once (MCTS sends its 8-child expansion together)."""
    designer: str = "programmatic"
    """`programmatic` (offline) or `llm`."""
    llm_base_url: str | None = None
    """OpenAI-compatible endpoint for `--designer llm` (or OPENAI_BASE_URL)."""
    llm_model: str | None = None
    """Model name for `--designer llm` (or RF_GYM_LLM_MODEL)."""
    out: Path | None = None
    """Run folder (default: runs/<task>-<agent>-s<seed>)."""
    self_verify: bool = True
    """Ask the designer to rate each candidate before training (ablation: --no-self-verify)."""
    thought_align: bool = True
    """Ask the designer to realign thoughts after training (ablation: --no-thought-align)."""
    feedback_trajectories: bool = True
    """Feedback shows values at evenly spaced points of training."""
    feedback_statistics: bool = True
    """Feedback shows max, mean and min."""
    feedback_tips: bool = True
    """Feedback ends with the analysis tips."""
    operators: tuple[str, ...] = ()
    """MCTS ablation: the operators its expansion may use (default: all)."""

    def run_dir(self) -> Path:
        return self.out or Path("runs") / f"{self.task}-{self.agent}-s{self.seed}"

    def agent_kwargs(self) -> dict[str, Any]:
        """Agent arguments this config sets (the MCTS operator subset)."""
        return {"operators": tuple(self.operators)} if self.operators else {}

    def feedback(self) -> FeedbackOptions:
        return FeedbackOptions(self.feedback_trajectories, self.feedback_statistics,
                               self.feedback_tips)

    def designer_kwargs(self) -> dict[str, Any]:
        if self.designer != "llm":
            return {}
        return {"base_url": self.llm_base_url, "model": self.llm_model,
                "cache_dir": str(self.run_dir() / "llm_cache")}


def save_config(cfg: RunConfig) -> None:
    path = cfg.run_dir()
    path.mkdir(parents=True, exist_ok=True)
    record = {k: (str(v) if isinstance(v, Path) else v) for k, v in
              dataclasses.asdict(cfg).items()}
    (path / CONFIG_NAME).write_text(json.dumps(record, indent=2))


def load_config(run_dir: str | Path) -> RunConfig:
    """The config a run folder was started with."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not an rf_gym run folder (no {CONFIG_NAME})")
    record = json.loads(path.read_text())
    record["out"] = Path(record["out"]) if record.get("out") else Path(run_dir)
    record["operators"] = tuple(record.get("operators", ()))
    return RunConfig(**record)


def make_env(cfg: RunConfig, resume: bool = False, **kwargs: Any) -> RewardDesignParallelEnv:
    """The parallel front end for ``cfg`` (one slot is the Gymnasium case)."""
    return RewardDesignParallelEnv(
        task=cfg.task, designer=cfg.designer, slots=cfg.slots, budget=cfg.budget,
        frames_per_candidate=cfg.frames, run_dir=cfg.run_dir(), workers=cfg.workers,
        resume=resume, designer_kwargs=cfg.designer_kwargs(), self_verify=cfg.self_verify,
        thought_align=cfg.thought_align, feedback=cfg.feedback(), **kwargs)


def run_search(cfg: RunConfig, agent, *, resume: bool = False, progress: bool = True,
               env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Runs ``agent`` until the budget is spent; writes the run folder; returns the summary."""
    save_config(cfg)
    env = make_env(cfg, resume=resume, **(env_kwargs or {}))
    start = time.perf_counter()
    try:
        obs, infos = env.reset(seed=cfg.seed)
        agent.reset(seed=cfg.seed)
        with _Progress(cfg, env.tree, enabled=progress) as bar:
            while env.agents:
                first = env.agents[0]
                plan = agent.plan(obs[first], infos[first], len(env.agents))
                actions = dict(zip(env.agents, plan, strict=False))
                obs, rewards, terms, truncs, infos = env.step(actions)
                for name in actions:
                    agent.observe(obs[name], rewards[name], terms[name], truncs[name],
                                  infos[name])
                bar.update(env.tree)
        summary = write_outputs(cfg, env.tree, time.perf_counter() - start)
    finally:
        env.close()
    return summary


def write_outputs(cfg: RunConfig, tree: SearchTree, wall_time: float) -> dict[str, Any]:
    """Per-candidate files and ``summary.json``."""
    root = cfg.run_dir()
    for node in tree.candidates:
        _write_candidate(root / "candidates" / f"{node.id:04d}", node)
    best = tree.best()
    summary = {
        "task": cfg.task, "agent": cfg.agent, "seed": cfg.seed, "budget": cfg.budget,
        "designer": cfg.designer, "candidates": len(tree) - 1,
        "failed": sum(1 for n in tree.candidates if not n.ok),
        "best": None if best is None else {
            "id": best.id, "score": best.score, "scaled_score": best.scaled_score,
            "operator": best.operator, "thought": best.thought},
        "best_scaled_score_curve": best_so_far(tree),
        "tokens": sum(n.tokens for n in tree.candidates),
        "cost": sum(n.cost for n in tree.candidates),
        "wall_time_this_session": wall_time,
        "nodes": [{"id": n.id, "parent": n.parent, "operator": n.operator,
                   "status": n.status, "score": None if not n.ok else n.score,
                   "scaled_score": n.scaled_score} for n in tree.candidates],
    }
    (root / SUMMARY_NAME).write_text(json.dumps(summary, indent=2))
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
    (folder / "curves.json").write_text(json.dumps(node.curves))


class _Progress:
    """A rich progress bar: candidates done, best score, elapsed time."""

    def __init__(self, cfg: RunConfig, tree: SearchTree, enabled: bool) -> None:
        self.enabled, self.cfg, self.done0 = enabled, cfg, len(tree) - 1

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                TextColumn("{task.completed}/{task.total} candidates"),
                                TextColumn("best {task.fields[best]:.3f}"), TimeElapsedColumn())
            self.bar.__enter__()
            self.task = self.bar.add_task(f"{self.cfg.agent} on {self.cfg.task}",
                                          total=self.cfg.budget, completed=self.done0,
                                          best=0.0)
        return self

    def update(self, tree: SearchTree) -> None:
        if self.enabled:
            self.bar.update(self.task, completed=len(tree) - 1, best=tree.best_scaled_score())

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.bar.__exit__(*exc)

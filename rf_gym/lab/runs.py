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

import agents
from rf_gym.config import ConfigError, SearchConfig
from rf_gym.parallel_env import RewardDesignParallelEnv
from rf_gym.tree import Node, SearchTree

CONFIG_NAME = "config.json"
SUMMARY_NAME = "summary.json"


@dataclasses.dataclass(frozen=True)
class LabConfig(SearchConfig):
    """A search run by the lab: the search options, plus how many expansions act at once."""

    slots: int = 8
    """Expansion slots acting at once (MCTS sends its 8-child expansion together)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.slots, int) or self.slots < 1:
            raise ConfigError(f"invalid option slots={self.slots!r}: must be an integer >= 1")

    def search_config(self) -> SearchConfig:
        """The :class:`SearchConfig` part (what the meta-environment takes)."""
        fields = {f.name for f in dataclasses.fields(SearchConfig)}
        return SearchConfig(**{k: v for k, v in self._shallow().items() if k in fields})


@dataclasses.dataclass(frozen=True)
class RunConfig(LabConfig):
    """One search run: an agent, a seed and a run folder, on top of the search options."""

    agent: str = "mcts"
    """Searcher name (see `rf-gym agents`)."""
    seed: int = 0
    """Run seed: the tree, every candidate's training seed and the agent's choices follow."""
    operators: tuple[str, ...] = ()
    """MCTS ablation: the operators its expansion may use (default: all)."""

    def folder(self) -> Path:
        """The run folder: ``run_dir``, or ``runs/<task>-<agent>-s<seed>``."""
        return self.run_dir or Path("runs") / f"{self.task}-{self.agent}-s{self.seed}"

    def agent_kwargs(self) -> dict[str, Any]:
        """Agent arguments this config sets (the MCTS operator subset)."""
        return {"operators": tuple(self.operators)} if self.operators else {}

    def make_agent(self) -> agents.Agent:
        """The configured agent, seeded with the run seed."""
        return agents.make(self.agent, seed=self.seed, **self.agent_kwargs())


def save_config(cfg: RunConfig) -> None:
    path = cfg.folder()
    path.mkdir(parents=True, exist_ok=True)
    (path / CONFIG_NAME).write_text(json.dumps(cfg.to_dict(), indent=2))


def load_config(run_dir: str | Path) -> RunConfig:
    """The config a run folder was started with (its ``run_dir`` is that folder)."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not an rf_gym run folder (no {CONFIG_NAME})")
    record = json.loads(path.read_text())
    record["run_dir"] = str(run_dir)
    record["operators"] = tuple(record.get("operators", ()))
    return RunConfig.from_dict(record)


def make_env(cfg: RunConfig, **parts: Any) -> RewardDesignParallelEnv:
    """The parallel front end for ``cfg`` (one slot is the Gymnasium case); ``parts`` may
    give a designer or executor object instead of the configured one."""
    search = cfg.search_config().replace(run_dir=cfg.folder())
    return RewardDesignParallelEnv(search, slots=cfg.slots, **parts)


def run_search(cfg: RunConfig, agent: agents.Agent | None = None, *, progress: bool = True,
               **parts: Any) -> dict[str, Any]:
    """Runs ``agent`` (default: the configured one) until the budget is spent; writes the
    run folder; returns the summary. ``cfg.resume`` continues the folder's tree."""
    agent = agent or cfg.make_agent()
    save_config(cfg)
    env = make_env(cfg, **parts)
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
    root = cfg.folder()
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

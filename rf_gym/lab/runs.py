"""Running a search: an agent on the meta-environment, with a run folder and progress bar.

The run folder holds ``tree.sqlite`` (every finished node, committed as it finishes),
``config.json``, ``candidates/<id>/`` (reward code, feedback, curves) and ``summary.json``.
``resume=True`` continues a killed run from its tree without redoing finished candidates.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import agents
import envs
from rf_gym.executors.base import Executor
from rf_gym.lab import folders
from rf_gym.lab.folders import CONFIG_NAME, SUMMARY_NAME
from rf_gym.lab.illegal import IllegalTally, legal_actions
from rf_gym.lab.live import LiveView
from rf_gym.lab.reeval import DEFAULT_SEEDS, ReEvaluation, eval_seeds, record, reevaluate
from rf_gym.lab.report import write_report
from rf_gym.meta.config import ConfigError, SearchConfig
from rf_gym.meta.parallel_env import RewardDesignParallelEnv
from rf_gym.meta.parts import default_workers, make_executor
from rf_gym.search.profiles import PAPER, PROFILES
from rf_gym.search.tree import Node, SearchTree
from rf_gym.training import jsonio
from rf_gym.training.trainer import trained_frames


@dataclasses.dataclass(frozen=True)
class LabConfig(SearchConfig):
    """A search run by the lab: the search options, plus how many expansions act at once."""

    profile: str = PAPER
    """Retries, LLM features and prompts: `paper` (each searcher as its paper ran it:
    mcts as RF-Agent, greedy as Eureka, evolutionary as REvolve; searchers without a paper
    run `controlled`), `controlled` (the same for every searcher, to isolate the search
    rule), or one profile by name for all (see `rf-gym profiles`)."""

    slots: int = 8
    """Expansion slots acting at once (MCTS sends its 8-child expansion together)."""
    agent_file: Path | None = None
    """The saved policy the `learned` agent acts with (see examples/train_searcher.py)."""
    overwrite: bool = False
    """Delete a run already in the folder (its tree and candidates/) and start anew; without
    it such a folder is refused (`rf-gym resume` continues it)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.slots, int) or self.slots < 1:
            raise ConfigError(f"invalid option slots={self.slots!r}: must be an integer >= 1")
        if not isinstance(getattr(self, "reeval_seeds", 0), int) or \
                getattr(self, "reeval_seeds", 0) < 0:
            raise ConfigError(f"invalid option reeval_seeds={self.reeval_seeds!r}: must be an "
                              "integer >= 0")
        searchers = getattr(self, "agents", None) or (getattr(self, "agent", None),)
        if self.agent_file is not None and "learned" not in searchers:
            raise ConfigError(f"invalid option agent_file={str(self.agent_file)!r}: it is the "
                              "learned agent's policy, and no learned agent is asked for "
                              f"(agents: {', '.join(map(str, searchers))})")

    def agent_kwargs(self, agent: str) -> dict[str, Any]:
        """Arguments this config gives the agent ``agent`` (the learned agent's file)."""
        return {"path": self.agent_file} if agent == "learned" and self.agent_file else {}

    @classmethod
    def profile_choices(cls) -> tuple[str, ...]:
        return (PAPER, *PROFILES)

    def search_config(self, agent: str | None = None) -> SearchConfig:
        """The :class:`SearchConfig` part (what the meta-environment takes), its profile
        resolved for ``agent`` (``paper``: the agent's own)."""
        values = self.fields_of(SearchConfig)
        agent = agent or getattr(self, "agent", None)
        if self.profile == PAPER:
            if agent is None:
                raise ConfigError("profile 'paper' needs the searcher to be known: name a "
                                  f"profile ({', '.join(PROFILES)}) or an agent")
            values["profile"] = agents.resolve_profile(agent, PAPER)
        return SearchConfig(**values)


@dataclasses.dataclass(frozen=True)
class RunConfig(LabConfig):
    """One search run: an agent, a seed and a run folder, on top of the search options."""

    run_dir: Path | None = None
    """The run folder (default: runs/<task>-<agent>-s<seed>); one that already holds a run
    is refused unless --overwrite or --resume is given."""
    agent: str = "mcts"
    """Searcher: a name (see `rf-gym agents`: built-in or an installed plugin's), or an
    import path, package.module:ClassName or file.py:ClassName."""
    seed: int = 0
    """Run seed: the tree, every candidate's training seed and the agent's choices follow."""
    operators: tuple[str, ...] = ()
    """MCTS ablation: the operators its expansion may use (default: all)."""
    reeval_seeds: int = DEFAULT_SEEDS
    """At the end, retrain the best reward on this many fresh seeds (0: don't); their mean
    ± std is the run's score."""
    report: bool = True
    """Keep the run folder's report.html (the tree, diffs, feedback, curves) up to date."""

    def folder(self) -> Path:
        """The run folder: ``run_dir``, or ``runs/<task>-<agent>-s<seed>``."""
        return self.run_dir or Path("runs") / \
            f"{self.task}-{agents.label(self.agent)}-s{self.seed}"

    def agent_kwargs(self, agent: str | None = None) -> dict[str, Any]:
        """Agent arguments this config sets (the MCTS operator subset, the learned agent's
        file)."""
        kwargs = super().agent_kwargs(agent or self.agent)
        if self.operators:
            kwargs["operators"] = tuple(self.operators)
        return kwargs

    def make_agent(self) -> agents.Agent:
        """The configured agent, seeded with the run seed."""
        return agents.make(self.agent, seed=self.seed, **self.agent_kwargs())


AGENT_CLASS_KEY = "agent_class"
"""``config.json``'s import path of the agent's class, so a resumed run finds an agent that
only the process that ran it had registered."""


def save_config(cfg: RunConfig, agent: agents.Agent | None = None) -> None:
    path = cfg.folder()
    path.mkdir(parents=True, exist_ok=True)
    cls = type(agent) if agent is not None else agents.agent_class(cfg.agent)
    record = {**cfg.to_dict(), AGENT_CLASS_KEY: agents.spec_of(cls)}
    (path / CONFIG_NAME).write_text(jsonio.dumps(record, indent=2))


def load_config(run_dir: str | Path) -> RunConfig:
    """The config a run folder was started with (its ``run_dir`` is that folder)."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not an rf_gym run folder (no {CONFIG_NAME})")
    record = json.loads(path.read_text())
    _find_agent(record["agent"], record.pop(AGENT_CLASS_KEY, None))
    record["run_dir"] = str(run_dir)
    record["overwrite"] = False  # a resumed run continues its folder
    record["operators"] = tuple(record.get("operators", ()))
    record.setdefault("profile", "controlled")  # written before profiles: their rules
    if "llm" in record:
        record["llm"] = {k: v for k, v in record["llm"].items() if k != "max_retries"}
    return RunConfig.from_dict(record)


def _find_agent(name: str, spec: str | None) -> None:
    """Registers ``name`` from its recorded class when this process does not know it."""
    try:
        agents.agent_class(name)
    except KeyError:
        if spec is not None:
            agents.register(name, agents.agent_class(spec))


def make_env(cfg: RunConfig, **parts: Any) -> RewardDesignParallelEnv:
    """The parallel front end for ``cfg`` (one slot is the Gymnasium case); ``parts`` may
    give a designer or executor object instead of the configured one."""
    search = cfg.search_config().replace(run_dir=cfg.folder())
    return RewardDesignParallelEnv(search, slots=cfg.slots, **parts)


def run_search(cfg: RunConfig, agent: agents.Agent | None = None, *, progress: bool = True,
               **parts: Any) -> dict[str, Any]:
    """Runs ``agent`` (default: the configured one) until the budget is spent, re-evaluates
    the best reward (``cfg.reeval_seeds``), writes the run folder and returns its summary.
    ``cfg.resume`` continues the folder's tree."""
    agent = agent or cfg.make_agent()
    if not cfg.resume:
        folders.claim(cfg.folder(), cfg.overwrite)
    save_config(cfg, agent)
    if parts.get("executor") is None:
        parts["executor"] = make_executor(cfg.search_config(), default_workers(cfg.slots))
    env = make_env(cfg, **parts)
    start, tally = time.perf_counter(), IllegalTally()
    try:
        obs, infos = env.reset(seed=cfg.seed)
        agent.reset(seed=cfg.seed)
        view = LiveView(f"{cfg.agent} on {cfg.task}", cfg.budget,
                        trained_frames(env.core.task, env.core.frames_per_candidate, cfg.ppo),
                        env.tree, env.core.executor, progress)
        with view:
            while env.agents:
                first = env.agents[0]
                plan = agent.plan(obs[first], infos[first], len(env.agents))
                actions = dict(zip(env.agents, plan, strict=False))
                view.planned(len(env.tree), legal_actions(env, actions))
                obs, rewards, terms, truncs, infos = env.step(actions)
                tally.add(infos, actions)
                for name in actions:
                    agent.observe(obs[name], rewards[name], terms[name], truncs[name],
                                  infos[name])
                view.update(env.tree)
                if cfg.report:
                    write_report(cfg.folder())
        summary = write_outputs(cfg, env.tree, time.perf_counter() - start,
                                getattr(env.core.designer, "ledger", None), tally)
        best = env.tree.best()
        if cfg.reeval_seeds and best is not None:
            core = env.core
            if progress:
                print(f"re-evaluating the best, node {best.id}, on {cfg.reeval_seeds} fresh "
                      f"seeds ({cfg.reeval_seeds} trainings of "
                      f"{core.frames_per_candidate:,} frames) ...", flush=True)
            result = reevaluate(env.tree, core.task, best.id, core.frames_per_candidate,
                                cfg.ppo, eval_seeds(cfg.reeval_seeds), core.executor)
            record(cfg.folder(), result, is_best=True)
            summary["reevaluation"] = result.to_dict()
            (cfg.folder() / SUMMARY_NAME).write_text(jsonio.dumps(summary, indent=2))
    finally:
        env.close()
    if cfg.report:
        write_report(cfg.folder())
    return summary


def write_outputs(cfg: RunConfig, tree: SearchTree, wall_time: float,
                  llm_failures: Mapping[str, int] | None = None,
                  illegal: IllegalTally | None = None) -> dict[str, Any]:
    """Per-candidate files and ``summary.json`` (with this session's designer failure
    ledger, when it keeps one, and its illegal actions)."""
    root = cfg.folder()
    for node in tree.candidates:
        _write_candidate(root / "candidates" / f"{node.id:04d}", node)
    best = tree.best()
    summary = {
        "task": cfg.task, "agent": cfg.agent, "seed": cfg.seed, "budget": cfg.budget,
        "designer": cfg.designer, "executor": cfg.executor,
        "simulated": tree.settings.get("simulated", ""), "candidates": len(tree) - 1,
        "failed": sum(1 for n in tree.candidates if not n.ok),
        "pruned": sum(1 for n in tree.candidates if n.pruned),
        "frames": sum(n.frames * max(len(n.seeds), 1) for n in tree.candidates),
        "seeds_per_candidate": tree.settings.get("seeds_per_candidate", 1),
        "intensify": tree.settings.get("intensify", False),
        "profile": tree.settings.get("profile", {}).get("name", "controlled"),
        "score_kind": tree.settings.get("score", "final"),
        "best": None if best is None else {
            "id": best.id, "score": best.score, "scaled_score": best.scaled_score,
            "seed_scores": best.seed_scores,
            "score_se": best.score_se,
            "operator": best.operator, "thought": best.thought},
        "best_scaled_score_curve": best_so_far(tree),
        "tokens": sum(n.tokens for n in tree.candidates),
        "cost": sum(n.cost for n in tree.candidates),
        "wall_time_this_session": wall_time,
        "llm_failures_this_session": dict(llm_failures or {}),
        "illegal_actions_this_session": (illegal or IllegalTally()).to_dict(),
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
        task = envs.make_task(cfg.task)
        frames = task.frames(cfg.frames_per_candidate)
        result = reevaluate(tree, task, node_id, frames, cfg.ppo, eval_seeds(seeds), executor)
    finally:
        tree.close()
    record(run_dir, result, is_best=best is not None and node_id == best.id)
    summary_path = run_dir / SUMMARY_NAME
    if summary_path.is_file() and best is not None and node_id == best.id:
        summary = json.loads(summary_path.read_text())
        summary["reevaluation"] = result.to_dict()
        summary_path.write_text(jsonio.dumps(summary, indent=2))
    return result

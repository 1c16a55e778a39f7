"""The configuration of a search run by the lab, and its record in the run folder.

``RunConfig`` is one run: an agent and a seed, composed with the meta-environment's
:class:`~rf_gym.meta.config.SearchConfig` and :class:`~rf_gym.meta.config.RuntimeConfig`
and the lab's :class:`LabOptions` (the expansion slots, the re-evaluation, the folder's
rule). ``config.json`` holds it, with the import path of the agent's class, so a resumed run
finds an agent that only the process that ran it had registered.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import agents
import envs
from rf_gym.lab.folders import CONFIG_NAME
from rf_gym.lab.reeval import DEFAULT_SEEDS
from rf_gym.meta.config import ConfigError, RuntimeConfig, SearchConfig
from rf_gym.meta.options import Composite, Flag, Part, nonnegative_int
from rf_gym.meta.parallel_env import SLOTS_RULE
from rf_gym.search.schema import SCHEMA_KEY, SCHEMA_VERSION, upgrade_config
from rf_gym.search.scoring import CURVE_SCORES, MIN_CURVE_POINTS, SCORES, curve_points
from rf_gym.training import jsonio


@dataclasses.dataclass(frozen=True)
class LabOptions(Part):
    """What the lab adds to a search: the expansion slots, the final re-evaluation, the run
    folder's rule and the learned agent's file."""

    slots: Flag[int] = 8
    """Expansion slots acting at once (MCTS sends its 8-child expansion together)."""
    reeval_seeds: Flag[int] = DEFAULT_SEEDS
    """At the end of each run, retrain its best reward on this many fresh seeds (0: don't);
    their mean ± std is the run's score."""
    overwrite: Flag[bool] = False
    """Delete a run already in the folder (its tree and candidates/) and start anew; without
    it such a folder is refused (`rf-gym resume` continues it)."""
    agent_file: Flag[Path | None] = None
    """The saved policy the `learned` agent acts with (see examples/train_searcher.py)."""

    def check_searchers(self, searchers: tuple[str, ...]) -> None:
        """Refuses an agent file that no searcher of ``searchers`` reads, or that is not
        there."""
        if self.agent_file is None:
            return
        if "learned" not in searchers:
            raise ConfigError(f"invalid option agent_file={str(self.agent_file)!r}: it is the "
                              "learned agent's policy, and no learned agent is asked for "
                              f"(agents: {', '.join(map(str, searchers))})")
        if not self.agent_file.is_file():
            raise ConfigError(f"invalid option agent_file={str(self.agent_file)!r}: no such "
                              "file (examples/train_searcher.py saves one)")

    def agent_kwargs(self, agent: str) -> dict[str, Any]:
        """Arguments the lab gives the agent ``agent`` (the learned agent's file)."""
        return {"path": self.agent_file} if agent == "learned" and self.agent_file else {}

    def budget_warning(self, budget: int) -> str | None:
        """Why the searcher plays no part, when the budget cannot reach past the first
        step: on a tree of the root alone only init is legal, and the slots of that step
        spend the whole budget, so every searcher builds the same tree."""
        if budget > self.slots:
            return None
        return (f"--budget {budget} is not above --slots {self.slots}: the first step "
                f"spends the whole budget on init candidates of the root (the only legal "
                "operator there), so every searcher builds the same tree; give a budget "
                "above the slots, or fewer --slots, for the searcher to matter")


LabOptions.CHECKS = (
    SLOTS_RULE,
    ("reeval_seeds", nonnegative_int, "an integer >= 0"),
    ("overwrite", lambda v: isinstance(v, bool), "True or False"),
    ("agent_file", lambda v: v is None or isinstance(v, (str, Path)), "a file path or None"),
)
LabOptions.PATHS = ("agent_file",)


@dataclasses.dataclass(frozen=True)
class RunConfig(Composite):
    """One search run: an agent and a seed, the search it runs, where it runs, and the
    lab's options. :meth:`of` takes every option by its own name, as the command line does:
    ``RunConfig.of(agent="greedy", budget=8, workers=2)``."""

    agent: Flag[str] = "mcts"
    """Searcher: a name (see `rf-gym agents`: built-in or an installed plugin's), or an
    import path, package.module:ClassName or file.py:ClassName."""
    seed: Flag[int] = 0
    """Run seed: the tree, every candidate's training seed and the agent's choices follow."""
    operators: Flag[tuple[str, ...]] = ()
    """MCTS ablation: the operators its expansion may use (default: all)."""
    reeval_frames: Flag[int | None] = None
    """Frames of each re-evaluation training (default: as the profile says, the search's or,
    under a paper profile, the task's default; `rf-gym compare` sets one for all its runs)."""
    reeval_score: Flag[str | None] = None
    """How each re-evaluation training is scored: final, peak or window (default: as the
    search scores; `rf-gym compare` sets one for all its runs)."""
    report: Flag[bool] = True
    """Keep the run folder's report.html (the tree, diffs, feedback, curves) up to date."""
    search: SearchConfig = dataclasses.field(default_factory=SearchConfig)
    """What the search is: it changes the result."""
    runtime: RuntimeConfig = dataclasses.field(default_factory=RuntimeConfig)
    """Where and how it runs: it changes no result."""
    lab: LabOptions = dataclasses.field(default_factory=LabOptions)
    """The lab's: slots, the final re-evaluation, the run folder."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.lab.check_searchers(self.searchers())

    def searchers(self) -> tuple[str, ...]:
        """The agents this config runs."""
        return (self.agent,)

    def folder(self) -> Path:
        """The run folder: ``run_dir``, or ``runs/<task>-<agent>-s<seed>``."""
        return self.runtime.run_dir or Path("runs") / \
            f"{self.search.task}-{agents.label(self.agent)}-s{self.seed}"

    def search_config(self) -> SearchConfig:
        """What the meta-environment takes: ``search``, its profile ``paper`` resolved to
        the agent's own."""
        return resolve_paper(self.search, self.agent)

    def warnings(self) -> list[str]:
        """What to tell the user before the search starts: a budget that leaves the searcher
        no part (:meth:`LabOptions.budget_warning`), a score that cannot tell candidates
        apart (:meth:`score_warning`)."""
        return [w for w in (self.lab.budget_warning(self.search.budget), self.score_warning())
                if w]

    def score_warning(self) -> str | None:
        """Why this search's score cannot tell its candidates apart, or None: a score read
        from the training curve (:data:`~rf_gym.search.scoring.CURVE_SCORES`, a paper
        profile's) at frames that give the curve fewer than
        :data:`~rf_gym.search.scoring.MIN_CURVE_POINTS` points."""
        search = self.search_config()
        spec = envs.make_task(search.task)
        kind, frames = search.score_kind, spec.frames(search.frames_per_candidate)
        copies, length = search.ppo.num_envs, spec.episode_length
        points = curve_points(frames, copies, length)
        if kind not in CURVE_SCORES or points >= MIN_CURVE_POINTS:
            return None
        if points == 0:
            what = ("no episode ends before the last frame, so every candidate falls back to "
                    "the final evaluation: the search is scored 'final', not as asked")
        else:
            what = ("the best of them is the score of the first episodes of a barely trained "
                    "policy, which tells rewards apart no better than early training does")
        return (f"{search.task}, agent {self.agent}: candidates are scored {kind!r} (read "
                f"from the training's score curve), but at {frames:,} frames with {copies} "
                f"copies and {length:,}-step episodes the curve has {points} "
                f"point{'s' * (points != 1)}: {what}; give --frames-per-candidate "
                f"{MIN_CURVE_POINTS * copies * length:,} or more ({MIN_CURVE_POINTS} points), "
                "or --score final")

    def agent_kwargs(self) -> dict[str, Any]:
        """Agent arguments this config sets (the MCTS operator subset, the learned agent's
        file)."""
        kwargs = self.lab.agent_kwargs(self.agent)
        if self.operators:
            kwargs["operators"] = tuple(self.operators)
        return kwargs

    def make_agent(self) -> agents.Agent:
        """The configured agent, seeded with the run seed."""
        return agents.make(self.agent, seed=self.seed, **self.agent_kwargs())


def resolve_paper(search: SearchConfig, agent: str) -> SearchConfig:
    """``search`` with profile ``paper`` resolved to ``agent``'s paper's own."""
    return search.for_searcher(lambda name: agents.resolve_profile(agent, name))


RunConfig.NESTED = {"search": SearchConfig, "runtime": RuntimeConfig, "lab": LabOptions}
RunConfig.CHECKS = (
    ("seed", nonnegative_int, "an integer >= 0"),
    ("reeval_frames", lambda v: v is None or (isinstance(v, int) and v >= 1),
     "an integer >= 1, or None (as the profile says)"),
    ("reeval_score", lambda v: v is None or v in SCORES,
     f"one of {', '.join(SCORES)}, or None (as the search scores)"),
)


AGENT_CLASS_KEY = "agent_class"
"""``config.json``'s import path of the agent's class, so a resumed run finds an agent that
only the process that ran it had registered."""


def save_config(cfg: RunConfig, agent: agents.Agent | None = None) -> None:
    """Writes ``config.json``: every option by its own name, the schema version and the
    agent's class."""
    path = cfg.folder()
    path.mkdir(parents=True, exist_ok=True)
    cls = type(agent) if agent is not None else agents.agent_class(cfg.agent)
    record = {SCHEMA_KEY: SCHEMA_VERSION, **cfg.to_flat(), AGENT_CLASS_KEY: agents.spec_of(cls)}
    (path / CONFIG_NAME).write_text(jsonio.dumps(record, indent=2))


def load_config(run_dir: str | Path) -> RunConfig:
    """The config a run folder was started with (its ``run_dir`` is that folder)."""
    path = Path(run_dir) / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not an rf_gym run folder (no {CONFIG_NAME})")
    record = upgrade_config(json.loads(path.read_text()))
    record.pop(SCHEMA_KEY)
    _find_agent(record["agent"], record.pop(AGENT_CLASS_KEY, None))
    record["run_dir"] = str(run_dir)
    record["overwrite"] = False  # a resumed run continues its folder
    record["operators"] = tuple(record.get("operators", ()))
    return RunConfig.of(**record)


def _find_agent(name: str, spec: str | None) -> None:
    """Registers ``name`` from its recorded class when this process does not know it."""
    try:
        agents.agent_class(name)
    except KeyError:
        if spec is not None:
            agents.register(name, agents.agent_class(spec))

"""The configuration of a search run by the lab, and its record in the run folder.

``LabConfig`` adds to :class:`~rf_gym.meta.config.SearchConfig` what the lab decides (the
profile of a paper, the expansion slots, the run folder's rule); ``RunConfig`` is one run:
an agent, a seed, a folder. ``config.json`` holds it, with the import path of the agent's
class, so a resumed run finds an agent that only the process that ran it had registered.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import agents
from rf_gym.lab.folders import CONFIG_NAME
from rf_gym.lab.reeval import DEFAULT_SEEDS
from rf_gym.meta.config import ConfigError, SearchConfig
from rf_gym.search.profiles import PAPER, PROFILES
from rf_gym.search.schema import SCHEMA_KEY, SCHEMA_VERSION, upgrade_config
from rf_gym.search.scoring import SCORES
from rf_gym.training import jsonio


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
    reeval_seeds: int = DEFAULT_SEEDS
    """At the end of each run, retrain its best reward on this many fresh seeds (0: don't);
    their mean ± std is the run's score."""

    def searchers(self) -> tuple[str, ...]:
        """The agents this config runs."""
        raise NotImplementedError

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.slots, int) or self.slots < 1:
            raise ConfigError(f"invalid option slots={self.slots!r}: must be an integer >= 1")
        if not isinstance(self.reeval_seeds, int) or self.reeval_seeds < 0:
            raise ConfigError(f"invalid option reeval_seeds={self.reeval_seeds!r}: must be an "
                              "integer >= 0")
        searchers = self.searchers()
        if self.agent_file is not None and "learned" not in searchers:
            raise ConfigError(f"invalid option agent_file={str(self.agent_file)!r}: it is the "
                              "learned agent's policy, and no learned agent is asked for "
                              f"(agents: {', '.join(map(str, searchers))})")
        if self.agent_file is not None and not Path(self.agent_file).is_file():
            raise ConfigError(f"invalid option agent_file={str(self.agent_file)!r}: no such "
                              "file (examples/train_searcher.py saves one)")

    def budget_warning(self) -> str | None:
        """Why the searcher plays no part, when the budget cannot reach past the first
        step: on a tree of the root alone only init is legal, and the slots of that step
        spend the whole budget, so every searcher builds the same tree."""
        if self.budget > self.slots:
            return None
        return (f"--budget {self.budget} is not above --slots {self.slots}: the first step "
                f"spends the whole budget on init candidates of the root (the only legal "
                "operator there), so every searcher builds the same tree; give a budget "
                "above the slots, or fewer --slots, for the searcher to matter")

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
    is refused (`rf-gym resume --run DIR` continues it, --overwrite starts it anew)."""
    agent: str = "mcts"
    """Searcher: a name (see `rf-gym agents`: built-in or an installed plugin's), or an
    import path, package.module:ClassName or file.py:ClassName."""
    seed: int = 0
    """Run seed: the tree, every candidate's training seed and the agent's choices follow."""
    operators: tuple[str, ...] = ()
    """MCTS ablation: the operators its expansion may use (default: all)."""
    reeval_frames: int | None = None
    """Frames of each re-evaluation training (default: as the profile says, the search's or,
    under a paper profile, the task's default; `rf-gym compare` sets one for all its runs)."""
    reeval_score: str | None = None
    """How each re-evaluation training is scored: final, peak or window (default: as the
    search scores; `rf-gym compare` sets one for all its runs)."""
    report: bool = True
    """Keep the run folder's report.html (the tree, diffs, feedback, curves) up to date."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"invalid option seed={self.seed!r}: must be an integer >= 0")
        if self.reeval_frames is not None and (not isinstance(self.reeval_frames, int)
                                               or self.reeval_frames < 1):
            raise ConfigError(f"invalid option reeval_frames={self.reeval_frames!r}: must be "
                              "an integer >= 1, or None (as the profile says)")
        if self.reeval_score is not None and self.reeval_score not in SCORES:
            raise ConfigError(f"invalid option reeval_score={self.reeval_score!r}: must be "
                              f"one of {', '.join(SCORES)}, or None (as the search scores)")

    def searchers(self) -> tuple[str, ...]:
        return (self.agent,)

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
    record = {SCHEMA_KEY: SCHEMA_VERSION, **cfg.to_dict(), AGENT_CLASS_KEY: agents.spec_of(cls)}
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
    return RunConfig.from_dict(record)


def _find_agent(name: str, spec: str | None) -> None:
    """Registers ``name`` from its recorded class when this process does not know it."""
    try:
        agents.agent_class(name)
    except KeyError:
        if spec is not None:
            agents.register(name, agents.agent_class(spec))

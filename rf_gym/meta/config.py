"""``SearchConfig``: every option of a reward-design search, its default and its meaning.

This dataclass is the one place where a search option lives. The Gymnasium and PettingZoo
front ends take it (or its fields as keyword arguments), the ``rf-gym`` command line is
generated from it by tyro (a field's docstring is its ``--help``), and a run folder's
``config.json`` is its :meth:`SearchConfig.to_dict`. A bad or unknown value raises one
:class:`ConfigError` naming the option and what is allowed.

>>> cfg = SearchConfig(task="cartpole-swingup", budget=8)
>>> cfg.replace(budget=16).budget
16
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from envs.registry import did_you_mean
from rf_gym.search.profiles import PAPER, PROFILES, Profile, profile
from rf_gym.search.scoring import SCORES
from rf_gym.training import FeedbackOptions, PPOConfig
from rf_gym.training.pruning import MedianPruner


class ConfigError(ValueError):
    """A search option with a bad value, or an option that does not exist."""


@dataclasses.dataclass(frozen=True)
class LLMOptions:
    """How the LLM designer reaches its model (the key comes from ``OPENAI_API_KEY``)."""

    base_url: str | None = None
    """OpenAI-compatible endpoint (default: OPENAI_BASE_URL, else OpenAI)."""
    model: str | None = None
    """Model name (default: RF_GYM_LLM_MODEL)."""
    temperature: float = 1.0
    """Sampling temperature of design calls."""
    request_timeout: float = 120.0
    """Seconds per HTTP request."""
    max_tokens: int | None = None
    """Completion token limit per call (default: the server's)."""

    def __post_init__(self) -> None:
        if self.base_url is not None and not str(self.base_url).startswith(("http://",
                                                                            "https://")):
            raise ValueError(f"base_url={self.base_url!r}: must start with http:// or https://")
        if not 0 <= self.temperature <= 2:
            raise ValueError(f"temperature={self.temperature!r}: must be in [0, 2]")
        if not self.request_timeout > 0:
            raise ValueError(f"request_timeout={self.request_timeout!r}: must be > 0 seconds")
        if self.max_tokens is not None and self.max_tokens < 1:
            raise ValueError(f"max_tokens={self.max_tokens!r}: must be >= 1, or None")


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """One reward-design search: the task, the designer, the budget and how candidates train."""

    task: str = "cartpole-swingup"
    """Inner task (see `rf-gym tasks`)."""
    designer: str = "programmatic"
    """Who writes reward code: `programmatic` (offline, no key) or `llm`."""
    budget: int = 16
    """Candidates to train (tree nodes besides the root)."""
    frames_per_candidate: int | None = None
    """Training frames of each candidate (default: the task's own)."""
    seeds_per_candidate: int = 1
    """PPO seeds each candidate trains on, together in one job; its score is their mean
    (with its standard error), on seeds every candidate of the run shares."""
    intensify: bool = False
    """Race a candidate that would become the best against the best on the best's seeds
    (SMAC3's intensification): extra seeds until it loses on the seeds they share, or has
    every seed of the best; the best gains a seed each race (up to intensify_max_seeds)."""
    intensify_max_seeds: int = 8
    """With intensify: the most seeds a candidate is trained on."""
    executor: str = "process"
    """Where trainings run: `process` (isolated, time- and memory-limited workers),
    `inline` (this process, for debugging), `ray` (Ray tasks, on a cluster at
    ray_address or on this machine) or `surrogate` (no training: scores predicted from the
    code by a model fitted on recorded trainings; for demos and teaching, and every output
    says so)."""
    ray_address: str | None = None
    """With the `ray` executor: the cluster's address (host:port, or auto); none starts Ray
    on this machine."""
    workers: int | None = None
    """Parallel trainings (default: one per core, at most one per expansion slot)."""
    reproducible: bool = False
    """Train with pinned float kernels, in workers started for it, so that a training gives
    the same floats on any x86-64 machine (process executor only)."""
    cache: bool = True
    """Answer trainings already done from the training cache (exact: same reward code,
    task, frames, seed and PPO settings); off for timing studies."""
    cache_dir: Path | None = None
    """The training cache's folder (default: RF_GYM_CACHE_DIR, else ~/.cache/rf_gym)."""
    pruner: str = "none"
    """Early stopping of hopeless candidates: `none` (every candidate trains to the end, as
    in the papers) or `median` (stop a training at a checkpoint where its score trails the
    median of earlier candidates there)."""
    pruner_startup: int = 5
    """With `median`: candidates that must have reached a checkpoint before any is stopped."""
    pruner_checkpoints: int = 3
    """With `median`: checkpoints per training, evenly spaced over its frames."""
    run_dir: Path | None = None
    """Folder for the SQLite tree (and the LLM response cache); none keeps it in memory."""
    resume: bool = False
    """On reset, continue the tree stored in run_dir instead of starting anew."""
    max_steps: int | None = None
    """Steps after which an episode is truncated (default: 4 x budget)."""
    strict: bool = False
    """Raise on an illegal action instead of reporting it in info."""
    profile: str = "controlled"
    """Retries, LLM features and prompts: `controlled` (the same for every searcher) or a
    paper's own (`rf-agent`, `eureka`, `revolve`; see `rf-gym profiles`)."""
    score: str | None = None
    """A candidate's score (and its re-evaluation's): `final` (the evaluation at the end of
    training), `peak` (the best point of the training's score curve, as RF-Agent and Eureka
    score) or `window` (the curve's mean around that point, as REvolve does); default: the
    profile's (`controlled`: final)."""
    self_verify: bool | None = None
    """Ask the designer to rate each candidate (default: as the profile says)."""
    thought_align: bool | None = None
    """Ask the designer to realign each trained thought with its code (default: as the
    profile says)."""
    feedback: FeedbackOptions = dataclasses.field(default_factory=FeedbackOptions)
    """What the training feedback shows the designer."""
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    """Inner PPO hyperparameters."""
    llm: LLMOptions = dataclasses.field(default_factory=LLMOptions)
    """The LLM designer's endpoint and sampling."""

    def __post_init__(self) -> None:
        for key, kind in _NESTED.items():
            value = getattr(self, key)
            if isinstance(value, Mapping):
                object.__setattr__(self, key, _nested(kind, key, value))
            elif not isinstance(value, kind):
                raise ConfigError(f"invalid option {key}={value!r}: must be a "
                                  f"{kind.__name__} or a dict of its fields")
        for name, check, allowed in _CHECKS:
            value = getattr(self, name)
            if not check(value):
                raise ConfigError(f"invalid option {name}={value!r}: must be {allowed}")
        if self.profile not in self.profile_choices():
            hint = "" if PAPER in self.profile_choices() else (
                f" ({PAPER!r}, a searcher's own, is resolved by the lab, or name it: "
                "agents.paper_profile(agent))")
            raise ConfigError(f"invalid option profile={self.profile!r}: must be one of "
                              f"{', '.join(self.profile_choices())}{hint}")
        if self.intensify and self.intensify_max_seeds < self.seeds_per_candidate:
            raise ConfigError(f"invalid option intensify_max_seeds={self.intensify_max_seeds}"
                              f": must be >= seeds_per_candidate "
                              f"({self.seeds_per_candidate})")
        for name in ("run_dir", "cache_dir"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, Path):
                object.__setattr__(self, name, Path(value))

    @classmethod
    def profile_choices(cls) -> tuple[str, ...]:
        """The names ``profile`` may take."""
        return tuple(PROFILES)

    @property
    def search_profile(self) -> Profile:
        """The profile this search runs, with the feature switches applied."""
        return profile(self.profile).with_features(self.self_verify, self.thought_align)

    @property
    def score_kind(self) -> str:
        """The score definition this search uses: ``score``, or its profile's."""
        return self.score or self.search_profile.score

    def make_pruner(self) -> MedianPruner | None:
        """The configured pruner, or None."""
        return PRUNERS[self.pruner](self)

    @property
    def steps_limit(self) -> int:
        """``max_steps``, or its default of 4 steps per candidate."""
        return self.max_steps or DEFAULT_STEPS_PER_CANDIDATE * self.budget

    # ---------------------------------------------------------------- building
    def replace(self, **options: Any) -> SearchConfig:
        """A copy with ``options`` changed (checked like :meth:`from_dict`)."""
        return type(self).from_dict({**self._shallow(), **options})

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> SearchConfig:
        """A config from plain values (``config.json``, keyword arguments); nested options
        may be dicts. Unknown keys raise :class:`ConfigError` with the close matches."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in record if k not in names]
        if unknown:
            raise ConfigError(_unknown_message(unknown[0], names))
        return cls(**record)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (paths as strings), the inverse of :meth:`from_dict`."""
        return {k: str(v) if isinstance(v, Path) else v
                for k, v in dataclasses.asdict(self).items()}

    def _shallow(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def fields_of(self, kind: type, **changes: Any) -> dict[str, Any]:
        """This config's values of the fields ``kind`` has (a config class up or down the
        chain SearchConfig → LabConfig → RunConfig → a subcommand's args), with ``changes``."""
        names = {f.name for f in dataclasses.fields(kind)}
        return {**{k: v for k, v in self._shallow().items() if k in names}, **changes}


DEFAULT_STEPS_PER_CANDIDATE = 4
PRUNERS: dict[str, Callable[[SearchConfig], MedianPruner | None]] = {
    "none": lambda config: None,
    "median": lambda config: MedianPruner(config.pruner_startup, config.pruner_checkpoints)}
"""Pruner names, and how each is built from the config."""

_NESTED: dict[str, type] = {"feedback": FeedbackOptions, "ppo": PPOConfig, "llm": LLMOptions}


def _nested(kind: type, key: str, record: Mapping[str, Any]) -> Any:
    names = [f.name for f in dataclasses.fields(kind)]
    unknown = [k for k in record if k not in names]
    if unknown:
        raise ConfigError(_unknown_message(unknown[0], names, prefix=f"{key}."))
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in record.items()}
    try:
        return kind(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid option {key}: {exc}") from None


def _unknown_message(key: str, names: list[str], prefix: str = "") -> str:
    return (f"unknown option {prefix + key!r}.{did_you_mean(key, names, prefix=prefix)} The "
            f"options are: {', '.join(prefix + n for n in names)}")


def _positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def _optional_positive_int(value: Any) -> bool:
    return value is None or _positive_int(value)


_CHECKS = (
    ("task", lambda v: isinstance(v, str) and bool(v), "a task name (see `rf-gym tasks`)"),
    ("designer", lambda v: isinstance(v, str) and bool(v), "a designer's name (see "
     "rf_gym.meta.factories.DESIGNERS)"),
    ("budget", _positive_int, "an integer >= 1"),
    ("frames_per_candidate", _optional_positive_int, "an integer >= 1, or None for the "
     "task's default"),
    ("executor", lambda v: isinstance(v, str) and bool(v), "an executor's name (see "
     "rf_gym.meta.factories.EXECUTORS)"),
    ("workers", _optional_positive_int, "an integer >= 1, or None for one per core"),
    ("seeds_per_candidate", _positive_int, "an integer >= 1"),
    ("intensify_max_seeds", _positive_int, "an integer >= 1"),
    ("pruner", lambda v: v in PRUNERS, f"one of {', '.join(PRUNERS)}"),
    ("score", lambda v: v is None or v in SCORES, f"one of {', '.join(SCORES)}, or None "
     "(the profile's)"),
    *((flag, lambda v: v is None or isinstance(v, bool), "True, False or None (the "
       "profile's)") for flag in ("self_verify", "thought_align")),
    ("pruner_startup", _positive_int, "an integer >= 1"),
    ("pruner_checkpoints", _positive_int, "an integer >= 1"),
    ("max_steps", _optional_positive_int, "an integer >= 1, or None for 4 x budget"),
    ("ray_address", lambda v: v is None or (isinstance(v, str) and bool(v)),
     "a Ray address (host:port or auto) or None"),
    ("run_dir", lambda v: v is None or isinstance(v, (str, Path)), "a folder path or None"),
    ("cache_dir", lambda v: v is None or isinstance(v, (str, Path)), "a folder path or None"),
    *((flag, lambda v: isinstance(v, bool), "True or False")
      for flag in ("resume", "strict", "cache", "reproducible", "intensify")),
)


"""A search's options in three parts, each a frozen dataclass with one job.

* :class:`SearchConfig`: what the search is (the task, the designer, the budget, how
  candidates are trained and scored, the profile): everything that changes its result;
* :class:`RuntimeConfig`: where and how it runs (the executor, workers, Ray, the training
  cache, pinned kernels, the run folder): nothing that changes its result;
* :class:`EpisodeConfig`: the meta-environment's own (the step limit, illegal actions,
  resuming on reset).

Each option is declared and checked in one of them; a field's docstring is its ``--help``.
The Gymnasium and PettingZoo front ends take the parts (or their fields as keyword arguments,
which :func:`parts_of` sends to the part that declares each); the ``rf-gym`` commands
compose them with the lab's own options, one help group each. A bad or unknown value raises
one :class:`ConfigError` naming the option and what is allowed.

>>> cfg = SearchConfig(task="cartpole-swingup", budget=8)
>>> cfg.replace(budget=16).budget
16
>>> search, runtime, episode = parts_of({}, {"budget": 4, "workers": 2})
>>> search.budget, runtime.workers, episode.strict
(4, 2, False)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rf_gym.meta.options import ConfigError, Flag, Part, compose, positive_int, split_options
from rf_gym.search.profiles import PAPER, PROFILES, Profile, profile
from rf_gym.search.scoring import SCORES
from rf_gym.training import FeedbackOptions, PPOConfig
from rf_gym.training.pruning import MedianPruner

CONTROLLED = "controlled"
"""The profile a search runs under ``paper`` when no searcher is named to resolve it."""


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
class SearchConfig(Part):
    """What the search is: the task, the designer, the budget, how candidates are trained
    and scored, and the profile."""

    task: Flag[str] = "cartpole-swingup"
    """Inner task (see `rf-gym tasks`)."""
    designer: Flag[str] = "programmatic"
    """Who writes reward code: `programmatic` (offline, no key) or `llm`."""
    budget: Flag[int] = 16
    """Candidates to train (tree nodes besides the root)."""
    frames_per_candidate: Flag[int | None] = None
    """Training frames of each candidate (default: the task's own)."""
    seeds_per_candidate: Flag[int] = 1
    """PPO seeds each candidate trains on, together in one job; its score is their mean
    (with its standard error), on seeds every candidate of the run shares."""
    intensify: Flag[bool] = False
    """Race a candidate that would become the best against the best on the best's seeds
    (SMAC3's intensification): extra seeds until it loses on the seeds they share, or has
    every seed of the best; the best gains a seed each race (up to intensify_max_seeds)."""
    intensify_max_seeds: Flag[int] = 8
    """With intensify: the most seeds a candidate is trained on."""
    pruner: Flag[str] = "none"
    """Early stopping of hopeless candidates: `none` (every candidate trains to the end, as
    in the papers) or `median` (stop a training at a checkpoint where its score trails the
    median of earlier candidates there)."""
    pruner_startup: Flag[int] = 5
    """With `median`: candidates that must have reached a checkpoint before any is stopped."""
    pruner_checkpoints: Flag[int] = 3
    """With `median`: checkpoints per training, evenly spaced over its frames."""
    profile: Flag[str] = PAPER
    """Retries, LLM features and prompts: `paper` (each searcher as its paper ran it:
    mcts as RF-Agent, greedy as Eureka, evolutionary as REvolve; a searcher without a paper,
    or a meta-environment made without naming its searcher, runs `controlled`),
    `controlled` (the same for every searcher, to isolate the search rule), or one profile
    by name for all (see `rf-gym profiles`)."""
    score: Flag[str | None] = None
    """A candidate's score (and its re-evaluation's): `final` (the deterministic policy's
    evaluation at the end of training), `peak` (the best point of the score curve of the
    training's own exploring episodes, as RF-Agent and Eureka score) or `window` (the curve's
    mean around that point, as REvolve does); default: the profile's (`controlled`: final)."""
    self_verify: Flag[bool | None] = None
    """Ask the designer to rate each candidate (default: as the profile says)."""
    thought_align: Flag[bool | None] = None
    """Ask the designer to realign each trained thought with its code (default: as the
    profile says)."""
    feedback: Flag[FeedbackOptions] = dataclasses.field(default_factory=FeedbackOptions)
    """What the training feedback shows the designer."""
    ppo: Flag[PPOConfig] = dataclasses.field(default_factory=PPOConfig)
    """Inner PPO hyperparameters."""
    llm: Flag[LLMOptions] = dataclasses.field(default_factory=LLMOptions)
    """The LLM designer's endpoint and sampling."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.profile not in (PAPER, *PROFILES):
            raise ConfigError(f"invalid option profile={self.profile!r}: must be one of "
                              f"{', '.join((PAPER, *PROFILES))}")
        if self.intensify and self.intensify_max_seeds < self.seeds_per_candidate:
            raise ConfigError(f"invalid option intensify_max_seeds={self.intensify_max_seeds}"
                              f": must be >= seeds_per_candidate "
                              f"({self.seeds_per_candidate})")

    def for_searcher(self, resolve: Callable[[str], str]) -> SearchConfig:
        """This config with ``paper`` resolved by ``resolve`` (a searcher's own profile, as
        ``agents.paper_profile`` gives it); another profile is kept."""
        return self if self.profile != PAPER else self.replace(profile=resolve(PAPER))

    @property
    def search_profile(self) -> Profile:
        """The profile this search runs, with the feature switches applied (``paper``
        unresolved: ``controlled``)."""
        name = CONTROLLED if self.profile == PAPER else self.profile
        return profile(name).with_features(self.self_verify, self.thought_align)

    @property
    def score_kind(self) -> str:
        """The score definition this search uses: ``score``, or its profile's."""
        return self.score or self.search_profile.score

    def make_pruner(self) -> MedianPruner | None:
        """The configured pruner, or None."""
        return PRUNERS[self.pruner](self)


@dataclasses.dataclass(frozen=True)
class RuntimeConfig(Part):
    """Where and how the search runs: the trainings' executor and workers, the training
    cache, pinned kernels, the run folder. None of it changes a result."""

    executor: Flag[str] = "process"
    """Where trainings run: `process` (isolated, time- and memory-limited workers),
    `inline` (this process, for debugging), `ray` (Ray tasks, on a cluster at
    ray_address or on this machine) or `surrogate` (no training: scores predicted from the
    code by a model fitted on recorded trainings; for demos and teaching, and every output
    says so)."""
    ray_address: Flag[str | None] = None
    """With the `ray` executor: the cluster's address (host:port, or auto); none starts Ray
    on this machine."""
    workers: Flag[int | None] = None
    """Parallel trainings (default: one per core, at most one per expansion slot)."""
    reproducible: Flag[bool] = False
    """Train with pinned float kernels, in workers started for it, so that a training gives
    the same floats on any x86-64 machine (process executor only)."""
    cache: Flag[bool] = True
    """Answer trainings already done from the training cache (exact: same reward code,
    task, frames, seed and PPO settings); off for timing studies."""
    cache_dir: Flag[Path | None] = None
    """The training cache's folder (default: RF_GYM_CACHE_DIR, else ~/.cache/rf_gym)."""
    run_dir: Flag[Path | None] = None
    """The folder the search is kept in: its SQLite tree and LLM response cache (and, from
    `rf-gym run`, its settings, candidates and report). A meta-environment made without one
    keeps its tree in memory; `rf-gym run` defaults to runs/<task>-<agent>-s<seed> (a folder
    that holds a run is refused: `rf-gym resume --run DIR` continues it, --overwrite starts
    it anew); `rf-gym compare` to runs/compare, with one <task>/<agent>-s<seed> per run."""


@dataclasses.dataclass(frozen=True)
class EpisodeConfig(Part):
    """The meta-environment's own options: when an episode is cut short, what an illegal
    action does, and whether a reset continues the run folder's tree."""

    max_steps: Flag[int | None] = None
    """Steps after which an episode is truncated (default: 4 x budget)."""
    strict: Flag[bool] = False
    """Raise on an illegal action instead of reporting it in info."""
    resume: Flag[bool] = False
    """On reset, continue the tree stored in run_dir instead of starting anew."""

    def steps_limit(self, budget: int) -> int:
        """``max_steps``, or its default of 4 steps per candidate of ``budget``."""
        return self.max_steps or DEFAULT_STEPS_PER_CANDIDATE * budget


PARTS: tuple[type[Part], ...] = (SearchConfig, RuntimeConfig, EpisodeConfig)
"""The meta-environment's option parts, in the order :func:`parts_of` returns them."""


def parts_of(given: Mapping[type, Any], options: Mapping[str, Any]) -> list[Any]:
    """The meta-environment's three parts: those ``given`` (or each's defaults), with the
    keyword ``options`` each declares applied (:func:`~rf_gym.meta.options.compose`)."""
    return compose(given, options, PARTS)


__all__ = ["CONTROLLED", "ConfigError", "EpisodeConfig", "LLMOptions", "PARTS",
           "RuntimeConfig", "SearchConfig", "parts_of", "split_options"]


DEFAULT_STEPS_PER_CANDIDATE = 4
PRUNERS: dict[str, Callable[[SearchConfig], MedianPruner | None]] = {
    "none": lambda config: None,
    "median": lambda config: MedianPruner(config.pruner_startup, config.pruner_checkpoints)}
"""Pruner names, and how each is built from the config."""


def _optional_positive_int(value: Any) -> bool:
    return value is None or positive_int(value)


def _flags(*names: str) -> tuple:
    return tuple((name, lambda v: isinstance(v, bool), "True or False") for name in names)


def _optional_path(name: str) -> tuple:
    return (name, lambda v: v is None or isinstance(v, (str, Path)), "a folder path or None")


SearchConfig.NESTED = {"feedback": FeedbackOptions, "ppo": PPOConfig, "llm": LLMOptions}
SearchConfig.CHECKS = (
    ("task", lambda v: isinstance(v, str) and bool(v), "a task name (see `rf-gym tasks`)"),
    ("designer", lambda v: isinstance(v, str) and bool(v), "a designer's name (see "
     "rf_gym.meta.factories.DESIGNERS)"),
    ("budget", positive_int, "an integer >= 1"),
    ("frames_per_candidate", _optional_positive_int, "an integer >= 1, or None for the "
     "task's default"),
    ("seeds_per_candidate", positive_int, "an integer >= 1"),
    ("intensify_max_seeds", positive_int, "an integer >= 1"),
    ("pruner", lambda v: v in PRUNERS, f"one of {', '.join(PRUNERS)}"),
    ("score", lambda v: v is None or v in SCORES, f"one of {', '.join(SCORES)}, or None "
     "(the profile's)"),
    *((name, lambda v: v is None or isinstance(v, bool), "True, False or None (the "
       "profile's)") for name in ("self_verify", "thought_align")),
    ("pruner_startup", positive_int, "an integer >= 1"),
    ("pruner_checkpoints", positive_int, "an integer >= 1"),
    *_flags("intensify"),
)
RuntimeConfig.CHECKS = (
    ("executor", lambda v: isinstance(v, str) and bool(v), "an executor's name (see "
     "rf_gym.meta.factories.EXECUTORS)"),
    ("workers", _optional_positive_int, "an integer >= 1, or None for one per core"),
    ("ray_address", lambda v: v is None or (isinstance(v, str) and bool(v)),
     "a Ray address (host:port or auto) or None"),
    _optional_path("run_dir"), _optional_path("cache_dir"),
    *_flags("cache", "reproducible"),
)
RuntimeConfig.PATHS = ("run_dir", "cache_dir")
EpisodeConfig.CHECKS = (
    ("max_steps", _optional_positive_int, "an integer >= 1, or None for 4 x budget"),
    *_flags("strict", "resume"),
)

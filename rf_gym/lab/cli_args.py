"""The arguments of each ``rf-gym`` command: one typed dataclass per command (tyro), each
field's docstring its ``--help``, each checked as it is made (a bad value is one
:class:`~rf_gym.meta.config.ConfigError`).

``run``, ``compare`` and ``experiment`` compose the lab's config of the run or comparison
(:class:`~rf_gym.lab.run_config.RunConfig`, :class:`~rf_gym.lab.compare.CompareConfig`) with
the command's own flags: every option is a flag by its own name (nested ones as
``--ppo.num-envs``, ``--feedback.no-tips``, ``--llm.model``), in the help group of the part
that declares it (search, runtime, lab), so the command line, the Python API and a run
folder's ``config.json`` share one definition of each option.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import tyro

from rf_gym.lab.compare import CompareConfig
from rf_gym.lab.reeval import DEFAULT_SEEDS
from rf_gym.lab.runs import RunConfig
from rf_gym.meta.config import ConfigError


@dataclasses.dataclass
class TrainArgs:
    """Train one PPO policy on a task with one reward and print its score and feedback."""

    task: str = "cartpole-swingup"
    """Registered task name (see `rf-gym tasks`)."""
    reward: str = "native"
    """`native`, `sparse`, or the path of a Python file defining compute_reward(state, action)."""
    frames_per_candidate: int | None = None
    """Training frames (default: the task's own, as for a search's candidates)."""
    seed: int = 0
    """Training seed (the first, with several)."""
    seeds: int = 1
    """Seeds to train together (seed, seed + 1, ...); the score is their mean."""
    device: str = "cpu"
    """Device for the networks (physics stays on the CPU)."""
    json_out: Path | None = None
    """Also write the full result (score, curves, feedback) to this JSON file."""
    video: Path | None = None
    """Also film the trained policy (the first seed's) into this .mp4 or .webp file."""

    def __post_init__(self) -> None:
        at_least("frames_per_candidate", self.frames_per_candidate, 1, none="the task's own")
        if self.video is not None:
            from rf_gym.lab.video import VideoError, check_output

            try:
                check_output(self.video)
            except VideoError as exc:
                raise ConfigError(f"invalid option video: {exc}") from None
        at_least("seed", self.seed, 0)
        at_least("seeds", self.seeds, 1)
        try:
            import torch

            torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ConfigError(f"invalid option device={self.device!r}: must be a torch device "
                              "(cpu, cuda, cuda:1, mps)") from None
        if self.json_out is not None and (self.json_out.is_dir() or
                                          not _folder_for(self.json_out.parent)):
            raise ConfigError(f"invalid option json_out={str(self.json_out)!r}: cannot write a "
                              "file there")


def at_least(name: str, value, low: int, none: str | None = None) -> None:
    """Refuses a command's integer option below ``low`` (None allowed where ``none`` says
    what it means)."""
    if value is None and none is not None:
        return
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        also = f", or None for {none}" if none else ""
        raise ConfigError(f"invalid option {name}={value!r}: must be an integer >= {low}{also}")


def _folder_for(path: Path) -> bool:
    """Whether ``path`` is, or can be made, a folder."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return path.is_dir()


Merged = tyro.conf.arg(name="")
"""A composed config whose own fields join the command's group (its parts keep theirs)."""


@dataclasses.dataclass(frozen=True)
class RunArgs:
    """Run a reward-design search: an agent, a task, a budget of trained candidates."""

    run: Annotated[RunConfig, Merged] = dataclasses.field(default_factory=RunConfig)
    progress: bool = True
    """Show the progress bar."""


@dataclasses.dataclass
class ResumeArgs:
    """Continue a killed run from its folder: its stored settings are used, and finished
    candidates are not redone."""

    run: Path
    """The run folder."""
    agent: str | None = None
    """The searcher, when this process cannot find it by the name the run recorded (one
    that only the script which ran it had registered): package.module:ClassName or
    file.py:ClassName."""
    progress: bool = True
    """Show the progress bar."""


@dataclasses.dataclass(frozen=True)
class CompareArgs:
    """Compare searchers on one task: equal budget, designer and seeds; table and plot."""

    compare: Annotated[CompareConfig, Merged] = dataclasses.field(default_factory=CompareConfig)
    progress: bool = True
    """Show the progress bars."""


@dataclasses.dataclass(frozen=True)
class ExperimentArgs:
    """Run one of the reviewers' experiments: an ablation, the cost table, samples to a
    threshold, or the novel tasks (see `rf_gym.lab.experiments`)."""

    name: tyro.conf.Positional[str] = "feedback"
    """feedback, operators, self-verify, thought-align, costs, samples-to-threshold or novel."""
    agent: str = "mcts"
    """The searcher of the ablations."""
    threshold: float = 0.5
    """samples-to-threshold: the scaled score to reach."""
    prices: Path | None = None
    """costs: a JSON file, model -> [USD per 1M prompt tokens, per 1M completion tokens]."""
    progress: bool = True
    """Show the progress bars."""
    compare: Annotated[CompareConfig, Merged] = dataclasses.field(default_factory=CompareConfig)

    def __post_init__(self) -> None:
        if not 0 <= self.threshold <= 1:
            raise ConfigError(f"invalid option threshold={self.threshold!r}: a scaled score, "
                              "in [0, 1]")


@dataclasses.dataclass
class ReevalArgs:
    """Retrain a run's best reward (or any node's) on fresh seeds; its mean ± std becomes the
    run's score."""

    run: Path
    """The run folder."""
    node: int | None = None
    """The node to re-evaluate (default: the run's best)."""
    seeds: int = DEFAULT_SEEDS
    """How many fresh seeds (0 .. seeds-1)."""
    workers: int | None = None
    """Parallel trainings (default: one per core)."""

    def __post_init__(self) -> None:
        at_least("node", self.node, 1, none="the best")
        at_least("seeds", self.seeds, 1)
        at_least("workers", self.workers, 1, none="one per core")


@dataclasses.dataclass
class ReportArgs:
    """Write a run's (or a comparison's) self-contained HTML report: the tree, and each
    node's thought, code diff, feedback, curves, tokens and cost."""

    run: Path
    """A run folder or a comparison folder."""


@dataclasses.dataclass
class PinnedArgs:
    """Run any command with pinned float kernels (the same floats on any x86-64 machine):
    `rf-gym pinned -- python my_search.py`."""


@dataclasses.dataclass
class ShowArgs:
    """Show a run folder: its settings, its tree and its best candidate."""

    run: Path
    """The run folder."""
    code: bool = True
    """Print the best candidate's code."""

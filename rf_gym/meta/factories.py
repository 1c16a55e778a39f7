"""The parts of a search named by a config: its task spec, its designer, its executor.

Each ``make_*`` turns a name the options give (:mod:`rf_gym.meta.config`) into the object, or
raises a :class:`~rf_gym.meta.config.ConfigError` naming the option and what is allowed.
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from typing import Any

import envs
from rf_gym.designers import Designer, LLMDesigner, ProgrammaticDesigner
from rf_gym.executors.base import Executor, InlineExecutor
from rf_gym.executors.cache import CachedExecutor, TrainingCache
from rf_gym.executors.process_executor import ProcessExecutor
from rf_gym.meta.config import ConfigError, RuntimeConfig, SearchConfig
from rf_gym.training import numerics

LLM_CACHE_DIR = "llm_cache"
"""Run-folder subfolder of the LLM response cache."""


def make_task(name: str) -> envs.TaskSpec:
    """The registered task ``name``."""
    try:
        return envs.make_task(name)
    except KeyError as exc:
        raise ConfigError(f"invalid option task={name!r}: {exc.args[0]}") from None


def _llm_designer(config: SearchConfig, runtime: RuntimeConfig) -> Designer:
    llm = config.llm
    cache = None if runtime.run_dir is None else runtime.run_dir / LLM_CACHE_DIR
    return LLMDesigner(base_url=llm.base_url, model=llm.model, temperature=llm.temperature,
                       request_timeout=llm.request_timeout, max_tokens=llm.max_tokens,
                       cache_dir=cache)


DESIGNERS: dict[str, Callable[[SearchConfig, RuntimeConfig], Designer]] = {
    "programmatic": lambda config, runtime: ProgrammaticDesigner(), "llm": _llm_designer}
"""Designer names a config may give, and how each is built from the search's options and
the runtime's (the LLM response cache lives in the run folder; a
:class:`~rf_gym.designers.Designer` instance may be passed to a front end instead)."""


def _ray_executor(runtime: RuntimeConfig, task: str, workers: int) -> Executor:
    from rf_gym.executors.ray_executor import RayExecutor

    return RayExecutor(runtime.ray_address)


def _surrogate_executor(runtime: RuntimeConfig, task: str, workers: int) -> Executor:
    from rf_gym.surrogate import SurrogateExecutor

    check_surrogate_tasks([task])
    return SurrogateExecutor()


EXECUTORS: dict[str, Callable[[RuntimeConfig, str, int], Executor]] = {
    "process": lambda runtime, task, workers: ProcessExecutor(
        workers=runtime.workers or workers, reproducible=runtime.reproducible),
    "inline": lambda runtime, task, workers: InlineExecutor(),
    "ray": _ray_executor,
    "surrogate": _surrogate_executor,
}
"""Executor names the runtime options may give, and how each is built from them, the task's
name and the default number of workers (or pass an
:class:`~rf_gym.executors.base.Executor`)."""


def make_designer(config: SearchConfig, runtime: RuntimeConfig | None = None) -> Designer:
    """The designer ``config.designer`` names, built from the config's designer options."""
    build = DESIGNERS.get(config.designer)
    if build is None:
        raise ConfigError(f"invalid option designer={config.designer!r}: must be one of "
                          f"{', '.join(DESIGNERS)}, or a Designer instance")
    return build(config, runtime or RuntimeConfig())


def make_executor(config: RuntimeConfig, task: str, default_workers: int = 1) -> Executor:
    """The executor ``config.executor`` names for a search on ``task`` (``workers``
    defaults to ``default_workers``), behind the training cache unless ``config.cache`` is off
    (the surrogate never is: it trains nothing)."""
    in_pinned_process = config.executor == "inline" and numerics.is_pinned()
    if config.reproducible and config.executor not in ("process", "surrogate") \
            and not in_pinned_process:
        raise ConfigError(f"invalid option reproducible=True with executor="
                          f"{config.executor!r}: pinned float kernels need workers started "
                          "for them; use executor='process' (or run inline in a process "
                          "started with `rf-gym pinned -- ...`)")
    build = EXECUTORS.get(config.executor)
    if build is None:
        raise ConfigError(f"invalid option executor={config.executor!r}: must be one of "
                          f"{', '.join(EXECUTORS)}, or an Executor instance")
    executor = build(config, task, default_workers)
    if executor.simulated or not config.cache:
        return executor
    return CachedExecutor(executor, TrainingCache(config.cache_dir))


def check_surrogate_tasks(tasks: list[str]) -> None:
    """Refuses a task the surrogate has no recorded trainings of."""
    from rf_gym.surrogate import surrogate_tasks

    known = surrogate_tasks()
    for task in tasks:
        if task not in known:
            raise ConfigError(f"invalid option executor='surrogate' with task={task!r}: the "
                              f"surrogate has recorded trainings of {', '.join(known)} only")


def default_workers(slots: int) -> int:
    """One worker per expansion slot, at most one per core."""
    return max(1, min(slots, os.cpu_count() or 1))


def name_of(part: Any) -> str:
    """The name a config records for a task spec, designer or executor object."""
    return str(getattr(part, "name", type(part).__name__))


def check_picklable(task: envs.TaskSpec) -> None:
    """Refuses, up front, a task spec that cannot reach worker processes."""
    try:
        pickle.dumps(task)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same
        raise ConfigError(
            f"invalid option task={task.name!r}: the TaskSpec cannot be sent to training "
            f"worker processes ({type(exc).__name__}: {exc}). Give it a module-level factory "
            "(a class or a def, not a lambda or a local function), or use executor='inline'"
        ) from None

"""The task registry: ``register_task``, ``make_task``, ``list_tasks``."""

from __future__ import annotations

import difflib

from envs.spec import TaskSpec

_REGISTRY: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec, *, overwrite: bool = False) -> TaskSpec:
    """Adds a task to the registry and returns it.

    Raises:
        ValueError: a task of that name exists and ``overwrite`` is False.
    """
    if not isinstance(spec, TaskSpec):
        raise TypeError(f"register_task takes a TaskSpec, got {type(spec).__name__}")
    if spec.name in _REGISTRY and not overwrite:
        raise ValueError(f"task {spec.name!r} is already registered (pass overwrite=True)")
    _REGISTRY[spec.name] = spec
    return spec


def make_task(name: str | TaskSpec) -> TaskSpec:
    """Returns the registered :class:`TaskSpec` called ``name`` (a spec passes through).

    Raises:
        KeyError: no such task; the message lists the close matches and all registered names.
    """
    if isinstance(name, TaskSpec):
        return name
    try:
        return _REGISTRY[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), _REGISTRY, n=3)
        hint = f" Did you mean {', '.join(map(repr, close))}?" if close else ""
        raise KeyError(
            f"unknown task {name!r}.{hint} Registered tasks: {', '.join(list_tasks())}"
        ) from None


def list_tasks() -> list[str]:
    """Names of all registered tasks, sorted."""
    return sorted(_REGISTRY)

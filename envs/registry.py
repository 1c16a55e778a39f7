"""The task registry: ``register_task``, ``make_task``, ``list_tasks``, ``check_task``."""

from __future__ import annotations

import dataclasses
import difflib

import numpy as np

from envs.spec import StepResult, TaskSpec

_REGISTRY: dict[str, TaskSpec] = {}


class TaskContractError(ValueError):
    """A task whose instances do not match what its spec declares; names the field."""


def register_task(spec: TaskSpec, *, overwrite: bool = False, check: bool = True) -> TaskSpec:
    """Adds a task to the registry and returns the registered spec.

    With ``check`` (the default) one instance is built and stepped once (:func:`check_task`):
    ``action_dim`` and ``observation_dim`` left as None are read from it, and declared ones,
    the state variables' names and shapes are checked against it.

    Raises:
        ValueError: a task of that name exists and ``overwrite`` is False.
        TaskContractError: the instance does not match the spec.
    """
    if not isinstance(spec, TaskSpec):
        raise TypeError(f"register_task takes a TaskSpec, got {type(spec).__name__}")
    if spec.name in _REGISTRY and not overwrite:
        raise ValueError(f"task {spec.name!r} is already registered (pass overwrite=True)")
    if check:
        spec = check_task(spec)
    elif spec.action_dim is None or spec.observation_dim is None:
        raise TaskContractError(f"task {spec.name!r}: register with check=True to read "
                                "action_dim and observation_dim from an instance")
    _REGISTRY[spec.name] = spec
    return spec


def check_task(spec: TaskSpec) -> TaskSpec:
    """Builds one instance, resets it and steps it once with a zero action.

    Returns:
        ``spec`` with ``action_dim`` and ``observation_dim`` filled in from the instance.

    Raises:
        TaskContractError: naming the field where the instance and the spec disagree.
    """
    inst = spec.make()
    try:
        action_dim = _agree(spec, "action_dim", spec.action_dim, inst.action_dim)
        if action_dim is None:
            raise TaskContractError(f"task {spec.name!r}: action_dim is not declared and the "
                                    "instance does not say it (give TaskSpec.action_dim)")
        obs, state = inst.reset(seed=0)
        obs_dim = _agree(spec, "observation_dim", spec.observation_dim, int(np.size(obs)))
        _check_state(spec, state, "reset")
        result = inst.step(np.zeros(action_dim))
        if not isinstance(result, StepResult):
            raise TaskContractError(f"task {spec.name!r}: step() must return a StepResult, "
                                    f"got {type(result).__name__}")
        _agree(spec, "observation_dim", obs_dim, int(np.size(result.observation)))
        _check_state(spec, result.state, "step")
    finally:
        inst.close()
    return dataclasses.replace(spec, action_dim=action_dim, observation_dim=obs_dim)


def _agree(spec: TaskSpec, field: str, declared: int | None, found: int | None) -> int | None:
    if declared is not None and found is not None and declared != found:
        raise TaskContractError(f"task {spec.name!r}: {field} is declared as {declared} but "
                                f"the instance has {found}")
    return declared if declared is not None else found


def _check_state(spec: TaskSpec, state: dict, where: str) -> None:
    declared, given = set(spec.state_variables), set(state)
    if declared != given:
        raise TaskContractError(
            f"task {spec.name!r}: state_variables declares {sorted(declared)} but {where}() "
            f"returned {sorted(given)} (missing {sorted(declared - given)}, undeclared "
            f"{sorted(given - declared)})")
    for name, var in spec.state_variables.items():
        shape = tuple(np.shape(state[name]))
        if shape != tuple(var.shape):
            raise TaskContractError(f"task {spec.name!r}: state_variables[{name!r}].shape is "
                                    f"{tuple(var.shape)} but {where}() returned {shape}")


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
        raise KeyError(
            f"unknown task {name!r}.{did_you_mean(name, _REGISTRY, 3)} Registered tasks: "
            f"{', '.join(list_tasks())}"
        ) from None


def did_you_mean(word: object, choices, n: int = 2, prefix: str = "") -> str:
    """`` Did you mean 'a', 'b'?`` for up to ``n`` choices close to ``word``, each shown
    with ``prefix`` ("" when none is close). Every "did you mean" hint of rf_gym is this one."""
    close = difflib.get_close_matches(str(word), list(choices), n=n)
    return f" Did you mean {', '.join(repr(prefix + c) for c in close)}?" if close else ""


def list_tasks() -> list[str]:
    """Names of all registered tasks, sorted."""
    return sorted(_REGISTRY)

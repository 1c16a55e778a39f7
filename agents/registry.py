"""The agent registry: ``agents.make``, ``agents.list_agents``, ``agents.register``."""

from __future__ import annotations

from typing import Any

from agents.base import Agent
from envs.registry import did_you_mean

_REGISTRY: dict[str, type[Agent]] = {}


def register(name: str, cls: type[Agent], *, overwrite: bool = False) -> type[Agent]:
    """Registers an :class:`Agent` subclass under ``name``."""
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        raise TypeError(f"register takes an Agent subclass, got {cls!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"agent {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = cls
    return cls


def make(name: str, **kwargs: Any) -> Agent:
    """Builds the agent registered as ``name``; the message lists the choices if unknown."""
    return agent_class(name)(**kwargs)


def agent_class(name: str) -> type[Agent]:
    """The class registered as ``name``; the message lists the choices if unknown."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown agent {name!r}.{did_you_mean(name, _REGISTRY)} Registered agents: "
                       f"{', '.join(list_agents())}") from None


def paper_profile(name: str) -> str:
    """The profile the agent ``name`` runs under ``--profile paper``: its paper's."""
    return agent_class(name).paper_profile


def resolve_profile(agent: str, profile: str) -> str:
    """``profile`` with ``paper`` replaced by the agent's own paper profile."""
    from rf_gym.search.profiles import PAPER

    return paper_profile(agent) if profile == PAPER else profile


def list_agents() -> list[str]:
    """Registered agent names, sorted."""
    return sorted(_REGISTRY)


def describe(name: str) -> str:
    """The first line of the agent's docstring."""
    doc = (_REGISTRY[name].__doc__ or "").strip()
    return doc.splitlines()[0] if doc else ""

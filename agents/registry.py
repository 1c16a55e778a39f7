"""The agent registry: ``agents.make``, ``agents.list_agents``, ``agents.register``.

An agent is named in one of three ways, everywhere a name is taken (``agents.make``, every
``rf-gym`` command, a run folder's ``config.json``):

* a registered name (the built-ins, and whatever ``agents.register`` added in this process);
* an installed plugin's name: an entry point of the :data:`ENTRY_POINT_GROUP` group, e.g. in
  a plugin's ``pyproject.toml``: ``[project.entry-points."rf_gym.agents"]`` then
  ``hill-climber = "my_package.agents:HillClimber"``;
* an import path, ``package.module:ClassName`` (as Gymnasium's ``entry_point``), or the path
  of a Python file, ``path/to/file.py:ClassName``.

>>> agents.make("mcts", seed=0)                                 # doctest: +SKIP
>>> agents.make("my_package.agents:HillClimber", seed=0)        # doctest: +SKIP
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any

from agents.base import Agent
from envs.registry import did_you_mean

ENTRY_POINT_GROUP = "rf_gym.agents"
"""The entry-point group installed plugins name their agents in."""

_REGISTRY: dict[str, type[Agent]] = {}


def register(name: str, cls: type[Agent], *, overwrite: bool = False) -> type[Agent]:
    """Registers an :class:`Agent` subclass under ``name``."""
    _check_class(cls, f"register({name!r}, ...)")
    if name in _REGISTRY and _REGISTRY[name] is not cls and not overwrite:
        raise ValueError(f"agent {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = cls
    return cls


def make(name: str, **kwargs: Any) -> Agent:
    """Builds the agent ``name`` (a name, a plugin's name or an import path)."""
    return agent_class(name)(**kwargs)


def agent_class(name: str) -> type[Agent]:
    """The class ``name`` stands for: registered, an installed plugin's, or an import path
    (``package.module:ClassName``, ``file.py:ClassName``).

    Raises:
        KeyError: an unknown name, or an import path that does not lead to an Agent class;
            the message says which and lists the names.
    """
    if name in _REGISTRY:
        return _REGISTRY[name]
    if ":" in name:
        return _from_path(name)
    plugin = _plugins().get(name)
    if plugin is not None:
        return _check_class(_load(plugin.load, f"the plugin agent {name!r} ({plugin.value})"),
                            f"the plugin agent {name!r} ({plugin.value})")
    raise KeyError(f"unknown agent {name!r}.{did_you_mean(name, list_agents())} Agents: "
                   f"{', '.join(list_agents())}; or an import path, package.module:ClassName "
                   "or file.py:ClassName") from None


def _from_path(spec: str) -> type[Agent]:
    where, _, attr = spec.rpartition(":")
    if not where or not attr:
        raise KeyError(f"agent {spec!r}: an import path is package.module:ClassName or "
                       "file.py:ClassName")
    module = _load(lambda: _import(where), f"agent {spec!r}: importing {where}")
    try:
        cls = getattr(module, attr)
    except AttributeError:
        raise KeyError(f"agent {spec!r}: {where} has no {attr!r}") from None
    return _check_class(cls, f"agent {spec!r}")


def _import(where: str):
    if not where.endswith(".py"):
        return importlib.import_module(where)
    path = Path(where).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no file {where}")
    name = "rf_gym_agent_" + re.sub(r"\W", "_", str(path))
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    return sys.modules[name]


def _load(load, what: str):
    try:
        return load()
    except Exception as exc:  # noqa: BLE001 - whatever the user's module raised, one message
        raise KeyError(f"{what} failed: {type(exc).__name__}: {exc}") from None


def _check_class(cls: Any, what: str) -> type[Agent]:
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        raise (TypeError if what.startswith("register") else KeyError)(
            f"{what} must be an agents.Agent subclass, got {cls!r}")
    return cls


def _plugins() -> dict[str, EntryPoint]:
    """The installed plugins' agents (a registered name of the same name wins)."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def spec_of(cls: type[Agent]) -> str | None:
    """An import path that leads a fresh process to ``cls``, or None (a class defined in a
    script run as ``__main__``, or in a function)."""
    if cls.__module__ == "__main__" or "<locals>" in cls.__qualname__:
        return None
    module = sys.modules.get(cls.__module__)
    origin = getattr(module, "__file__", None)
    if cls.__module__.startswith("rf_gym_agent_") and origin:  # loaded from a file
        return f"{origin}:{cls.__qualname__}"
    return f"{cls.__module__}:{cls.__qualname__}"


def label(name: str) -> str:
    """A short name for ``name`` that can be part of a folder name: the name itself, or for
    an import path its class's ``name`` (its class name when it sets none)."""
    if ":" not in name:
        return name
    cls = agent_class(name)
    own = cls.__dict__.get("name")
    return re.sub(r"[^\w.-]", "_", own if isinstance(own, str) and own else cls.__name__)


def paper_profile(name: str) -> str:
    """The profile the agent ``name`` runs under ``--profile paper``: its paper's."""
    return agent_class(name).paper_profile


def resolve_profile(agent: str, profile: str) -> str:
    """``profile`` with ``paper`` replaced by the agent's own paper profile."""
    from rf_gym.search.profiles import PAPER

    return paper_profile(agent) if profile == PAPER else profile


def list_agents() -> list[str]:
    """Registered and installed plugins' agent names, sorted."""
    return sorted(set(_REGISTRY) | set(_plugins()))


def describe(name: str) -> str:
    """The first sentence of the agent's docstring, on one line."""
    doc = (agent_class(name).__doc__ or "").strip()
    paragraph = " ".join(doc.split("\n\n")[0].split())
    end = re.search(r"[.!?](\s|$)", paragraph)
    return paragraph[:end.end()].strip() if end else paragraph

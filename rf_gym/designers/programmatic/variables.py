"""What the programmatic designer guesses about a task from its variable table alone.

Each state variable gets a :class:`VariableReading`: a role (``goal``, ``shaping``,
``penalty`` or ``skip``), a priority, the term kinds that suit it (with preference weights),
the reductions that suit it if it is a vector, and targets or bounds read from its
description ("between 0.6 and 2", ">= 1.2", "about 1.3", "<= -15", "negative direction").
The rules look at words in the
variable's name and description and in the task description only, never at task names, so
they apply to any registered task, novel ones included.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from envs import StateVariable, TaskSpec

_NUM = r"(-?\d+(?:\.\d+)?)"
_BETWEEN = re.compile(
    rf"between {_NUM} and {_NUM}|"
    rf"(?:outside|within|inside|in) \[{_NUM}, ?{_NUM}\]"
)
_NEEDS = r"(?:needs?|wants?|requires?|must be)\s*"
_LOWER = re.compile(
    rf"(?:>=|≥|at least|{_NEEDS}>)\s*{_NUM}|{_NUM}\s*\S*\s*or "
    r"(?:more|faster|higher|above)"
)
_UPPER = re.compile(
    rf"(?:<=|≤|at most|{_NEEDS}<)\s*{_NUM}|{_NUM}\s*\S*\s*or "
    r"(?:below|less|lower|slower)"
)
_ABOUT = re.compile(rf"(?:about|around|approximately)\s*{_NUM}")
_SPEED = re.compile(rf"{_NUM}\s*m/s")
_SUCCESS_AT = re.compile(rf"success at {_NUM}")
_MOVING = re.compile(
    r"\b(?:forward|run|running|walk|walking|fast|speed|move|moving|hop|"
    r"hopping|locomotion)\b"
)
_INVERTED = re.compile(r"belly up|upside down|inverted|on its back")
_LOW = re.compile(r"\b(?:lie|lying|crouch|crawl)\b")
_CENTRE = re.compile(r"cent(?:re|er)|middle")
_NOT_CENTRE = re.compile(r"not (?:at|in|near) the (?:cent(?:re|er)|middle)")
_GENERIC_TOKENS = frozenset(
    {
        "velocity",
        "velocities",
        "angular",
        "position",
        "positions",
        "joint",
        "joints",
        "angle",
        "height",
        "value",
        "with",
    }
)


@dataclasses.dataclass(frozen=True)
class VariableReading:
    """The designer's reading of one state variable.

    Attributes:
        name: The variable.
        shape: Its shape per environment.
        role: ``"goal"``, ``"shaping"``, ``"penalty"`` or ``"skip"``.
        priority: How likely it is picked (higher first).
        kinds: Preferred term kinds, kind -> weight.
        reduces: Reductions for a vector (``("value",)`` for a scalar).
        target: Value to keep it near, if any.
        lo: Lower bound of its desired band, if any.
        hi: Upper bound of its desired band, if any.
        sign: Direction to maximize in (+1 or -1).
        scale: Its characteristic magnitude (sets temperatures, margins and scales).
    """

    name: str
    shape: tuple[int, ...]
    role: str
    priority: float
    kinds: Mapping[str, float]
    reduces: tuple[str, ...] = ("value",)
    target: float | None = None
    lo: float | None = None
    hi: float | None = None
    sign: int = 1
    scale: float = 1.0


def _bounds(text: str) -> tuple[float | None, float | None, float | None]:
    if m := _BETWEEN.search(text):
        lo, hi = (float(g) for g in m.groups() if g is not None)
        if lo < hi:
            return lo, hi, _first(_ABOUT.search(text))
    return _first(_LOWER.search(text)), _first(_UPPER.search(text)), _first(_ABOUT.search(text))


def _first(match: re.Match | None) -> float | None:
    if match is None:
        return None
    return next((float(g) for g in match.groups() if g is not None), None)


@dataclasses.dataclass(frozen=True)
class _Words:
    """What the rules read about one variable (all text lower-cased)."""

    toks: frozenset[str]
    desc: str
    task: str
    lo: float | None
    hi: float | None
    about: float | None

    def has(self, *words: str) -> bool:
        return bool(self.toks & set(words))

    @property
    def feet(self) -> bool:
        return self.has("foot", "feet", "toe", "heel")

    @property
    def velocity(self) -> bool:
        return self.has("velocity", "speed", "vel")


@dataclasses.dataclass(frozen=True)
class Rule:
    """What one rule concludes about a variable; :func:`read_variable` makes it a reading.

    Attributes:
        role: ``"goal"``, ``"shaping"``, ``"penalty"`` or ``"skip"`` (leave it out).
        priority: How likely it is picked, before the task-description bonus.
        kinds: Preferred term kinds, kind -> weight.
        reduces: Reductions if it is a vector.
        target: Value to keep it near, if any.
        lo: Lower bound of its desired band, if any.
        hi: Upper bound of its desired band, if any.
        sign: Direction to maximize in (+1 or -1).
        scale: Its characteristic magnitude, if the rule knows it.
    """

    role: str
    priority: float = 0.0
    kinds: Mapping[str, float] = dataclasses.field(default_factory=dict)
    reduces: tuple[str, ...] = ("norm",)
    target: float | None = None
    lo: float | None = None
    hi: float | None = None
    sign: int = 1
    scale: float | None = None


def _skip(w: _Words) -> Rule | None:
    return Rule(role="skip") if w.has("size", "radius", "mass") else None


def _bounded(w: _Words) -> Rule | None:
    """The description states a bound: ``between a and b``, ``>= a``, ``<= b``."""
    if w.lo is None and w.hi is None:
        return None
    two = w.lo is not None and w.hi is not None
    kinds = {"band": 3.0, "near": 2.0} if two else {"band": 3.0, "maximize": 2.0, "near": 1.0}
    return Rule(
        role="goal",
        priority=3.0,
        kinds=kinds,
        lo=w.lo,
        hi=w.hi,
        sign=-1 if w.lo is None else 1,
        target=w.about,
    )


def _negative(w: _Words) -> Rule | None:
    if "negative direction" not in w.desc:
        return None
    return Rule(role="goal", priority=2.5, kinds={"maximize": 3.0}, sign=-1)


def _upright(w: _Words) -> Rule | None:
    if not w.has("upright", "cos", "uprightness"):
        return None
    kinds = {"near": 3.0, "maximize": 2.0, "band": 1.5}
    if _INVERTED.search(w.task) and _INVERTED.search(w.desc):  # the task wants it at -1
        return Rule(role="goal", priority=3.0, target=-1.0, hi=-0.9, sign=-1, kinds=kinds)
    return Rule(role="goal", priority=3.0, target=1.0, lo=0.9, kinds=kinds)


def _direction(w: _Words) -> Rule | None:
    if "unit vector" not in w.desc and not w.has("direction", "heading"):
        return None
    return Rule(
        role="shaping",
        priority=0.4,
        kinds={"maximize": 1.0, "near": 1.0},
        reduces=("index",),
        target=1.0,
    )


def _height(w: _Words) -> Rule | None:
    if not w.has("height") or w.feet:
        return None
    if _LOW.search(w.task):  # the task wants the body low: keep it near its resting height
        return Rule(
            role="shaping",
            priority=1.0,
            target=w.about or 0.0,
            kinds={"near": 2.0, "minimize": 1.0},
        )
    return Rule(
        role="goal",
        priority=2.0,
        target=w.about or 1.0,
        kinds={"maximize": 2.0, "near": 2.0, "band": 1.0},
    )


def _forward(w: _Words) -> Rule | None:
    if not (w.velocity and w.has("forward", "speed", "linear")) or w.has("angular"):
        return None
    if not _MOVING.search(w.task):  # a task that does not move: keep still
        return Rule(role="penalty", priority=1.0, kinds={"minimize": 1.0})
    speed = _SPEED.search(w.task)
    return Rule(
        role="goal",
        priority=3.0,
        lo=float(speed[1]) if speed else 1.0,
        kinds={"maximize": 3.0, "band": 1.5},
    )


def _distance(w: _Words) -> Rule | None:
    if not w.has("distance", "dist", "error", "to", "offset", "displacement"):
        return None
    return Rule(
        role="goal",
        priority=2.5,
        target=0.0,
        reduces=("norm",),
        kinds={"minimize": 3.0, "near": 2.5},
    )


def _speeds(w: _Words) -> Rule | None:
    if not (w.velocity or w.has("velocities", "rate", "omega")):
        return None
    return Rule(role="penalty", priority=0.8, kinds={"minimize": 1.0}, reduces=("norm",))


def _counter(w: _Words) -> Rule | None:
    """A progress counter ("success at 20"): more is better, saturating at that count."""
    if not (m := _SUCCESS_AT.search(w.desc)):
        return None
    return Rule(
        role="shaping",
        priority=1.5,
        kinds={"maximize": 2.0},
        scale=float(m[1]),
        reduces=("mean",),
    )


def _centred(w: _Words) -> Rule | None:
    if not (
        w.has("position", "pos") and _CENTRE.search(w.desc) and _CENTRE.search(w.task)
    ) or _NOT_CENTRE.search(w.task):
        return None
    return Rule(role="shaping", priority=1.5, target=0.0, kinds={"minimize": 2.0, "near": 1.5})


def _by_name(w: _Words) -> Rule | None:
    """Simple name-only rules: sines, contacts, feet, tilts, joint positions."""
    if w.has("sin"):
        return Rule(role="shaping", priority=0.6, kinds={"minimize": 1.0}, target=0.0)
    if w.has("touch", "contact", "force") or w.feet:
        return Rule(
            role="shaping",
            priority=0.8 if not w.feet else 0.5,
            kinds={"maximize": 1.5},
            reduces=("mean", "index"),
        )
    if w.has("pitch", "tilt", "roll", "yaw"):
        return Rule(role="shaping", priority=1.0, target=0.0, kinds={"minimize": 1.5, "near": 1.0})
    if w.has("positions", "angles", "joint", "joints"):
        return Rule(role="penalty", priority=0.4, kinds={"minimize": 1.0}, reduces=("norm",))
    return None


_FALLBACK: Rule = Rule(
    role="shaping",
    priority=0.5,
    target=0.0,
    kinds={"maximize": 1.0, "minimize": 1.0, "near": 1.0},
    reduces=("norm", "mean", "index"),
)
_RULES = (
    _skip,
    _bounded,
    _negative,
    _upright,
    _direction,
    _height,
    _forward,
    _distance,
    _speeds,
    _counter,
    _centred,
    _by_name,
)
"""Tried in order; the first that matches decides."""


def _rule(name: str, desc: str, task_desc: str) -> Rule:
    """Role, kinds, reductions and hints for one variable (first matching rule wins)."""
    words = _Words(frozenset(name.lower().split("_")), desc, task_desc, *_bounds(desc))
    return next((r for rule in _RULES if (r := rule(words)) is not None), _FALLBACK)


def read_variable(var: StateVariable, task_description: str) -> VariableReading:
    """Reads one :class:`~envs.StateVariable` into a :class:`VariableReading`."""
    desc = f"{var.description}".lower()
    rule = _rule(var.name, desc, task_description.lower())
    if rule.role == "skip":
        return VariableReading(var.name, tuple(var.shape), "skip", 0.0, {})
    words = {t for t in var.name.lower().split("_") if len(t) >= 4} - _GENERIC_TOKENS
    priority = rule.priority * (1.5 if any(w in task_description.lower() for w in words) else 1.0)
    shape = tuple(var.shape)
    reduces = rule.reduces if shape else ("value",)
    hints = [abs(v) for v in (rule.target, rule.lo, rule.hi, rule.scale) if v is not None]
    return VariableReading(
        var.name,
        shape,
        rule.role,
        priority,
        rule.kinds,
        reduces,
        rule.target,
        rule.lo,
        rule.hi,
        rule.sign,
        max([1.0, *hints]),
    )


def read_variables(task: TaskSpec) -> dict[str, VariableReading]:
    """Profiles of the task's usable state variables (``skip`` ones left out), in order."""
    variables = tuple(task.state_variables.values())
    try:
        return dict(_readings(task.description, variables))
    except TypeError:  # a variable that cannot be hashed (a shape given as a list)
        return dict(_readings.__wrapped__(task.description, variables))


@functools.lru_cache(maxsize=64)
def _readings(description: str, variables: tuple[StateVariable, ...]
              ) -> dict[str, VariableReading]:
    """:func:`read_variables` of a description and its variables (pure: kept; the designer
    reads its task at every proposal)."""
    out = {}
    for var in variables:
        reading = read_variable(var, description)
        if reading.role != "skip":
            out[var.name] = reading
    return out

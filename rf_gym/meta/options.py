"""How an options dataclass works: checked fields, plain-value records, and parts composed.

A :class:`Part` is a frozen dataclass of options whose fields are checked as it is made (its
``CHECKS``), built from plain values and written back to them; a :class:`Composite` holds parts
beside fields of its own and takes every option by its own name, as the command line does.
:data:`Flag` gives a field its bare name as a flag in any command that composes its part.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

import tyro

from envs.registry import did_you_mean

T = TypeVar("T")
Flag = Annotated[T, tyro.conf.arg(prefix_name=False)]
"""A field whose flag is its bare name in every command that composes its part
(``--budget``, not ``--search.budget``); the part still gives it its help group."""


class ConfigError(ValueError):
    """A search option with a bad value, or an option that does not exist."""


Rule = tuple[str, Callable[[Any], bool], str]
"""An option's check: its name, its test, and what is allowed, for the error."""


def check_option(rule: Rule, value: Any) -> None:
    """Raise :class:`ConfigError` naming the option, its value and what is allowed, unless
    ``value`` passes the rule's test."""
    name, test, allowed = rule
    if not test(value):
        raise ConfigError(f"invalid option {name}={value!r}: must be {allowed}")


def nonnegative_int(value: Any) -> bool:
    """An integer >= 0 (a bool is refused)."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def positive_int(value: Any) -> bool:
    """An integer >= 1 (a bool is refused)."""
    return nonnegative_int(value) and value >= 1


class Part:
    """What every options dataclass shares: building from plain values, checking each field
    against the class's ``CHECKS`` (name, test, what is allowed), and its JSON record."""

    CHECKS: tuple[Rule, ...] = ()
    NESTED: dict[str, type] = {}
    PATHS: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for key, kind in self.NESTED.items():
            value = getattr(self, key)
            if isinstance(value, Mapping):
                object.__setattr__(self, key, _nested(kind, key, value))
            elif not isinstance(value, kind):
                raise ConfigError(f"invalid option {key}={value!r}: must be a "
                                  f"{kind.__name__} or a dict of its fields")
        for rule in self.CHECKS:
            check_option(rule, getattr(self, rule[0]))
        for name in self.PATHS:
            value = getattr(self, name)
            if value is not None and not isinstance(value, Path):
                object.__setattr__(self, name, Path(value))

    def replace(self, **options: Any):
        """A copy with ``options`` changed (checked like :meth:`from_dict`)."""
        return type(self).from_dict({**self._shallow(), **options})

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]):
        """An instance from plain values (``config.json``, keyword arguments); nested options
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


class Composite(Part):
    """Options made of parts (``NESTED``: fields that hold an options dataclass) beside
    fields of their own. :meth:`of`, :meth:`replace` and :meth:`to_flat` name every option by
    its own name, as the command line does (``budget``, not ``search.budget``)."""

    @classmethod
    def owners(cls) -> dict[str, str | None]:
        """Every option's name -> the field of the part that declares it (None: the class
        itself)."""
        out: dict[str, str | None] = {}
        for f in dataclasses.fields(cls):
            if f.name in cls.NESTED:
                out.update({g.name: f.name for g in dataclasses.fields(cls.NESTED[f.name])})
            else:
                out[f.name] = None
        return out

    @classmethod
    def of(cls, **options: Any):
        """An instance from options by their own names (a part may be given whole, by its
        field's name)."""
        return cls._build({}, options)

    def replace(self, **options: Any):
        """A copy with ``options`` (by their own names) changed."""
        return type(self)._build(self._shallow(), options)

    @classmethod
    def _build(cls, base: Mapping[str, Any], options: Mapping[str, Any]):
        owners, own, changes = cls.owners(), dict(base), {}
        for key, value in options.items():
            if key in cls.NESTED or owners.get(key, "") is None:
                own[key] = value
            elif key in owners:
                changes.setdefault(owners[key], {})[key] = value
            else:
                raise ConfigError(_unknown_message(key, list(owners)))
        for name, values in changes.items():
            part = own.get(name)
            if part is None:
                part = cls.NESTED[name]()
            elif isinstance(part, Mapping):
                part = _nested(cls.NESTED[name], name, part)
            own[name] = part.replace(**values)
        return cls.from_dict(own)

    def to_flat(self) -> dict[str, Any]:
        """JSON-ready values, every option by its own name (the inverse of :meth:`of`)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in self.NESTED:
                out.update(value.to_dict())
            else:
                out[f.name] = str(value) if isinstance(value, Path) else value
        return out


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


def split_options(options: Mapping[str, Any], parts: Sequence[type]) -> dict[type, dict[str, Any]]:
    """Keyword options sorted to the part that declares each (only parts given some); an
    option no part declares raises :class:`ConfigError` with the close matches."""
    owner = {f.name: part for part in parts for f in dataclasses.fields(part)}
    out: dict[type, dict[str, Any]] = {}
    for key, value in options.items():
        if key not in owner:
            raise ConfigError(_unknown_message(key, list(owner)))
        out.setdefault(owner[key], {})[key] = value
    return out


def compose(given: Mapping[type, Any], options: Mapping[str, Any],
            parts: Sequence[type]) -> list[Any]:
    """Each part: the instance ``given`` holds for it (or its defaults), with the
    ``options`` it declares applied."""
    split = split_options(options, parts)
    out = []
    for part in parts:
        base = given.get(part)
        if base is not None and not isinstance(base, part):
            raise ConfigError(f"invalid {part.__name__}: got a {type(base).__name__}")
        base = base or part()
        out.append(base.replace(**split[part]) if part in split else base)
    return out

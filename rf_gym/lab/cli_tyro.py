"""What the command line takes from tyro beyond its public API, in one place.

* **One-line errors.** tyro reports a bad flag or value in a box of several lines; through
  its parse-error hook (``tyro._errors.on_parse_error``, tyro 1.x) every such failure
  becomes one :class:`~rf_gym.meta.config.ConfigError`, which the command line prints as one
  ``error: ...`` line with exit status 2. Without the hook, tyro's own box is shown.
* **Help without docstring markup.** A field's docstring is its ``--help``; tyro keeps the
  docstring's line breaks and its reStructuredText. :func:`clean_help` joins the lines of a
  paragraph, writes reST roles and double backquotes as single backquotes, and names a
  field of the same dataclass by its flag (``intensify_max_seeds`` -> ``--intensify-max-seeds``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
from collections.abc import Iterator
from typing import Any

import tyro

from envs.registry import did_you_mean
from rf_gym.lab.terminal import plain
from rf_gym.meta.config import ConfigError, SearchConfig

_hooks = getattr(tyro, "_errors", None)
_docstrings = getattr(tyro, "_docstrings", None)


def flag(name: str, prefix: str = "") -> str:
    """The flag of a config field: ``--frames-per-candidate``, ``--ppo.num-envs``."""
    return f"--{prefix}{name.replace('_', '-')}"


def nested_prefixes() -> dict[type, str]:
    """The option groups (``--ppo.``, ``--feedback.``, ``--llm.``): group class -> prefix."""
    out = {}
    for field in dataclasses.fields(SearchConfig):
        kind = field.default_factory  # a group's fields default to its class's defaults
        if isinstance(kind, type) and dataclasses.is_dataclass(kind):
            out[kind] = f"{field.name}."
    return out


def flags_of(cls: type) -> list[str]:
    """Every flag a command's args class takes (nested groups with their prefix, the fields
    of a composed part by their own names; a bool field's ``--no-...`` form left out)."""
    prefixes, out = nested_prefixes(), []
    for field in dataclasses.fields(cls):
        kind = field.default_factory
        if kind in prefixes:
            out += [flag(f.name, prefixes[kind]) for f in dataclasses.fields(kind)]
        elif isinstance(kind, type) and dataclasses.is_dataclass(kind):
            out += flags_of(kind)
        else:
            out.append(flag(field.name))
    return out


def clean_help(text: str | None, cls: type | None = None) -> str | None:
    """A docstring as help text (see the module docstring)."""
    if not text:
        return text
    paragraphs = [" ".join(p.split()) for p in re.split(r"\n\s*\n", text)]
    out = plain("\n\n".join(p for p in paragraphs if p))
    if cls is not None and dataclasses.is_dataclass(cls):
        prefix = nested_prefixes().get(cls, "")
        names = {f.name for f in dataclasses.fields(cls) if "_" in f.name}
        out = re.sub(r"(?<![\w`-])([a-z]+(?:_[a-z]+)+)\b",
                     lambda m: flag(m[1], prefix) if m[1] in names else m[1], out)
    return out


def _install_help_cleaning() -> None:
    if _docstrings is None or getattr(_docstrings, "_rf_gym_cleaned", False):
        return
    field_doc, callable_doc = _docstrings.get_field_docstring, \
        _docstrings.get_callable_description

    def get_field_docstring(cls, field_name, *args, **kwargs):
        return clean_help(field_doc(cls, field_name, *args, **kwargs), cls)

    def get_callable_description(f, *args, **kwargs):
        return clean_help(callable_doc(f, *args, **kwargs)) or ""

    _docstrings.get_field_docstring = get_field_docstring
    _docstrings.get_callable_description = get_callable_description
    _docstrings._rf_gym_cleaned = True


_install_help_cleaning()


@contextlib.contextmanager
def one_line_errors(command: str | None, commands: dict[str, type]) -> Iterator[None]:
    """tyro's parse failures as one :class:`ConfigError` each, for ``rf-gym COMMAND``."""
    if _hooks is None or not hasattr(_hooks, "on_parse_error"):
        yield
        return

    def hook(event: Any) -> None:
        raise ConfigError(message(event, command, commands))

    with _hooks.on_parse_error(hook):
        yield


def message(event: Any, command: str | None, commands: dict[str, type]) -> str:
    """The one line for a tyro parse failure."""
    kind = type(event).__name__
    where = f"rf-gym {command}" if command in commands else "rf-gym"
    see = f"`{where} --help` lists {'them' if command in commands else 'the commands'}"
    argument = getattr(event, "argument", None)
    name = "/".join(argument.lowered.name_or_flags) if argument is not None else None
    if kind == "InstantiationFailure":
        return f"{name}: {_plain_value_error(event.message)}" if name else event.message
    if kind == "UnrecognizedArgs":
        token = event.tokens[0]
        if command not in commands:
            return (f"unknown command {token!r}.{did_you_mean(token, commands)} The commands "
                    f"are: {', '.join(commands)}")
        choices = flags_of(commands[command])
        what = "option" if token.startswith("-") else "value (the option before it takes none)"
        return f"{where}: unknown {what} {token!r}.{did_you_mean(token, choices)} {see}"
    if kind == "MissingArgs":
        names = ", ".join("/".join(a.arg.lowered.name_or_flags) for a in event.missing_arguments)
        return f"{where} needs {names}; {see}"
    if kind == "MissingSubcommand":
        return f"name a command: {', '.join(commands)}; {see}"
    if kind == "InvalidChoice":
        return f"{name}: {event.value!r} is not one of {', '.join(event.choices)}"
    if kind == "BadValue":
        needs = "needs a value" if event.reason == "too_few_values" else "takes no value"
        return f"{name}: {needs}; {see}"
    return f"{where}: the command line was not understood ({kind}); {see}"


_PYTHON_VALUE_ERRORS = (
    (r"invalid literal for int\(\) with base \d+: (.*)", r"\1 is not an integer"),
    (r"could not convert string to float: (.*)", r"\1 is not a number"))


_KINDS = {"FLOAT": "a number", "INT": "an integer", "None": "None", "STR": "a string",
          "True,False": "True or False"}
"""tyro's names of the kinds an optional field takes, in the words of the command line."""


def _plain_value_error(text: str) -> str:
    """Python's conversion errors in the words of the command line (one line even where tyro
    tried several kinds, as for a field that also takes None)."""
    union = re.match(r"no type matching (\S+) could be instantiated from \[(.*?)\]", text)
    if union:
        kinds = [_KINDS.get(kind.strip("{}"), kind) for kind in union[1].split("|")]
        return f"{union[2]} is not {' or '.join(kinds)}"
    for pattern, words in _PYTHON_VALUE_ERRORS:
        if re.fullmatch(pattern, text):
            return re.sub(pattern, words, text)
    return text

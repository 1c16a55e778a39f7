"""``str.format`` for reward code, without its door to attributes and items.

A format field can read attributes and items of its arguments (``"{0.__class__}"``,
``"{0[key]}"``), which would step around the attribute guard, so :func:`safe_format`
accepts fields that name an argument by position or keyword only, with any conversion and
format spec (``"{:.3f}"``, ``"c{}"``, ``"{name!r:>8}"``).
"""

from __future__ import annotations

import string
from typing import Any

from rf_gym.reward.errors import RewardCodeError
from rf_gym.reward.ordering import for_formatting
from rf_gym.reward.text_limits import MAX_SHOWN_NAME_CHARS, clip


class _PlainFormatter(string.Formatter):
    def get_field(self, field_name: str, args: Any, kwargs: Any) -> tuple[Any, str]:
        if "." in field_name or "[" in field_name:
            shown = clip(field_name, MAX_SHOWN_NAME_CHARS)
            raise RewardCodeError(
                "forbidden", f"format field {{{shown}}} reads an attribute or item; in "
                "reward code a field names an argument only ('{}', '{0}', '{name}')")
        return super().get_field(field_name, args, kwargs)


_FORMATTER = _PlainFormatter()


def safe_format(template: str, *args: Any, **kwargs: Any) -> str:
    """``template.format(*args, **kwargs)`` with plain fields only."""
    return _FORMATTER.format(template, *map(for_formatting, args),
                             **{k: for_formatting(v) for k, v in kwargs.items()})

"""The run folder's schema: its version, and the steps that bring an older folder to it.

A run folder holds ``tree.sqlite`` (the tree's settings and one JSON record per node) and,
when the lab ran it, ``config.json`` (the run's options). Both carry ``"schema":
SCHEMA_VERSION``. A folder written before the schema had a number is version 1; reading one,
:func:`upgrade_settings`, :func:`upgrade_node` and :func:`upgrade_config` turn its records
into the current version's, each change a line below, and a resumed run writes the folder
again in the current version (``SearchTree.rewrite``). A folder of a later version than this
rf_gym's is refused with :class:`SchemaError`, never misread.

Version 1 → 2:

* tree settings: their table was ``meta`` (``tree_store.read_tree`` reads either);
  ``frames`` is ``frames_per_candidate``; ``seeds_per_candidate`` (1), ``intensify`` (off),
  ``score`` (``final``) and ``profile`` (``controlled``) were implied before they were
  stored; a stored profile lacking ``score`` and ``reeval_frames`` scored by the run's
  ``score`` alone and re-evaluated at the search's frames;
* nodes: ``meta`` is ``designer_data``, whose ``variant`` entry is the node's ``variant``;
* ``config.json``: ``profile`` was ``controlled``; ``llm.max_retries`` is gone (the profile's
  retry policy decides).

Version 2 → 3:

* ``config.json``: ``max_steps``, ``strict`` and ``resume`` are gone (the meta-environment's
  own options, which the lab does not take: ``rf-gym resume`` continues a folder). The tree
  is unchanged.
"""

from __future__ import annotations

from typing import Any

from rf_gym.search.profiles import PROFILES

SCHEMA_VERSION = 3
"""The version this rf_gym writes and reads."""
SCHEMA_KEY = "schema"
"""The key of the version in the tree's settings and in ``config.json``."""
LEGACY_PROFILE = {"score": "final", "reeval_frames": "search"}
"""What a version-1 profile record that lacks these settings did (see the module)."""
EPISODE_OPTIONS_2 = ("max_steps", "strict", "resume")
"""The meta-environment's options a ``config.json`` of version 2 or older held."""


class SchemaError(ValueError):
    """A record of a schema version this rf_gym does not read."""


def version_of(record: dict[str, Any]) -> int:
    """The schema version of a settings or config record (1 when it has none)."""
    version = record.get(SCHEMA_KEY, 1)
    if not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
        raise SchemaError(f"the run folder's schema is {version!r}; this rf_gym reads "
                          f"versions 1 to {SCHEMA_VERSION} (a later one needs a later rf_gym)")
    return version


def upgrade_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """A tree's settings as version :data:`SCHEMA_VERSION` has them."""
    version = version_of(settings)
    if version == SCHEMA_VERSION:
        return settings
    out = dict(settings)
    if version < 2:
        _settings_1_to_2(out)
    out[SCHEMA_KEY] = SCHEMA_VERSION
    return out


def _settings_1_to_2(out: dict[str, Any]) -> None:
    if "frames" in out:
        out.setdefault("frames_per_candidate", out.pop("frames"))
    out.setdefault("seeds_per_candidate", 1)
    out.setdefault("intensify", False)
    out.setdefault("score", "final")
    out["profile"] = stored_profile(out.get("profile"))


def stored_profile(record: dict | None) -> dict:
    """A version-1 profile record (:meth:`~rf_gym.search.profiles.Profile.to_dict`) with
    what it implied (:data:`LEGACY_PROFILE`); none stored: the ``controlled`` profile."""
    if record is None:
        return PROFILES["controlled"].to_dict()
    return {**LEGACY_PROFILE, **record}


def upgrade_node(record: dict[str, Any], version: int) -> dict[str, Any]:
    """A node's record, of a tree at ``version``, as version :data:`SCHEMA_VERSION` has it."""
    if version >= 2 or "meta" not in record:
        return record
    out = dict(record)
    out["designer_data"] = dict(out.pop("meta"))
    out["variant"] = out["designer_data"].pop("variant", None)
    return out


def upgrade_config(record: dict[str, Any]) -> dict[str, Any]:
    """A run's ``config.json`` record as version :data:`SCHEMA_VERSION` has it."""
    version = version_of(record)
    if version == SCHEMA_VERSION:
        return record
    out = dict(record)
    if version < 2:
        out.setdefault("profile", "controlled")
        if "llm" in out:
            out["llm"] = {k: v for k, v in out["llm"].items() if k != "max_retries"}
    for key in EPISODE_OPTIONS_2:
        out.pop(key, None)
    out[SCHEMA_KEY] = SCHEMA_VERSION
    return out

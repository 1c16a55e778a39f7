"""A search tree's SQLite file: one committed transaction per node written, and the run's
settings beside them (so a killed run resumes from its last finished node)."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

from rf_gym.training import jsonio

DB_NAME = "tree.sqlite"


class UnwrittenTree(FileNotFoundError):
    """A tree file that its run created but stopped before writing the root node: it holds
    no candidate (a run killed as it started). ``rf-gym resume`` starts such a tree afresh."""


class TreeStore:
    """The open SQLite file of one tree.

    Args:
        path: The file (its folder is made if needed).
    """

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, isolation_level="DEFERRED", check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute("CREATE TABLE IF NOT EXISTS nodes "
                         "(id INTEGER PRIMARY KEY, json TEXT NOT NULL)")
        self._db.execute("CREATE TABLE IF NOT EXISTS settings "
                         "(key TEXT PRIMARY KEY, value TEXT NOT NULL)")

    def write_node(self, node_id: int, record: str) -> None:
        """Commits one node's JSON record (a new node, or one rescored by a race)."""
        with self._db:
            self._db.execute("INSERT OR REPLACE INTO nodes VALUES (?, ?)", (node_id, record))

    def rewrite(self, task: str, capacity: int, settings: dict[str, Any],
                records: list[tuple[int, str]]) -> None:
        """Replaces the whole stored tree (settings, and ``(id, JSON)`` node records) in one
        transaction, so a kill leaves the old tree or the new one, never a mix."""
        with self._db:
            self._db.execute("DELETE FROM settings")
            self._db.execute("DELETE FROM nodes")
            self._settings(task, capacity, settings)
            self._db.executemany("INSERT INTO nodes VALUES (?, ?)", records)

    def write_settings(self, task: str, capacity: int, settings: dict[str, Any]) -> None:
        """Commits the tree's task, capacity and run settings."""
        with self._db:
            self._settings(task, capacity, settings)

    def _settings(self, task: str, capacity: int, settings: dict[str, Any]) -> None:
        rows = [("task", jsonio.dumps(task)), ("capacity", jsonio.dumps(capacity))]
        rows += [(k, jsonio.dumps(v)) for k, v in settings.items()]
        self._db.executemany("INSERT OR REPLACE INTO settings VALUES (?, ?)", rows)

    def close(self) -> None:
        self._db.close()


def tree_file(path: str | Path) -> Path:
    """The tree file of ``path``: the file itself, or ``tree.sqlite`` in a run folder."""
    path = Path(path)
    return path / DB_NAME if path.is_dir() else path


def read_tree(path: Path) -> tuple[str, int, dict[str, Any], list[str]]:
    """The task, capacity, settings and node records (in id order) stored at ``path``.

    Raises:
        FileNotFoundError: No file there.
        UnwrittenTree: The file holds no root node yet.
    """
    if not path.is_file():
        raise FileNotFoundError(f"no search tree at {path}")
    db = sqlite3.connect(path)
    try:
        # "meta": older runs; neither, or no nodes table: a run stopped as it started
        table = next((t for t in ("settings", "meta") if _has_table(db, t)), None)
        settings, rows = {}, []
        if table is not None and _has_table(db, "nodes"):
            settings = {k: json.loads(v)
                        for k, v in db.execute(f"SELECT key, value FROM {table}")}
            rows = [text for (text,) in db.execute("SELECT json FROM nodes ORDER BY id")]
    finally:
        db.close()
    if "task" not in settings or not rows:
        raise UnwrittenTree(f"no search tree at {path}: the file was created but its run "
                            "stopped before writing the root node, so it holds no candidate")
    return settings.pop("task"), settings.pop("capacity"), settings, rows


def _has_table(db: sqlite3.Connection, name: str) -> bool:
    query = "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?"
    return db.execute(query, (name,)).fetchone() is not None

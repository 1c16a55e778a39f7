"""The search tree of reward candidates, its observation arrays and its SQLite persistence.

Node 0 is the root: it holds the task and no reward. Every other node is one trained (or
failed) candidate. The tree is the whole state of a search: agents read it, the observation
is made of its flat arrays, and SQLite keeps it, one committed transaction per finished node,
so a killed process loses at most the node in flight.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

ROOT = 0
NO_PARENT = -1
ELITE_SIZE = 10
DB_NAME = "tree.sqlite"

STATUS_EMPTY, STATUS_OK, STATUS_FAILED, STATUS_PRUNED = 0, 1, 2, 3
STATUS_CODES = {"ok": STATUS_OK, "failed": STATUS_FAILED, "pruned": STATUS_PRUNED}


class UnwrittenTree(FileNotFoundError):
    """A tree file that its run created but stopped before writing the root node: it holds
    no candidate (a run killed as it started). ``--resume`` starts such a tree afresh."""


@dataclasses.dataclass
class Node:
    """One reward candidate (or the root).

    Attributes:
        id: Position in the tree; the root is 0.
        parent: Parent id (``NO_PARENT`` for the root).
        operator: Operator that made it (``"root"`` for the root).
        partners: Extra nodes the operator used (crossover parents, avoided subtrees).
        depth: Distance from the root.
        thought: The design thought in prose.
        code: The reward code.
        score: Task score of the trained policy (NaN if failed or root).
        scaled_score: ``score`` scaled to ``[0, 1]`` by the task's range (0 if failed).
        status: ``"ok"``, ``"failed"`` or ``"pruned"`` (stopped early by a pruner: it has the
            score of the checkpoint where it stopped); the root is ``"ok"``.
        error: Why it failed, or None.
        failure: What failed, for a failed node (a key of
            :data:`rf_gym.training.FAILURE_KINDS`), else None.
        variant: For a mutation, its kind (``"mechanism"`` or ``"parameters"``), else None.
        feedback: The training feedback text (or the error) a designer reads.
        self_verify: The designer's rating in ``[-1, 1]`` before training.
        prompt_tokens, completion_tokens, cost: LLM usage spent on this node.
        wall_time: Seconds spent on design and training.
        frames: Training frames.
        seed: Training seed.
        designer_data: What the designer stored with the node (e.g. the programmatic
            designer's terms), JSON-serializable.
        curves: Training curves, ``name -> [[frames, value], ...]``.
    """

    id: int
    parent: int
    operator: str
    partners: tuple[int, ...] = ()
    depth: int = 0
    thought: str = ""
    code: str = ""
    score: float = math.nan
    scaled_score: float = 0.0
    status: str = "ok"
    error: str | None = None
    failure: str | None = None
    variant: str | None = None
    feedback: str = ""
    self_verify: float = 0.0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost: float = 0.0
    wall_time: float = dataclasses.field(default=0.0, compare=False)
    frames: int = 0
    seed: int = 0
    designer_data: dict[str, Any] = dataclasses.field(default_factory=dict)
    curves: dict[str, list] = dataclasses.field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Trained and scored: ``"ok"``, or ``"pruned"`` with its partial score."""
        return self.status in ("ok", "pruned")

    @property
    def pruned(self) -> bool:
        return self.status == "pruned"

    @property
    def tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens

    def to_json(self) -> str:
        record = dataclasses.asdict(self)
        record["score"] = None if math.isnan(self.score) else self.score
        return json.dumps(record)

    @classmethod
    def from_json(cls, text: str) -> Node:
        record = json.loads(text)
        record["score"] = math.nan if record["score"] is None else record["score"]
        record["partners"] = tuple(record["partners"])
        if "meta" in record:  # written before designer_data had its own name
            record["designer_data"] = record.pop("meta")
            record["variant"] = record["designer_data"].pop("variant", None)
        return cls(**record)

    def summary(self) -> str:
        score = "failed" if not self.ok else f"{self.scaled_score:.3f}"
        return f"#{self.id} {self.operator} (parent {self.parent}, depth {self.depth}): {score}"


def best_of(nodes: Iterable[Node]) -> Node | None:
    """The fully trained node with the highest scaled score (lowest id on ties), or None:
    a pruned node's partial score is not compared with finished trainings."""
    ok = [n for n in nodes if n.ok and not n.pruned]
    return max(ok, key=lambda n: (n.scaled_score, -n.id)) if ok else None


class SearchTree:
    """Nodes in id order (root first), with derived statistics and optional SQLite storage.

    Args:
        task: Task name, stored with the tree.
        capacity: Node slots of the observation arrays (``budget + 1``).
        path: SQLite file to persist to, or None to keep the tree in memory.
        settings: Run settings stored with the tree (seed, designer, budget, ...).
    """

    def __init__(self, task: str, capacity: int, path: str | Path | None = None,
                 settings: dict[str, Any] | None = None) -> None:
        self.task = task
        self.capacity = capacity
        self.settings = dict(settings or {})
        self.nodes: list[Node] = []
        self._children: list[list[int]] = []
        self._derived()
        self._db = None if path is None else _open_db(Path(path))
        if self._db is not None:
            self._write_settings()
        self._append(Node(ROOT, NO_PARENT, "root"))

    # ------------------------------------------------------------ building
    def add(self, node: Node) -> Node:
        """Appends a finished node (its id must be the next one) and commits it."""
        if node.id != len(self.nodes):
            raise ValueError(f"node id {node.id} is not the next id {len(self.nodes)}")
        if not 0 <= node.parent < len(self.nodes):
            raise ValueError(f"node {node.id}: parent {node.parent} is not in the tree")
        if len(self.nodes) >= self.capacity:
            raise ValueError(f"the tree is full ({self.capacity} slots)")
        node.depth = self.nodes[node.parent].depth + 1
        self._append(node)
        return node

    def _append(self, node: Node) -> None:
        self.nodes.append(node)
        self._children.append([])
        if node.parent != NO_PARENT:
            self._children[node.parent].append(node.id)
        if self._db is not None:
            with self._db:
                self._db.execute("INSERT OR REPLACE INTO nodes VALUES (?, ?)",
                                 (node.id, node.to_json()))

    def _derived(self) -> None:
        """Statistics kept up to date as nodes are appended (nodes never change once in)."""
        self._best: tuple[Node | None, int] = (None, 1)  # best so far, nodes scanned
        self._arrays: tuple[Mapping[str, int], dict[str, np.ndarray], int] | None = None

    def _write_settings(self) -> None:
        with self._db:
            rows = [("task", json.dumps(self.task)), ("capacity", json.dumps(self.capacity))]
            rows += [(k, json.dumps(v)) for k, v in self.settings.items()]
            self._db.executemany("INSERT OR REPLACE INTO settings VALUES (?, ?)", rows)

    @classmethod
    def load(cls, path: str | Path) -> SearchTree:
        """Rebuilds a tree from its SQLite file (or the run folder holding ``tree.sqlite``)."""
        path = Path(path)
        if path.is_dir():
            path = path / DB_NAME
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
                rows = db.execute("SELECT json FROM nodes ORDER BY id").fetchall()
        finally:
            db.close()
        if "task" not in settings or not rows:
            raise UnwrittenTree(f"no search tree at {path}: the file was created but its run "
                                "stopped before writing the root node, so it holds no "
                                "candidate")
        tree = cls.__new__(cls)
        tree.task, tree.capacity = settings.pop("task"), settings.pop("capacity")
        tree.settings, tree.nodes, tree._children, tree._db = settings, [], [], None
        tree._derived()
        for (text,) in rows:
            tree._append(Node.from_json(text))
        tree._db = _open_db(path)
        return tree

    def prefix(self, n: int) -> SearchTree:
        """A read-only in-memory view of the first ``n`` nodes (sharing the node objects)."""
        view = SearchTree.__new__(SearchTree)
        view.task, view.capacity, view.settings = self.task, self.capacity, self.settings
        view._db = None
        view.nodes = self.nodes[:max(1, n)]
        keep = len(view.nodes)
        view._children = [[c for c in kids if c < keep] for kids in self._children[:keep]]
        view._derived()
        return view

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    # -------------------------------------------------------------- queries
    def __len__(self) -> int:
        return len(self.nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self.nodes)

    def __getitem__(self, node_id: int) -> Node:
        return self.nodes[node_id]

    @property
    def candidates(self) -> list[Node]:
        """Every node but the root."""
        return self.nodes[1:]

    def children(self, node_id: int) -> list[Node]:
        return [self.nodes[i] for i in self._children[node_id]]

    def ancestors(self, node_id: int) -> list[Node]:
        """The node's ancestors, nearest first, ending with the root."""
        out, parent = [], self.nodes[node_id].parent
        while parent != NO_PARENT:
            out.append(self.nodes[parent])
            parent = self.nodes[parent].parent
        return out

    def subtree(self, node_id: int) -> list[Node]:
        """The node and all its descendants."""
        out, stack = [], [node_id]
        while stack:
            nid = stack.pop()
            out.append(self.nodes[nid])
            stack.extend(self._children[nid])
        return out

    def top_ancestors(self) -> list[int]:
        """For every node, the root child whose subtree holds it (the root maps to itself)."""
        top = [ROOT] * len(self.nodes)
        for node in self.nodes[1:]:
            top[node.id] = node.id if node.parent == ROOT else top[node.parent]
        return top

    def visits(self, node_id: int) -> int:
        """Simulations through a node: the size of its subtree (each expansion is one)."""
        return len(self.subtree(node_id))

    def ok_candidates(self) -> list[Node]:
        return [n for n in self.candidates if n.ok]

    def best(self) -> Node | None:
        """The fully trained candidate with the highest scaled score (lowest id on ties)."""
        best, scanned = self._best
        if scanned < len(self.nodes):
            best = best_of(([best] if best is not None else []) + self.nodes[scanned:])
            self._best = best, len(self.nodes)
        return best

    def best_scaled_score(self) -> float:
        best = self.best()
        return 0.0 if best is None else best.scaled_score

    def elites(self, k: int = ELITE_SIZE) -> list[Node]:
        """The top ``k`` ok candidates by scaled score, best first."""
        ok = sorted(self.ok_candidates(), key=lambda n: (-n.scaled_score, n.id))
        return ok[:k]

    def arrays(self, operator_index: Mapping[str, int]) -> dict[str, np.ndarray]:
        """Fixed-size arrays over the ``capacity`` node slots (the observation's tree part).

        Args:
            operator_index: Operator name -> its action index (unknown names, such as the
                root's, get -1).

        Returns:
            New arrays (kept ones are updated with the nodes appended since the last call,
            then copied).
        """
        if self._arrays is None or self._arrays[0] is not operator_index:
            self._arrays = operator_index, self._empty_arrays(), 0
        _, out, filled = self._arrays
        for node in self.nodes[filled:]:
            i = node.id
            out["score"][i] = node.scaled_score
            out["parent"][i] = node.parent
            out["depth"][i] = node.depth
            out["operator"][i] = operator_index.get(node.operator, -1)
            out["status"][i] = STATUS_CODES[node.status]
            out["self_verify"][i] = node.self_verify
            out["visits"][i] = 1
            while node.parent != NO_PARENT:  # one more node in each ancestor's subtree
                out["visits"][node.parent] += 1
                node = self.nodes[node.parent]
        self._arrays = operator_index, out, len(self.nodes)
        return {key: value.copy() for key, value in out.items()}

    def _empty_arrays(self) -> dict[str, np.ndarray]:
        cap = self.capacity
        return {
            "score": np.zeros(cap, np.float32),
            "parent": np.full(cap, NO_PARENT, np.int64),
            "depth": np.zeros(cap, np.int64),
            "visits": np.zeros(cap, np.int64),
            "operator": np.full(cap, -1, np.int64),
            "status": np.zeros(cap, np.int8),
            "self_verify": np.zeros(cap, np.float32),
        }

    def render(self) -> str:
        """One line per candidate, indented by depth."""
        return "\n".join("  " * (n.depth - 1) + n.summary() for n in self.candidates)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SearchTree):
            return NotImplemented
        return (self.task, self.capacity, self.nodes) == (other.task, other.capacity, other.nodes)

    __hash__ = None  # mutable

    def __repr__(self) -> str:
        return f"SearchTree(task={self.task!r}, nodes={len(self.nodes)}/{self.capacity})"


def _open_db(path: Path) -> sqlite3.Connection:
    path.parent.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(path, isolation_level="DEFERRED", check_same_thread=False)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    db.execute("CREATE TABLE IF NOT EXISTS nodes (id INTEGER PRIMARY KEY, json TEXT NOT NULL)")
    db.execute("CREATE TABLE IF NOT EXISTS settings "
               "(key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    return db


def _has_table(db: sqlite3.Connection, name: str) -> bool:
    query = "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?"
    return db.execute(query, (name,)).fetchone() is not None

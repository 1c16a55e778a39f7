"""The search tree of reward candidates, its observation arrays and its SQLite persistence.

Node 0 is the root: it holds the task and no reward. Every other node is one trained (or
failed) candidate. The tree is the whole state of a search: agents read it, the observation
is made of its flat arrays, and SQLite keeps it, one committed transaction per finished node,
so a killed process loses at most the node in flight.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rf_gym.search.node import (
    NO_PARENT,
    ROOT,
    STATUS_CODES,
    STATUS_EMPTY,
    STATUS_FAILED,
    STATUS_OK,
    STATUS_PRUNED,
    Node,
    best_of,
)
from rf_gym.search.schema import (
    SCHEMA_KEY,
    SCHEMA_VERSION,
    upgrade_node,
    upgrade_settings,
    version_of,
)
from rf_gym.search.tree_arrays import NODE_ARRAYS, NodeArray, TreeArrays
from rf_gym.search.tree_store import DB_NAME, TreeStore, UnwrittenTree, read_tree, tree_file

INCUMBENT = "incumbent"
__all__ = ["DB_NAME", "NODE_ARRAYS", "NO_PARENT", "NodeArray", "ROOT", "STATUS_CODES",
           "STATUS_EMPTY", "STATUS_FAILED", "STATUS_OK", "STATUS_PRUNED", "Node", "SearchTree",
           "UnwrittenTree", "best_of"]
"""The node's names are re-exported: a tree and its nodes are one import."""


def settings_score_kind(settings: dict[str, Any]) -> str:
    """The score definition a run's settings name (``final``, ``peak`` or ``window``); a run
    that names none scored ``final``, the only definition before the setting existed."""
    return settings.get("score", "final")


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
        self.settings = {**(settings or {}), SCHEMA_KEY: SCHEMA_VERSION}
        self.nodes: list[Node] = []
        self._children: list[list[int]] = []
        self.revision = 0
        """How many times a node already in the tree was rescored (:meth:`replace`)."""
        self.upgraded = False
        """Read from a folder of an older schema and not written since (:meth:`rewrite`)."""
        self._derived()
        self._db = None if path is None else TreeStore(Path(path))
        if self._db is not None:
            self._db.write_settings(self.task, self.capacity, self.settings)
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
        node = dataclasses.replace(node, depth=self.nodes[node.parent].depth + 1)
        self._append(node)
        return node

    def _append(self, node: Node) -> None:
        self.nodes.append(node)
        self._children.append([])
        if node.parent != NO_PARENT:
            self._children[node.parent].append(node.id)
        if self._db is not None:
            self._db.write_node(node.id, node.to_json())

    def _derived(self) -> None:
        """Statistics kept up to date as nodes are appended (a node changes once in only
        when a race gives it more seeds: :meth:`replace` then refreshes its entries)."""
        self._best: tuple[Node | None, int] = (None, 1)  # best so far, nodes scanned
        self._arrays: TreeArrays | None = None

    def replace(self, node: Node) -> Node:
        """Puts ``node`` in the place of the candidate with its id, whose seeds and score
        changed (a race), and commits it."""
        if not 0 < node.id < len(self.nodes):
            raise ValueError(f"node {node.id} is not a candidate of this tree")
        node = dataclasses.replace(node, depth=self.nodes[node.id].depth)
        self.nodes[node.id] = node
        if self._db is not None:
            self._db.write_node(node.id, node.to_json())
        self.revision += 1
        self._best = (None, 1)
        if self._arrays is not None:
            self._arrays.rescore(node)  # its other entries do not change
        return node

    @property
    def score_kind(self) -> str:
        """How the run scored its candidates (:func:`settings_score_kind`)."""
        return settings_score_kind(self.settings)

    @property
    def incumbent(self) -> int | None:
        """With intensification, the id of the candidate the search believes best (the
        winner of the last race it won); None without."""
        return self.settings.get(INCUMBENT)

    def rewrite(self) -> None:
        """Commits the settings and every node again: a tree read from a folder of an older
        schema (:attr:`upgraded`) is written in the current one before a run goes on."""
        if self._db is not None:
            self._db.rewrite(self.task, self.capacity, self.settings,
                             [(node.id, node.to_json()) for node in self.nodes])
        self.upgraded = False

    def set_incumbent(self, node_id: int) -> None:
        """Makes ``node_id`` the incumbent (committed with the tree's settings)."""
        self.settings[INCUMBENT] = int(node_id)
        if self._db is not None:
            self._db.write_settings(self.task, self.capacity, self.settings)

    @classmethod
    def load(cls, path: str | Path) -> SearchTree:
        """Rebuilds a tree from its SQLite file (or the run folder holding ``tree.sqlite``)."""
        path = tree_file(path)
        task, capacity, settings, rows = read_tree(path)
        tree = cls.__new__(cls)
        tree.task, tree.capacity = task, capacity
        version = version_of(settings)
        tree.settings, tree.nodes, tree._children, tree._db = upgrade_settings(settings), [], \
            [], None
        tree.revision, tree.upgraded = 0, version < SCHEMA_VERSION
        tree._derived()
        for text in rows:
            tree._append(Node.from_record(upgrade_node(json.loads(text), version)))
        tree._db = TreeStore(path)
        return tree

    def prefix(self, n: int) -> SearchTree:
        """A read-only in-memory view of the first ``n`` nodes (sharing the node objects)."""
        view = SearchTree.__new__(SearchTree)
        view.task, view.capacity, view.settings = self.task, self.capacity, self.settings
        view._db, view.revision, view.upgraded = None, self.revision, False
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
        """The fully trained candidate with the highest scaled score (lowest id on ties);
        with intensification, the incumbent."""
        if self.incumbent is not None and self.incumbent < len(self.nodes):
            return self.nodes[self.incumbent]
        best, scanned = self._best
        if scanned < len(self.nodes):
            best = best_of(([best] if best is not None else []) + self.nodes[scanned:])
            self._best = best, len(self.nodes)
        return best

    def best_scaled_score(self) -> float:
        best = self.best()
        return 0.0 if best is None else best.scaled_score

    def arrays(self, operator_index: Mapping[str, int]) -> dict[str, np.ndarray]:
        """Fixed-size arrays over the ``capacity`` node slots (the observation's tree part):
        new arrays, from ones kept up to date as nodes are appended (:class:`TreeArrays`).

        Args:
            operator_index: Operator name -> its action index (unknown names, such as the
                root's, get -1).
        """
        if self._arrays is None or self._arrays.operator_index is not operator_index:
            self._arrays = TreeArrays(self.capacity, operator_index, self.score_span)
        return self._arrays.refresh(self.nodes)

    @property
    def score_span(self) -> float:
        """The width of the task's score range (``score_range`` in the settings; 1 when
        none is stored), which scales a standard error as ``score`` is scaled."""
        low, high = self.settings.get("score_range", (0.0, 1.0))
        return float(high - low) or 1.0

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


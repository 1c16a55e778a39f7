"""Search tree: records, derived statistics, observation arrays, SQLite persistence."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal

import numpy as np
import pytest

from rf_gym import NO_PARENT, ROOT, Node, SearchTree, best_of
from rf_gym.search.operators import OPERATOR_INDEX
from rf_gym.search.schema import SCHEMA_KEY, SCHEMA_VERSION
from rf_gym.search.tree import STATUS_FAILED, STATUS_OK


def build(path=None, capacity=8) -> SearchTree:
    tree = SearchTree("cartpole-swingup", capacity, path, settings={"seed": 3})
    tree.add(Node(1, ROOT, "init", code="a", scaled_score=0.2, score=200.0))
    tree.add(Node(2, ROOT, "init", code="b", scaled_score=0.5, score=500.0))
    tree.add(Node(3, 1, "mutation", code="c", scaled_score=0.7, score=700.0, self_verify=0.4))
    tree.add(Node(4, 3, "crossover", partners=(2,), status="failed", error="boom"))
    return tree


def test_structure_and_queries():
    tree = build()
    assert [n.id for n in tree.nodes] == [0, 1, 2, 3, 4]
    assert tree[ROOT].parent == NO_PARENT
    assert [n.depth for n in tree.nodes] == [0, 1, 1, 2, 3]
    assert [n.id for n in tree.ancestors(4)] == [3, 1, 0]
    assert sorted(n.id for n in tree.subtree(1)) == [1, 3, 4]
    assert tree.visits(ROOT) == 5 and tree.visits(1) == 3 and tree.visits(2) == 1
    assert tree.best().id == 3
    from rf_gym.search.operators import elite_set

    assert elite_set(tree, 2) == [3, 2]  # RF-Agent's elites: by own score, failed at 0


def test_add_rejects_bad_nodes():
    tree = build()
    with pytest.raises(ValueError, match="not the next id 5"):
        tree.add(Node(7, ROOT, "init"))
    with pytest.raises(ValueError, match="parent 9 is not in the tree"):
        tree.add(Node(5, 9, "mutation"))
    tree = SearchTree("t", 2)
    tree.add(Node(1, ROOT, "init"))
    with pytest.raises(ValueError, match="full"):
        tree.add(Node(2, ROOT, "init"))


def test_arrays_are_fixed_size_and_match_nodes():
    arrays = build(capacity=8).arrays(OPERATOR_INDEX)
    assert all(a.shape == (8,) for a in arrays.values())
    np.testing.assert_array_equal(arrays["parent"][:5], [-1, 0, 0, 1, 3])
    np.testing.assert_array_equal(arrays["parent"][5:], [-1, -1, -1])
    np.testing.assert_array_equal(arrays["status"][:6], [1, 1, 1, 1, STATUS_FAILED, 0])
    np.testing.assert_array_equal(arrays["visits"][:5], [5, 3, 1, 2, 1])
    np.testing.assert_array_equal(arrays["operator"][:5], [-1, 0, 0, 1, 2])
    assert arrays["score"][3] == pytest.approx(0.7)
    assert arrays["self_verify"][3] == pytest.approx(0.4)
    assert arrays["status"][1] == STATUS_OK


def test_sqlite_round_trip(tmp_path):
    tree = build(tmp_path / "tree.sqlite")
    tree.close()
    loaded = SearchTree.load(tmp_path)
    assert len(loaded) == 5 and loaded.settings == {"seed": 3, SCHEMA_KEY: SCHEMA_VERSION}
    for a, b in zip(build().nodes, loaded.nodes, strict=True):
        assert (a.id, a.parent, a.code, a.status, a.partners) == (
            b.id, b.parent, b.code, b.status, b.partners)
        assert (math.isnan(a.score) and math.isnan(b.score)) or a.score == b.score
    loaded.add(Node(5, 2, "mutation", code="e"))
    loaded.close()
    assert SearchTree.load(tmp_path)[5].code == "e"


def test_load_missing_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="no search tree at"):
        SearchTree.load(tmp_path / "nowhere")


@pytest.mark.parametrize("stage", ["empty file", "tables", "settings"])
def test_a_tree_file_killed_before_its_root_is_written_holds_no_tree(tmp_path, stage):
    """A run killed as it started leaves a file without a root node: loading it says so
    (a FileNotFoundError, as for no file), it does not fail on a missing table."""
    import sqlite3

    from rf_gym.search.tree import UnwrittenTree
    from rf_gym.search.tree_store import TreeStore

    path = tmp_path / "tree.sqlite"
    if stage == "empty file":
        sqlite3.connect(path).close()
    else:
        store = TreeStore(path)
        if stage == "settings":
            store.write_settings("t", 5, {})
        store.close()
    with pytest.raises(UnwrittenTree, match="stopped before writing the root node"):
        SearchTree.load(path)
    assert issubclass(UnwrittenTree, FileNotFoundError)


def _writer(path, ready):
    tree = SearchTree("t", 100, path)
    for i in range(1, 60):
        tree.add(Node(i, ROOT, "init", code=f"code {i}"))
        if i == 40:
            ready.set()
    ready.wait()
    os.kill(os.getpid(), signal.SIGKILL)


def test_killed_writer_keeps_every_committed_node(tmp_path):
    path = tmp_path / "tree.sqlite"
    ctx = mp.get_context("fork")
    ready = ctx.Event()
    proc = ctx.Process(target=_writer, args=(path, ready))
    proc.start()
    proc.join(30)
    assert proc.exitcode == -signal.SIGKILL
    loaded = SearchTree.load(path)
    assert len(loaded) >= 41
    assert [n.code for n in loaded.candidates[:40]] == [f"code {i}" for i in range(1, 41)]


def test_prefix_view_hides_newer_nodes():
    tree = build()
    view = tree.prefix(3)
    assert len(view) == 3 and [c.id for c in view.children(1)] == []
    assert view.best().id == 2


def _random_tree(seed: int, size: int = 60) -> SearchTree:
    rng = np.random.default_rng(seed)
    tree = SearchTree("cartpole-swingup", size + 1)
    operators = ["init", "mutation", "crossover", "path_reasoning", "different_thought"]
    for i in range(1, size + 1):
        status = ["ok", "failed", "pruned"][int(rng.choice(3, p=[0.7, 0.2, 0.1]))]
        score = float(rng.choice([0.25, 0.5, rng.uniform()]))  # ties on purpose
        tree.add(Node(i, int(rng.integers(i)), str(rng.choice(operators)), status=status,
                      scaled_score=score, self_verify=float(rng.uniform(-1, 1))))
    return tree


@pytest.mark.parametrize("seed", range(5))
def test_kept_statistics_equal_a_recount_at_every_size(seed):
    """The best node and the arrays the tree keeps up to date as it grows are what a fresh
    count over its nodes gives, for the tree and for every prefix view of it."""
    full = _random_tree(seed)
    grown = SearchTree(full.task, full.capacity)
    for node in full.candidates:
        grown.add(node)
        for tree in (grown, full.prefix(len(grown))):
            assert tree.best() is best_of(tree.candidates)
            arrays = tree.arrays(OPERATOR_INDEX)
            visits = [len(tree.subtree(n.id)) for n in tree.nodes]
            np.testing.assert_array_equal(arrays["visits"][:len(tree)], visits)
            np.testing.assert_array_equal(arrays["parent"][:len(tree)],
                                          [n.parent for n in tree.nodes])
            np.testing.assert_array_equal(arrays["score"][:len(tree)],
                                          np.float32([n.scaled_score for n in tree.nodes]))
            assert not arrays["visits"][len(tree):].any()
    arrays = grown.arrays(OPERATOR_INDEX)
    arrays["visits"][:] = -7  # the caller's copy: the kept arrays are not touched
    assert grown.arrays(OPERATOR_INDEX)["visits"][ROOT] == len(grown)

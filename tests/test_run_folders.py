"""A run folder is never overwritten unasked: a second run into it is refused with one line
that names ``rf-gym resume`` and ``--overwrite``; ``--overwrite`` starts it anew, with no
candidate of the old run left. A folder written by an older rf_gym reads and resumes through
the schema's one migration step; one of a later schema is refused. Surrogate runs: the folder
is the point, not the training."""

from __future__ import annotations

import json
import sqlite3

import pytest

from rf_gym.lab.cli import main
from rf_gym.lab.run_config import load_config
from rf_gym.search.schema import LEGACY_PROFILE, SCHEMA_KEY, SCHEMA_VERSION, SchemaError
from rf_gym.search.tree import SearchTree

FAST = ["--executor", "surrogate", "--reeval-seeds", "0", "--no-progress"]


def run(folder, budget: int, *extra: str) -> int:
    return main(["run", "--budget", str(budget), "--run-dir", str(folder), "--no-report",
                 *FAST, *extra])


def test_a_second_run_into_a_run_folder_is_refused(tmp_path, capsys):
    folder = tmp_path / "run"
    assert run(folder, 4) == 0
    before = (folder / "tree.sqlite").read_bytes()
    capsys.readouterr()
    assert run(folder, 2) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert f"rf-gym resume --run {folder}" in err and "--overwrite" in err
    assert (folder / "tree.sqlite").read_bytes() == before  # untouched
    assert len(list((folder / "candidates").iterdir())) == 4


def test_overwrite_clears_the_folder_candidates_included(tmp_path):
    folder = tmp_path / "run"
    assert run(folder, 4) == 0
    assert run(folder, 2, "--overwrite") == 0
    assert sorted(p.name for p in (folder / "candidates").iterdir()) == ["0001", "0002"]
    assert json.loads((folder / "summary.json").read_text())["candidates"] == 2
    assert json.loads((folder / "config.json").read_text())["budget"] == 2


def test_a_folder_of_other_files_is_refused_even_with_overwrite(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    assert run(folder, 2, "--overwrite") == 2
    assert "not a run's" in capsys.readouterr().err
    assert (folder / "notes.txt").read_text() == "keep me"


def test_a_comparison_is_refused_before_any_of_its_runs_starts(tmp_path, capsys):
    argv = ["compare", "--agents", "random", "greedy", "--seeds", "0", "--budget", "2",
            "--run-dir", str(tmp_path / "cmp"), *FAST]
    assert main(argv) == 0
    stamp = (tmp_path / "cmp" / "cartpole-swingup" / "random-s0" / "tree.sqlite").stat()
    capsys.readouterr()
    assert main(argv) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (tmp_path / "cmp" / "cartpole-swingup" / "random-s0" / "tree.sqlite").stat() == stamp
    assert main([*argv, "--overwrite"]) == 0


def test_resuming_a_finished_run_searches_nothing_and_gives_its_score_again(tmp_path, capsys):
    """A finished run resumed: no slot acts (its budget is spent), the tree stays as it was,
    and the run ends as it did, with its re-evaluation (from the cache) and summary."""
    folder = tmp_path / "run"
    assert run(folder, 2, "--agent", "random") == 0
    before = list(SearchTree.load(folder))
    capsys.readouterr()
    assert main(["resume", "--run", str(folder), "--no-progress"]) == 0, capsys.readouterr()
    assert list(SearchTree.load(folder)) == before
    assert json.loads((folder / "summary.json").read_text())["candidates"] == 2


# ------------------------------------------------------------------ the schema of a folder
def _as_version_2(folder) -> None:
    """Rewrites a run folder's records as rf_gym wrote them at schema version 2: its
    config.json held the meta-environment's own options too."""
    db = sqlite3.connect(folder / "tree.sqlite")
    with db:
        db.execute("UPDATE settings SET value = '2' WHERE key = ?", (SCHEMA_KEY,))
    db.close()
    config = json.loads((folder / "config.json").read_text())
    config.update({SCHEMA_KEY: 2, "max_steps": None, "strict": False, "resume": True})
    (folder / "config.json").write_text(json.dumps(config))


def _as_version_1(folder) -> None:
    """Rewrites a run folder's records as rf_gym wrote them before the schema had a number
    (version 1, :mod:`rf_gym.search.schema`): every change since, undone."""
    _as_version_2(folder)
    db = sqlite3.connect(folder / "tree.sqlite")
    with db:
        settings = {k: json.loads(v) for k, v in db.execute("SELECT key, value FROM settings")}
        for key in (SCHEMA_KEY, "seeds_per_candidate", "intensify", "score"):
            db.execute("DELETE FROM settings WHERE key = ?", (key,))
        db.execute("DELETE FROM settings WHERE key = 'frames_per_candidate'")
        db.execute("INSERT INTO settings VALUES ('frames', ?)",
                   (json.dumps(settings["frames_per_candidate"]),))
        profile = {k: v for k, v in settings["profile"].items() if k not in LEGACY_PROFILE}
        db.execute("UPDATE settings SET value = ? WHERE key = 'profile'", (json.dumps(profile),))
        for node_id, text in list(db.execute("SELECT id, json FROM nodes")):
            record = json.loads(text)
            record["meta"] = {**record.pop("designer_data"), "variant": record.pop("variant")}
            db.execute("UPDATE nodes SET json = ? WHERE id = ?", (json.dumps(record), node_id))
    db.close()
    config = json.loads((folder / "config.json").read_text())
    del config[SCHEMA_KEY], config["profile"]
    (folder / "config.json").write_text(json.dumps(config))


@pytest.mark.parametrize("version", [1, 2])
def test_a_folder_of_an_older_schema_reads_and_resumes_as_it_was_written(tmp_path, version):
    """The migration steps bring a version-1 or version-2 folder to the current schema: its
    tree reads back node for node, its settings as they are written now, and it resumes."""
    folder = tmp_path / "run"
    assert run(folder, 4, "--profile", "controlled", "--slots", "1", "--agent", "random",
               "--seed", "1") == 0  # a mutation among its nodes; a profile as version 1 had
    now = SearchTree.load(folder)
    nodes, settings = list(now), dict(now.settings)
    now.close()
    (_as_version_1 if version == 1 else _as_version_2)(folder)
    old = SearchTree.load(folder)
    assert old.settings == settings and settings[SCHEMA_KEY] == SCHEMA_VERSION
    assert list(old) == nodes and any(n.variant for n in nodes[1:])
    old.close()
    assert load_config(folder).search.profile == "controlled"
    db = sqlite3.connect(folder / "tree.sqlite")
    with db:  # killed before its last node: the resume designs and adds it again
        db.execute("DELETE FROM nodes WHERE id = ?", (len(nodes) - 1,))
    db.close()
    assert main(["resume", "--run", str(folder), "--no-progress"]) == 0
    resumed = SearchTree.load(folder)
    assert list(resumed) == nodes and resumed.settings == settings
    assert not resumed.upgraded  # the resume wrote the folder in the current schema
    resumed.close()
    assert json.loads((folder / "config.json").read_text())[SCHEMA_KEY] == SCHEMA_VERSION


def test_a_folder_of_a_later_schema_is_refused_with_the_versions_this_one_reads(tmp_path,
                                                                                capsys):
    folder = tmp_path / "run"
    assert run(folder, 2) == 0
    db = sqlite3.connect(folder / "tree.sqlite")
    with db:
        db.execute("UPDATE settings SET value = ? WHERE key = ?", (SCHEMA_VERSION + 1,
                                                                    SCHEMA_KEY))
    db.close()
    with pytest.raises(SchemaError, match=f"versions 1 to {SCHEMA_VERSION}"):
        SearchTree.load(folder)
    capsys.readouterr()
    assert main(["show", "--run", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and f"schema is {SCHEMA_VERSION + 1}" in err, err

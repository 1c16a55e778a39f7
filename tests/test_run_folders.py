"""A run folder is never overwritten unasked: a second run into it is refused with one line
that names ``rf-gym resume`` and ``--overwrite``; ``--overwrite`` starts it anew, with no
candidate of the old run left. Surrogate runs: the folder is the point, not the training."""

from __future__ import annotations

import json

from rf_gym.lab.cli import main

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

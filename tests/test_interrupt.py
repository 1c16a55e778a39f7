"""Ctrl-C in a real ``rf-gym run``: one line, no traceback from any process, the trainings
that had finished kept in the run folder, and ``rf-gym resume`` trains none of them again.

The signal goes to the run's whole process group, as a terminal sends Ctrl-C: the search
process and its training workers."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from rf_gym.lab.cli import main
from rf_gym.lab.folders import FINISHED_NAME
from rf_gym.search.tree import SearchTree


def kept(folder: Path) -> dict[str, float]:
    """The finished trainings the run folder keeps: key -> when each was stored."""
    path = folder / FINISHED_NAME / "trainings.sqlite"
    if not path.is_file():
        return {}
    with sqlite3.connect(path, timeout=30) as db:
        try:
            return dict(db.execute("SELECT key, stored FROM trainings").fetchall())
        except sqlite3.OperationalError:  # not created yet
            return {}


def test_ctrl_c_mid_batch_keeps_what_finished_and_resume_does_not_train_it_again(tmp_path):
    folder = tmp_path / "run"
    argv = ["run", "--budget", "4", "--slots", "3", "--workers", "2",
            "--frames-per-candidate", "32768", "--no-cache", "--reeval-seeds", "0",
            "--no-progress", "--run-dir", str(folder)]
    proc = subprocess.Popen([sys.executable, "-m", "rf_gym.lab.cli", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,  # its own group, as a terminal's job
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while not kept(folder) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None, "the run ended before a training of the batch finished"
    os.killpg(proc.pid, signal.SIGINT)  # one training done, the batch's others still running
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    *told, last = err.splitlines()  # the warnings of the start, then the interruption
    assert last == f"interrupted \N{EM DASH} rf-gym resume --run {folder} continues it", err
    assert told == [line for line in told if line.startswith("warning: ")], err
    before, nodes = kept(folder), len(SearchTree.load(folder)) - 1
    assert before and nodes < 3
    assert main(["resume", "--run", str(folder), "--no-progress"]) == 0
    assert len(SearchTree.load(folder)) - 1 == 4
    after = kept(folder)
    assert len(after) == 4 and all(after[key] == stored for key, stored in before.items())

"""The live view of ``rf-gym run`` as a user sees it: in a pseudo-terminal, with the
training cache on (the default), the candidates' frames move while they train; off a
terminal the view's last line ends before the next output starts."""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import time

from rf_gym.executors.base import InlineExecutor
from rf_gym.lab.live import LiveView

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def run_in_pty(argv: list[str], timeout: float = 300.0) -> str:
    """Runs ``argv`` with a pseudo-terminal as its stdout and stderr; returns all it wrote."""
    leader, follower = pty.openpty()
    env = {**os.environ, "COLUMNS": "120", "TERM": "xterm"}
    proc = subprocess.Popen(argv, stdout=follower, stderr=follower, stdin=subprocess.DEVNULL,
                            env=env, close_fds=True)
    os.close(follower)
    out, end = b"", time.monotonic() + timeout
    while time.monotonic() < end:
        ready, _, _ = select.select([leader], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
        elif proc.poll() is not None:
            break
    proc.wait(timeout=30)
    os.close(leader)
    assert proc.returncode == 0, out.decode(errors="replace")[-3000:]
    return ANSI.sub("", out.decode(errors="replace"))


def test_the_candidates_frames_move_in_a_terminal_with_the_cache_on(tmp_path):
    text = run_in_pty([sys.executable, "-m", "rf_gym.lab.cli", "run", "--task",
                       "cartpole-swingup", "--agent", "random", "--budget", "1",
                       "--frames-per-candidate", "20000", "--workers", "1", "--reeval-seeds",
                       "0", "--run-dir", str(tmp_path / "run"), "--cache-dir",
                       str(tmp_path / "cache")])
    shown = [int(done.replace(",", "")) for done, total in
             re.findall(r"#1\s+\w+\s+([\d,]+)/([\d,]+)", text)]
    assert shown, text[-2000:]
    assert any(0 < f for f in shown), f"the frames never moved: {sorted(set(shown))}"
    totals = {int(t.replace(",", "")) for t in re.findall(r"#1\s+\w+\s+[\d,]+/([\d,]+)", text)}
    assert max(shown) <= min(totals)  # what is shown is what is trained: never past it
    assert "best: node 1" in text


def test_off_a_terminal_the_view_ends_its_line(capsys):
    with LiveView("test", 2, 1024, enabled=True) as view:
        view.watch(InlineExecutor())
        view.planned({1: ("#1", "mutation")})
        view.on_progress(1, 512, 3.0)
        view.settle(1, 3.0)
    print("run folder: next")
    out = capsys.readouterr().out
    assert "\nrun folder: next" in out


def test_the_count_moves_as_each_training_finishes_with_the_best_and_time_left():
    """A training's end is counted before its step ends, its score shown in its row."""
    from rf_gym.executors.base import TrainJob
    from rf_gym.training import TrainingPlan, TrainingResult

    view = LiveView("test", 4, 1024, enabled=False)
    view.planned({1: ("#1", "init"), 2: ("#2", "init")})
    job = TrainJob("cartpole-swingup", None, TrainingPlan(1024), job_id=2, reward_source="native")
    done = TrainingResult("cartpole-swingup", "native", True, 42.0, 0.042, [42.0], {}, 1024,
                          1.0, 0)
    view.finished(job, done)
    assert view.done == 1 and view.best == 42.0
    assert view.eta().startswith("about ") and view.eta().endswith(" left")
    assert view._cells(view.running[2])[-1] == "done: 42.0"
    assert view._cells(view.running[1])[2:] == ("starting", "no episode ended yet")
    view.finished(job, done)  # the same training told twice is counted once
    assert view.done == 1
    view.settle(2, 42.0)
    assert view.done == 2 and not view.running


def test_a_finished_training_is_shown_as_the_run_scores_it():
    """Under a peak score the view shows the curve's best point (as the tree and the
    re-evaluation hold it), not the final evaluation's score."""
    import envs
    from rf_gym.executors.base import TrainJob
    from rf_gym.lab.runs import scored_as
    from rf_gym.training import TrainingPlan, TrainingResult

    task = envs.make_task("cartpole-swingup")
    job = TrainJob("cartpole-swingup", None, TrainingPlan(1024), job_id=1, reward_source="native")
    result = TrainingResult("cartpole-swingup", "native", True, 1.7, 0.0017, [1.7],
                            {"score": [(512, 158.7), (1024, 90.0)]}, 1024, 1.0, 0)
    for kind, shown in (("peak", 158.7), ("final", 1.7)):
        view = LiveView("test", 1, 1024, score=scored_as(kind, task), enabled=False)
        view.planned({1: ("#1", "init")})
        view.finished(job, result)
        assert view.best == shown
        assert view._cells(view.running[1])[-1] == f"done: {shown:.1f}"


def test_a_re_evaluation_shows_the_mean_over_seeds_not_over_groups():
    """Two seeds trained in one job and one in another: the bar's mean is the three seeds'
    (what the run score is), not the mean of the two groups."""
    from rf_gym.executors.base import TrainJob
    from rf_gym.training import TrainingPlan, TrainingResult

    view = LiveView("re-evaluating", 3, 1024, unit="seeds", columns=("group", "seeds"),
                    enabled=False)
    view.planned({0: ("1", "0, 2"), 1: ("2", "1")})
    for job_id, seeds, score in ((0, (0, 2), 530.0), (1, (1,), 500.0)):
        job = TrainJob("cartpole-swingup", None, TrainingPlan(1024, seeds=seeds),
                       job_id=job_id, reward_source="native")
        view.finished(job, TrainingResult("cartpole-swingup", "native", True, score,
                                          score / 1000, [score], {}, 1024, 1.0, 0))
    assert view.done == 3 and view.best == (530.0 * 2 + 500.0) / 3

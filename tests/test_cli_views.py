"""What ``rf-gym tasks NAME`` and ``rf-gym show`` print: a task's state variables, score and
frames; a run's settings as a table, its tree and its score."""

from __future__ import annotations

import envs
from rf_gym.lab.cli import main


def test_a_task_by_name_shows_its_state_variables_score_and_frames(capsys):
    assert main(["tasks", "cartpole-swingup"]) == 0
    out = capsys.readouterr().out
    spec = envs.make_task("cartpole-swingup")
    for name, variable in spec.state_variables.items():
        assert any(line.split()[:1] == [name] and variable.description in line
                   for line in out.splitlines()), name
    low, high = spec.score_range
    assert f"score: {spec.score_name}, from {low:g} to {high:g}" in out
    assert f"frames per candidate: {spec.frames_per_candidate:,}" in out


def test_show_prints_the_settings_as_a_table_and_the_runs_score(tmp_path, capsys):
    folder = tmp_path / "run"
    assert main(["run", "--executor", "surrogate", "--budget", "2", "--reeval-seeds", "2",
                 "--no-progress", "--run-dir", str(folder)]) == 0
    capsys.readouterr()
    assert main(["show", "--run", str(folder), "--no-code"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    settings = lines[lines.index("settings:") + 1:]
    assert settings[0].split() == ["seed", "0"] and settings[1].split() == ["budget", "2"]
    assert "{" not in "\n".join(settings[:8])  # a table, not a dict
    assert lines[-1].startswith("run score: ") and "fresh seeds [0, 1]" in lines[-1]
    assert "predicted by the surrogate" in lines[-1]


def test_a_budget_that_cannot_pass_the_first_step_is_warned_of(tmp_path, capsys):
    argv = ["compare", "--agents", "random", "greedy", "--seeds", "0", "--executor",
            "surrogate", "--reeval-seeds", "0", "--no-progress"]
    assert main([*argv, "--budget", "4", "--run-dir", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("warning: --budget 4 is not above --slots 8") and "same tree" in err
    assert main([*argv, "--budget", "4", "--slots", "2", "--run-dir", str(tmp_path / "b")]) == 0
    assert "warning" not in capsys.readouterr().err


def test_every_normalized_score_is_defined_where_it_is_written(tmp_path):
    from rf_gym.lab.compare import write
    from rf_gym.lab.references import HUMAN_NORMALIZED, RANDOM_NORMALIZED

    row = {"task": "cartpole-swingup", "arm": "random", "random-normalized": "0.5 ± 0.1",
           "human-normalized": "-1.2 ± 0.3"}
    write(tmp_path, {"per_task": [row], "runs": [], "references": {"cartpole-swingup": {}}})
    table = (tmp_path / "per_task.md").read_text()
    assert RANDOM_NORMALIZED in table and HUMAN_NORMALIZED in table and "-1.2" in table

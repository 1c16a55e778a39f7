"""Searchers named on the command line by import path and by an installed plugin's entry
point, on every command, ``resume`` included; illegal actions reported without ``--strict``.
Surrogate runs (the searcher is the point, not the training); the agents are real ones
defined outside the package (``tests/cli_agents.py``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import agents
from rf_gym.lab.cli import main
from rf_gym.lab.runs import RunConfig, run_search
from rf_gym.search.tree import SearchTree

TESTS = Path(__file__).resolve().parent
FAST = ["--executor", "surrogate", "--reeval-seeds", "0", "--no-progress", "--no-report"]


def test_an_agent_named_by_import_path_runs_and_resumes(tmp_path, capsys):
    folder = tmp_path / "run"
    argv = ["run", "--agent", "cli_agents:AlwaysBest", "--budget", "3", "--slots", "1",
            "--run-dir", str(folder), *FAST]
    assert main(argv) == 0
    tree = SearchTree.load(folder)
    assert [n.operator for n in tree.candidates] == ["init", "mutation", "mutation"]
    assert main(["resume", "--run", str(folder), "--no-progress"]) == 0
    assert "best: node" in capsys.readouterr().out


def test_a_file_path_names_an_agent_too_and_the_default_folder_has_its_name(
        tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--agent", f"{TESTS / 'cli_agents.py'}:AlwaysBest", "--budget", "2",
                 *FAST]) == 0
    assert (tmp_path / "runs" / "cartpole-swingup-always-best-s0" / "tree.sqlite").is_file()


def test_a_bad_import_path_is_one_error_line(capsys):
    for spec, needle in (("cli_agents:Nobody", "has no 'Nobody'"),
                         ("no_such_module:X", "No module named 'no_such_module'"),
                         ("cli_agents:ROOT", "must be an agents.Agent subclass")):
        assert main(["run", "--agent", spec, "--budget", "1", *FAST]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and needle in err and len(err.splitlines()) == 1, err


def test_every_action_illegal_says_so_in_the_last_line_and_the_summary(tmp_path, capsys):
    folder = tmp_path / "run"
    assert main(["run", "--agent", "cli_agents:AlwaysIllegal", "--budget", "2",
                 "--run-dir", str(folder), *FAST]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    illegal = json.loads((folder / "summary.json").read_text())["illegal_actions_this_process"]
    assert illegal["count"] == illegal["actions"] == 2 * 4 * 8  # max_steps x slots
    assert lines[-1] == f"every action the agent took was illegal ({illegal['count']} of " \
                        f"{illegal['count']}): nothing was trained"
    assert any("mutation on node N is illegal: mutation needs a candidate node" in line
               for line in lines)


def test_some_actions_illegal_are_counted_by_kind(tmp_path, capsys):
    folder = tmp_path / "run"
    assert main(["run", "--agent", "cli_agents:InitThenIllegal", "--budget", "2",
                 "--slots", "3", "--run-dir", str(folder), *FAST]) == 0
    out = capsys.readouterr().out
    illegal = json.loads((folder / "summary.json").read_text())["illegal_actions_this_process"]
    assert illegal == {"count": 4, "actions": 6, "kinds": {
        "crossover on node N is illegal: crossover needs a candidate node, not the root": 4}}
    assert "illegal actions: 4 of the 6 actions taken trained nothing" in out


def test_a_run_of_an_agent_registered_in_its_script_resumes_in_a_fresh_process(tmp_path):
    """The run folder records the agent's class, so ``rf-gym resume`` finds the name."""
    import cli_agents

    agents.register("always-best", cli_agents.AlwaysBest, overwrite=True)
    folder = tmp_path / "run"
    cfg = RunConfig.of(agent="always-best", budget=2, slots=1, executor="surrogate",
                       reeval_seeds=0, report=False, run_dir=folder)
    run_search(cfg, progress=False)
    env = {**os.environ, "PYTHONPATH": str(TESTS)}
    done = subprocess.run([sys.executable, "-m", "rf_gym.lab.cli", "resume", "--run",
                           str(folder), "--no-progress"], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "best: node" in done.stdout


def plugin(folder: Path) -> None:
    """An installed distribution with an ``rf_gym.agents`` entry point (its metadata on
    the path, as pip leaves it)."""
    info = folder / "rfgym_demo_plugin-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rfgym-demo-plugin\n"
                                   "Version: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{agents.ENTRY_POINT_GROUP}]\n"
                                           "plugged-climber = cli_agents:AlwaysBest\n")


def test_an_installed_plugins_agent_is_listed_and_runs_by_name(tmp_path, monkeypatch,
                                                                capsys):
    plugin(tmp_path / "site")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    assert "plugged-climber" in agents.list_agents()
    assert main(["agents"]) == 0
    assert "plugged-climber" in capsys.readouterr().out
    assert main(["run", "--agent", "plugged-climber", "--budget", "2", "--run-dir",
                 str(tmp_path / "run"), *FAST]) == 0
    assert main(["compare", "--agents", "plugged-climber", "random", "--seeds", "0",
                 "--budget", "2", "--run-dir", str(tmp_path / "cmp"), *FAST[:-1]]) == 0

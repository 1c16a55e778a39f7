"""CLI smoke tests at a tiny budget, with real training (few frames)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import agents
import envs
from rf_gym.lab.cli import main
from rf_gym.search.tree import SearchTree

REWARD_FILE = '''
import torch

def compute_reward(state, action):
    upright = (state["pole_angle_cos"] + 1.0) / 2.0
    return upright, {"upright": upright}
'''


def test_tasks_and_agents_list_everything(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in envs.list_tasks())
    rows = {line.split()[0]: line for line in out.splitlines()[1:]}
    for name in envs.list_tasks():  # each task's training defaults are shown
        spec = envs.make_task(name)
        assert f" {spec.frames_per_candidate} " in rows[name]
    assert "clip_epsilon=0.1" in rows["cartpole-swingup"]
    assert "clip_epsilon" not in rows["cheetah-run"]
    assert "gamma=0.995" in rows["cheetah-run"] and "gamma" not in rows["cartpole-swingup"]
    assert main(["agents"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1] for line in out.splitlines()}
    assert rows == {name: agents.paper_profile(name) for name in agents.list_agents()}


def test_profiles_list_every_profile_with_its_searchers(capsys):
    from rf_gym.search.profiles import PROFILES

    assert main(["profiles"]) == 0
    out = capsys.readouterr().out
    for name, prof in PROFILES.items():
        assert f"{name}: {prof.source}" in out
        assert f"{prof.retry.attempts} attempts a candidate" in out
    assert "`--profile paper` for: mcts" in out and "for: greedy" in out


def test_train_a_reward_file(tmp_path, capsys):
    path = tmp_path / "reward.py"
    path.write_text(REWARD_FILE)
    out_json = tmp_path / "result.json"
    code = main(["train", "--task", "cartpole-swingup", "--reward", str(path),
                 "--frames-per-candidate", "2048", "--json-out", str(out_json)])
    out = capsys.readouterr().out
    assert code == 0
    assert "score (episode return):" in out and "upright (mean per step)" in out
    assert json.loads(out_json.read_text())["ok"] is True


def test_train_rejects_bad_code_before_training(tmp_path, capsys):
    path = tmp_path / "bad.py"
    path.write_text("import os\ndef compute_reward(state, action):\n    return 0, {}\n")
    assert main(["train", "--reward", str(path), "--frames", "2048"]) == 2
    err = capsys.readouterr().err
    assert "rejected; no training was started" in err and "line 1" in err


@pytest.mark.parametrize(("argv", "message"), [
    (["train", "--task", "cartpol"], "unknown task 'cartpol'"),
    (["train", "--reward", "nowhere.py"], "neither 'native', 'sparse' nor a file"),
    (["train", "--task", "ant-lie-down", "--reward", "native"], "has no native reward"),
    (["run", "--agent", "mtcs", "--budget", "1"], "unknown agent 'mtcs'"),
    (["show", "--run", "/nonexistent"], "no search tree at"),
])
def test_bad_input_gets_a_clear_error(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_run_resume_and_show(tmp_path, capsys):
    out = tmp_path / "demo"
    argv = ["run", "--task", "cartpole-swingup", "--agent", "mcts", "--budget", "3",
            "--seed", "0", "--frames-per-candidate", "1024", "--workers", "2", "--run-dir",
            str(out), "--no-progress", "--reeval-frames", "1024"]  # rf-agent's: the task's
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "best: node" in text
    last = text.strip().splitlines()[-1]  # the run's score comes last, with its seeds
    assert last.startswith("run score: ") and "fresh seeds [0, 1, 2, 3, 4]" in last
    summary = json.loads((out / "summary.json").read_text())
    assert summary["candidates"] == 3 and len(summary["best_scaled_score_curve"]) == 3
    for node_dir in sorted((out / "candidates").iterdir()):
        assert "compute_reward" in (node_dir / "reward.py").read_text()
        assert (node_dir / "feedback.txt").read_text()
    before = [n.code for n in SearchTree.load(out).nodes]
    assert main(["resume", "--run", str(out), "--no-progress"]) == 0
    assert [n.code for n in SearchTree.load(out).nodes] == before  # nothing redone
    assert main(["show", "--run", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "best: node" in shown and "profile: rf-agent; 9 attempts a candidate" in shown
    assert summary["profile"] == "rf-agent" and "score: peak" in shown
    assert summary["reevaluation"]["frames"] == 1024


def test_console_script_help():
    result = subprocess.run([sys.executable, "-m", "rf_gym.lab.cli", "--help"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0
    from rf_gym.lab.cli import COMMANDS

    for sub in COMMANDS:
        assert f"• {sub} " in result.stdout, sub
    assert "``" not in result.stdout and ":data:" not in result.stdout


@pytest.mark.parametrize(("profile", "calls"), [("paper", 1), ("controlled", 3)])
def test_run_with_the_llm_designer_against_a_loopback_server(tmp_path, monkeypatch, capsys,
                                                             profile, calls):
    """Greedy as Eureka ran it makes one call per node; the controlled profile adds
    self-verify and thought-align."""
    import fake_llm_server as fake

    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    out = tmp_path / "llm"
    with fake.FakeLLMServer() as server:
        argv = ["run", "--task", "cartpole-swingup", "--agent", "greedy", "--budget", "2",
                "--frames-per-candidate", "1024", "--workers", "1", "--designer", "llm",
                "--llm.base-url", server.base_url, "--llm.model", "fake-model", "--run-dir",
                str(out), "--no-progress", "--profile", profile, "--reeval-frames", "1024"]
        assert main(argv) == 0
        assert server.request_count == calls * 2
    tree = SearchTree.load(out)
    expected = "eureka" if profile == "paper" else "controlled"
    assert tree.settings["profile"]["name"] == expected
    assert all(n.ok and n.prompt_tokens > 0 for n in tree.candidates)
    assert (out / "llm_cache" / "chat_cache.jsonl").is_file()
    assert "best: node" in capsys.readouterr().out


BAD_INPUT_OF_EVERY_COMMAND = {  # argv, and what the message must name
    "train": (["train", "--task", "cartpol"], "cartpol"),
    "tasks": (["tasks", "--unknown-flag"], "--unknown-flag"),
    "agents": (["agents", "--unknown-flag"], "--unknown-flag"),
    "profiles": (["profiles", "--unknown-flag"], "--unknown-flag"),
    "run": (["run", "--budget", "0"], "budget"),
    "resume": (["resume", "--run", "nowhere"], "nowhere"),
    "compare": (["compare", "--agents", "mtcs", "--budget", "1", "--seeds", "0"], "mtcs"),
    "experiment": (["experiment", "ablate-everything"], "ablate-everything"),
    "reeval": (["reeval", "--run", "nowhere"], "nowhere"),
    "report": (["report", "--run", "nowhere"], "nowhere"),
    "show": (["show", "--run", "nowhere"], "nowhere"),
    "video": (["video", "--run", "nowhere"], "nowhere"),
    "pinned": (["pinned"], "needs a command"),
}
"""One bad value for each subcommand of ``rf-gym``."""


def test_every_command_is_covered_by_a_bad_input_case():
    from rf_gym.lab.cli import COMMANDS

    assert set(BAD_INPUT_OF_EVERY_COMMAND) == set(COMMANDS)


@pytest.mark.parametrize(("argv", "needle"), BAD_INPUT_OF_EVERY_COMMAND.values(),
                         ids=BAD_INPUT_OF_EVERY_COMMAND.keys())
def test_every_command_answers_bad_input_with_one_error_line_and_status_2(
        argv, needle, tmp_path, monkeypatch, capsys):
    """Whether the parser or the command finds it: one ``error:`` line naming what is
    wrong, exit status 2, no traceback."""
    monkeypatch.chdir(tmp_path)
    try:
        status = main(argv)
    except SystemExit as exc:  # the parser's own usage errors
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert needle in err and "Traceback" not in err, err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err


def test_a_bad_option_found_while_running_is_one_error_line_and_exit_2(tmp_path, capsys):
    """A ConfigError raised by a command (not by the parser) is ``error: ...``, status 2, no
    traceback."""
    argv = ["compare", "--executor", "surrogate", "--task", "walker-walk", "--budget", "2",
            "--seeds", "0", "--agents", "random", "--run-dir", str(tmp_path / "cmp"),
            "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: invalid option executor='surrogate' with task='walker-walk'")
    assert "Traceback" not in err

"""Every option of every ``rf-gym`` command, given a bad value, is answered by one
``error:`` line naming what was wrong, with exit status 2, no traceback, and no run started
or folder touched. A value an option's type accepts but its meaning does not (``--budget 0``)
is as bad as one its type refuses (``--budget abc``); where any value of its type is fine,
the bad value is one of another type."""

from __future__ import annotations

import pytest

from rf_gym.lab.cli import COMMANDS, main
from rf_gym.lab.cli_tyro import flags_of

BAD: dict[str, list[str]] = {
    "--task": ["cartpol"], "--reward": ["nowhere.py"], "--frames-per-candidate": ["0"],
    "--seed": ["-1"], "--seeds": ["0"], "--device": ["gpu9"],
    "--json-out": ["/dev/null/result.json"], "--designer": ["gpt"], "--budget": ["-3"],
    "--seeds-per-candidate": ["0"], "--intensify": ["maybe"], "--intensify-max-seeds": ["0"],
    "--executor": ["gpu"], "--ray-address": [""], "--workers": ["0"],
    "--reproducible": ["maybe"], "--cache": ["maybe"],
    "--cache-dir": ["/dev/null/cache", "--executor", "process"],
    "--pruner": ["mean"], "--pruner-startup": ["0"], "--pruner-checkpoints": ["0"],
    "--run-dir": ["/dev/null"], "--profile": ["eurekaa"], "--score": ["best"],
    "--self-verify": ["maybe"], "--thought-align": ["maybe"],
    "--feedback.trajectories": ["maybe"], "--feedback.statistics": ["maybe"],
    "--feedback.tips": ["maybe"], "--ppo.num-envs": ["0"], "--ppo.frames-per-batch": ["0"],
    "--ppo.epochs": ["0"], "--ppo.minibatch-size": ["0"], "--ppo.lr": ["-1"],
    "--ppo.anneal-lr": ["maybe"], "--ppo.anneal-from": ["1.5"], "--ppo.gamma": ["1.5"],
    "--ppo.gae-lambda": ["2"],
    "--ppo.clip-epsilon": ["0"], "--ppo.entropy-coeff": ["lots"], "--ppo.critic-coeff": ["-1"],
    "--ppo.critic-loss": ["l3"], "--ppo.max-grad-norm": ["0"], "--ppo.hidden-sizes": ["0"],
    "--ppo.activation": ["sigmoidal"], "--ppo.init-log-std": ["high"],
    "--ppo.normalize-observations": ["maybe"], "--ppo.scale-rewards": ["maybe"],
    "--ppo.backend": ["gpu"], "--ppo.physics-threads": ["0"], "--ppo.eval-episodes": ["0"],
    "--ppo.compile": ["maybe"], "--llm.base-url": ["localhost:8000", "--designer", "llm"],
    "--llm.model": ["", "--designer", "llm"], "--llm.temperature": ["-1"],
    "--llm.request-timeout": ["0"], "--llm.max-tokens": ["0"], "--slots": ["0"],
    "--agent-file": ["nowhere.zip", "--agent", "learned"], "--overwrite": ["maybe"],
    "--agent": ["mtcs"], "--operators": ["mutate"], "--reeval-seeds": ["-1"],
    "--report": ["maybe"], "--progress": ["maybe"], "--run": ["nowhere"], "--tasks": ["cartpol"],
    "--agents": ["mtcs"], "--references": ["maybe"], "--name": ["ablate-everything"],
    "--threshold": ["2"], "--prices": ["nowhere.json", "costs"], "--node": ["99"],
    "--code": ["maybe"], "--video": ["swingup.avi"], "--out": ["swingup.avi"],
    "--beside": ["human"], "--width": ["8"], "--height": ["8"], "--steps": ["0"],
    "--reeval-frames": ["0"],
    "--reeval-score": ["best"],
}
"""A bad value for each option (and the other options it needs to be read at all)."""

PER_COMMAND = {("compare", "--seeds"): ["x"], ("experiment", "--seeds"): ["x"],
               ("experiment", "--agent"): ["mtcs"]}
"""Where one flag means another thing in another command: its bad value there."""

QUICK = ["--executor", "surrogate", "--budget", "1", "--reeval-seeds", "0", "--no-progress"]
CONTEXT = {"run": QUICK, "compare": [*QUICK, "--seeds", "0", "--agents", "random"],
           "experiment": [*QUICK, "--seeds", "0"]}
"""What would make a command quick, should a bad value be let through."""

NEEDS_A_RUN = ("resume", "reeval", "report", "show", "video")

CASES = [pytest.param(command, option, id=f"{command} {option}")
         for command, (cls, _) in COMMANDS.items() for option in flags_of(cls)]


def test_every_option_has_a_bad_value():
    flags = {case.values[1] for case in CASES}
    assert not flags - set(BAD)
    assert not set(BAD) - flags, "a bad value of an option no command takes"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("finished") / "run"
    assert main(["run", "--run-dir", str(folder), "--budget", "2", *QUICK[:2], *QUICK[4:]]) == 0
    return folder


@pytest.mark.parametrize(("command", "option"), CASES)
def test_a_bad_value_is_one_error_line_with_status_2(command, option, finished_run, tmp_path,
                                                     monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    bad = PER_COMMAND.get((command, option), BAD[option])
    context = [*CONTEXT.get(command, []),
               *(["--run", str(finished_run)] if command in NEEDS_A_RUN else [])]
    given = [bad[0], *bad[1:]] if option == "--name" else [option, *bad]
    try:
        status = main([command, *context, *given])
    except SystemExit as exc:  # a parser error that escaped the one-line rule
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    named = {option, option.lstrip("-").replace("-", "_").split(".")[-1], *bad[:1]} - {""}
    assert any(name in err for name in named) or (bad[0] == "" and "no model" in err), err
    assert not list(tmp_path.iterdir()), "a bad value started a run"

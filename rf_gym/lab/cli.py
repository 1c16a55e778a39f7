"""The ``rf-gym`` command line: each command's handler, and :func:`main`, which parses one
of the argument dataclasses of :mod:`rf_gym.lab.cli_args` (tyro) and answers any bad input
with one ``error:`` line and exit status 2."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import tyro

import envs
from rf_gym.lab.catalog import (
    AgentsArgs,
    ProfilesArgs,
    TasksArgs,
    cmd_agents,
    cmd_profiles,
    cmd_tasks,
)
from rf_gym.lab.cli_args import (
    CompareArgs,
    ExperimentArgs,
    PinnedArgs,
    ReevalArgs,
    ReportArgs,
    ResumeArgs,
    RunArgs,
    ShowArgs,
    TrainArgs,
)
from rf_gym.lab.cli_tyro import one_line_errors
from rf_gym.lab.compare import CompareConfig, compare
from rf_gym.lab.folders import REPORT_NAME
from rf_gym.lab.illegal import all_illegal, report_lines
from rf_gym.lab.references import HUMAN_NORMALIZED, RANDOM_NORMALIZED
from rf_gym.lab.runs import Interrupted, RunConfig, load_config, run_search
from rf_gym.lab.terminal import printable
from rf_gym.lab.watch import VideoArgs, cmd_video
from rf_gym.meta.config import ConfigError
from rf_gym.search.schema import SchemaError
from rf_gym.training import jsonio, numerics


def _load_reward(spec: str, task: envs.TaskSpec):
    from rf_gym.reward import compile_reward

    if spec in ("native", "sparse"):
        return spec
    path = Path(spec)
    if not path.is_file():
        raise ConfigError(f"--reward: {spec!r} is neither 'native', 'sparse' nor a file")
    return compile_reward(path.read_text(), task)


def cmd_train(args: TrainArgs) -> int:
    from rf_gym.reward import RewardCodeError
    from rf_gym.training import TrainingPlan, train

    task = _task_or_error(args.task)
    try:
        reward = _load_reward(args.reward, task)
    except RewardCodeError as exc:
        print(f"The reward code was rejected; no training was started.\n{printable(exc)}",
              file=sys.stderr)
        return 2
    try:
        seeds = tuple(range(args.seed, args.seed + args.seeds))
        result = train(task, reward, TrainingPlan(args.frames_per_candidate, seeds,
                                                  device=args.device))
    except ValueError as exc:
        raise ConfigError(f"{exc}") from None
    print(f"task: {task.name}  reward: {args.reward}  frames: {result.frames}  "
          f"seed: {args.seed}  wall time: {result.wall_time:.1f} s")
    if result.ok:
        spread = (f" ± {result.score_se:.2f} (standard error over {len(result.seeds)} seeds: "
                  f"{', '.join(f'{s:.2f}' for s in result.seed_scores)})"
                  if len(result.seeds) > 1 else "")
        print(f"score ({task.score_name}): {result.score:.2f}{spread}  "
              f"scaled: {result.scaled_score:.3f}")
    print(printable(result.feedback))
    if args.video is not None and result.ok:
        _film(task, result, args)
    if args.json_out:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(jsonio.dumps({**result.to_dict(), "feedback": result.feedback}))
    return 0 if result.ok else 1


def _film(task: envs.TaskSpec, result, args: TrainArgs) -> None:
    from rf_gym.lab.video import Panel, VideoError, record

    code = None if args.reward in ("native", "sparse") else Path(args.reward).read_text()
    label = f"{Path(args.reward).name} reward, {task.score_name} {result.score:.1f}"
    try:
        info = record([Panel(task.name, result.policy, label, code)], args.video)
    except VideoError as exc:
        raise ConfigError(f"{exc}") from None
    print(f"video: {info.path} ({info.frames} frames, {info.fps:.0f} fps)")


def cmd_run(args: RunArgs) -> int:
    return _run(args.run, args.progress)


def cmd_resume(args: ResumeArgs) -> int:
    import agents

    if args.agent is not None:
        _agent_or_error(args.agent)
    try:
        cfg = load_config(args.run)
    except (FileNotFoundError, KeyError) as exc:  # a ConfigError goes on to main's one line
        raise ConfigError(f"{args.run}: {exc.args[0]}") from None
    if args.agent is not None:
        agents.register(cfg.agent, agents.agent_class(args.agent), overwrite=True)
    try:
        agents.agent_class(cfg.agent)
    except KeyError:
        raise ConfigError(f"{args.run} was run with the agent {cfg.agent!r}, which this "
                          "process does not know (the script that ran it registered it); "
                          "name its class with --agent package.module:ClassName or "
                          "file.py:ClassName") from None
    return _run(cfg, args.progress, resume=True)


def _warn(text: str) -> None:
    """A warning, on stderr, before the work starts."""
    print(f"warning: {printable(text)}", file=sys.stderr, flush=True)


def _run(cfg: RunConfig, progress: bool, resume: bool = False) -> int:
    _task_or_error(cfg.search.task)
    try:
        agent = cfg.make_agent()
        summary = run_search(cfg, agent, resume=resume, progress=progress, on_warning=_warn)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{exc.args[0]}") from None
    best, illegal = summary["best"], summary["illegal_actions_this_process"]
    print(f"run folder: {cfg.folder()}")
    if cfg.report:
        print(f"report: {cfg.folder() / REPORT_NAME}")
    if summary.get("simulated"):
        print(SURROGATE_LINE)
    print(f"candidates: {summary['candidates']} ({summary['failed']} failed)")
    for line in report_lines(illegal):
        print(printable(line))
    if best is None:
        print(f"every action the agent took was illegal ({illegal['count']} of "
              f"{illegal['actions']}): nothing was trained" if all_illegal(illegal) and
              not summary["candidates"] else "no candidate trained successfully")
        return 1
    print(f"best: node {best['id']} ({best['operator']}), score {best['score']:.2f} in the "
          f"search, scaled {best['scaled_score']:.3f} (within the task's score range: 0 to 1)")
    print(f"thought: {printable(best['thought'])}")
    reeval = summary.get("reevaluation")
    if reeval:
        scores = ", ".join(f"{jsonio.number(s):.1f}" for s in reeval["scores"])
        how = "predicted by the surrogate for" if summary.get("simulated") else "retrained on"
        print(f"run score: {jsonio.number(reeval['mean']):.2f} ± "
              f"{jsonio.number(reeval['std']):.2f}, node {best['id']} "
              f"{how} fresh seeds {reeval['seeds']} ({scores})")
    return 0


def cmd_compare(args: CompareArgs) -> int:
    cfg = _compare_config(args)
    result = compare(cfg, progress=args.progress, on_warning=_warn)
    _print_comparison(cfg, result)
    return 0


def cmd_experiment(args: ExperimentArgs) -> int:
    from rf_gym.lab.experiments import EXPERIMENTS, run_experiment

    if args.name not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {args.name!r}; choose one of "
                         f"{', '.join(EXPERIMENTS)}")
    prices = None
    if args.prices is not None:
        try:
            prices = {k: tuple(v) for k, v in json.loads(args.prices.read_text()).items()}
        except (OSError, ValueError, TypeError) as exc:
            raise ConfigError(f"--prices {args.prices}: {exc}") from None
    cfg = _compare_config(args)
    try:
        result = run_experiment(args.name, cfg, args.agent, args.threshold, prices,
                                progress=args.progress, on_warning=_warn)
    except ValueError as exc:
        raise ConfigError(f"{exc}") from None
    _print_comparison(cfg, result)
    print(f"{args.name}: {cfg.folder() / args.name}.md")
    return 0


def cmd_reeval(args: ReevalArgs) -> int:
    from rf_gym.executors.process_executor import ProcessExecutor
    from rf_gym.lab.runs import reevaluate_run

    try:
        with ProcessExecutor(workers=args.workers) as executor:
            result = reevaluate_run(args.run, executor, args.node, args.seeds)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        raise ConfigError(f"{exc.args[0]}") from None
    print(f"node {result.node}: {result.mean:.2f} ± {result.std:.2f} over seeds "
          f"{result.seeds} (scaled {result.scaled_mean:.3f} ± {result.scaled_std:.3f}); "
          f"its search training scored {result.search_score:.2f}")
    return 0


def cmd_report(args: ReportArgs) -> int:
    from rf_gym.lab.report import ReportError, write_report

    try:
        path = write_report(args.run)
    except ReportError as exc:
        raise ConfigError(f"{exc}") from None
    print(f"report: {path}")
    return 0


def _compare_config(args: CompareArgs | ExperimentArgs) -> CompareConfig:
    """The comparison ``args`` names, its tasks and agents known to this process."""
    cfg = args.compare
    for task in cfg.task_list():
        _task_or_error(task)
    for agent in cfg.agents:
        _agent_or_error(agent, "--agents")
    if getattr(args, "agent", None):
        _agent_or_error(args.agent)
    return cfg


def _agent_or_error(name: str, flag: str = "--agent") -> None:
    import agents

    try:
        agents.agent_class(name)
    except KeyError as exc:
        raise ConfigError(f"{flag}: {exc.args[0]}") from None


SURROGATE_LINE = ("executor: surrogate: every score below is predicted from the reward code; "
                  "no policy was trained")
"""The console's line for a run or a comparison made with the surrogate executor."""


def _print_comparison(cfg: CompareConfig, result: dict) -> None:
    from rf_gym.lab import stats

    if result.get("simulated"):
        print(SURROGATE_LINE)
    print(stats.markdown(result["per_task"], stats.PER_TASK_COLUMNS))
    if result.get("references"):
        print(f"\n{RANDOM_NORMALIZED}\n{HUMAN_NORMALIZED}")
    if "aggregate" in result:
        print("\nrandom-normalized score, 95% stratified-bootstrap CIs:")
        print(stats.markdown(stats.aggregate_rows(result["aggregate"]),
                             ["arm", "IQM", "Mean", "Median"]))
    if "training_cache" in result:
        c = result["training_cache"]
        print(f"\ntraining cache: {c['hits']} hits, {c['misses']} misses "
              f"({c['hit_rate']:.0%}), {c['seconds_saved']:.0f} s of training saved")
    print(f"folder: {cfg.folder()}")


def cmd_show(args: ShowArgs) -> int:
    from rf_gym.lab.show import show

    return show(args.run, args.code)


def _task_or_error(name: str) -> envs.TaskSpec:
    try:
        return envs.make_task(name)
    except KeyError as exc:
        raise ConfigError(f"{exc.args[0]}") from None


COMMANDS = {
    "train": (TrainArgs, cmd_train),
    "tasks": (TasksArgs, cmd_tasks),
    "agents": (AgentsArgs, cmd_agents),
    "profiles": (ProfilesArgs, cmd_profiles),
    "run": (RunArgs, cmd_run),
    "resume": (ResumeArgs, cmd_resume),
    "compare": (CompareArgs, cmd_compare),
    "experiment": (ExperimentArgs, cmd_experiment),
    "reeval": (ReevalArgs, cmd_reeval),
    "report": (ReportArgs, cmd_report),
    "show": (ShowArgs, cmd_show),
    "video": (VideoArgs, cmd_video),
    "pinned": (PinnedArgs, None),  # taken before the parser: its arguments are a command's
}


PINNED_USAGE = """usage: rf-gym pinned -- COMMAND [ARGS ...]

Runs COMMAND with pinned float kernels (the same floats on any x86-64 machine), e.g.
`rf-gym pinned -- python my_search.py`; `rf-gym run --reproducible` does this by itself."""


def cmd_pinned(command: list[str]) -> int:
    """``rf-gym pinned -- COMMAND``: COMMAND, started with the pinned environment."""
    command = command[1:] if command[:1] == ["--"] else command
    if command[:1] in (["-h"], ["--help"]):
        print(PINNED_USAGE)
        return 0
    if not command:
        return _bad_option(ConfigError("rf-gym pinned needs a command to run: rf-gym pinned "
                                       "-- COMMAND [ARGS ...]"))
    try:
        os.execvpe(command[0], command, numerics.pinned_environ())
    except OSError as exc:
        print(f"error: cannot run {command[0]!r}: {exc.strerror}", file=sys.stderr)
        return 2


ALIASES = {"train": {"--frames": "--frames-per-candidate"}}
"""Flags a command also takes under an older name (not shown in its help)."""


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``rf-gym`` console script."""
    words = list(sys.argv[1:] if argv is None else argv)
    if words[:1] == ["pinned"]:
        return cmd_pinned(words[1:])
    command = words[0] if words and not words[0].startswith("-") else None
    old = ALIASES.get(command, {})
    words = [old.get(w.split("=")[0], w.split("=")[0]) + w[len(w.split("=")[0]):]
             if w.startswith("--") else w for w in words]
    commands = {name: cls for name, (cls, _) in COMMANDS.items()}
    try:
        with one_line_errors(command, commands):
            args = tyro.extras.subcommand_cli_from_dict(commands, args=words, prog="rf-gym")
    except ConfigError as exc:
        return _bad_option(exc)
    if argv is None and _reproducible(args) and not numerics.is_pinned():
        # pinned kernels for this process too (the designer's and agents' floats): libraries
        # read their variables when a process starts, so start this command again with them
        os.execve(sys.executable, [sys.executable, "-m", "rf_gym.lab.cli", *sys.argv[1:]],
                  numerics.pinned_environ())
    handler = next(fn for cls, fn in COMMANDS.values() if isinstance(args, cls))
    try:
        return handler(args)
    except (ConfigError, SchemaError) as exc:  # a bad option, or a folder of a later rf_gym
        return _bad_option(exc)
    except Interrupted as exc:  # Ctrl-C in a run: what had finished is in its folder
        print(printable(exc), file=sys.stderr)
        return INTERRUPTED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return INTERRUPTED
    except BrokenPipeError:  # `rf-gym tasks | head`: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


def _reproducible(args: object) -> bool:
    """Whether a command's arguments ask for pinned float kernels (``--reproducible``)."""
    if isinstance(args, RunArgs):
        return args.run.runtime.reproducible
    if isinstance(args, (CompareArgs, ExperimentArgs)):
        return args.compare.runtime.reproducible
    return False


INTERRUPTED = 130
"""The exit status after Ctrl-C (128 + SIGINT, as a shell reports it)."""


def _bad_option(exc: ConfigError | SchemaError) -> int:
    """A bad option's one line on stderr, and the usage-error exit status (2)."""
    print(f"error: {printable(exc)}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

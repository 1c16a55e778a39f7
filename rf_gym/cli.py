"""The ``rf-gym`` command line: one typed config dataclass per subcommand (tyro)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
import tyro

import envs


@dataclasses.dataclass
class TrainArgs:
    """Train one PPO policy on a task with one reward and print its score and feedback."""

    task: str = "cartpole-swingup"
    """Registered task name (see `rf-gym tasks`)."""
    reward: str = "native"
    """`native`, `sparse`, or the path of a Python file defining compute_reward(state, action)."""
    frames: int | None = None
    """Training frames (default: the task's own default)."""
    seed: int = 0
    """Training seed."""
    device: str = "cpu"
    """Device for the networks (physics stays on the CPU)."""
    json_out: Path | None = None
    """Also write the full result (score, curves, feedback) to this JSON file."""


@dataclasses.dataclass
class TasksArgs:
    """List the registered tasks, one line each."""


def _load_reward(spec: str, task: envs.TaskSpec):
    from rf_gym.reward import compile_reward

    if spec in ("native", "sparse"):
        return spec
    path = Path(spec)
    if not path.is_file():
        raise SystemExit(f"--reward: {spec!r} is neither 'native', 'sparse' nor a file")
    return compile_reward(path.read_text(), task)


def cmd_train(args: TrainArgs) -> int:
    from rf_gym.reward import RewardCodeError
    from rf_gym.training import train

    task = _task_or_exit(args.task)
    try:
        reward = _load_reward(args.reward, task)
    except RewardCodeError as exc:
        print(f"The reward code was rejected; no training was started.\n{exc}", file=sys.stderr)
        return 2
    try:
        result = train(task, reward, frames=args.frames, seed=args.seed, device=args.device)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"task: {task.name}  reward: {args.reward}  frames: {result.frames}  "
          f"seed: {args.seed}  wall time: {result.wall_time:.1f} s")
    if result.ok:
        print(f"score ({task.score_name}): {result.score:.2f}  scaled: {result.scaled_score:.3f}")
    print(result.feedback)
    if args.json_out:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(json.dumps({**result.to_dict(), "feedback": result.feedback}))
    return 0 if result.ok else 1


def cmd_tasks(_: TasksArgs) -> int:
    for name in envs.list_tasks():
        spec = envs.make_task(name)
        first = spec.description.split(". ")[0].rstrip(".")
        print(f"{name:<22} {spec.source:<10} {spec.score_name:<15} {first}.")
    return 0


def _task_or_exit(name: str) -> envs.TaskSpec:
    try:
        return envs.make_task(name)
    except KeyError as exc:
        raise SystemExit(f"error: {exc.args[0]}") from None


COMMANDS = {
    "train": (TrainArgs, cmd_train),
    "tasks": (TasksArgs, cmd_tasks),
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``rf-gym`` console script."""
    args = tyro.extras.subcommand_cli_from_dict(
        {name: cls for name, (cls, _) in COMMANDS.items()}, args=argv, prog="rf-gym")
    handler = next(fn for cls, fn in COMMANDS.values() if isinstance(args, cls))
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())

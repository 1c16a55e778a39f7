"""The listing commands of ``rf-gym``: the registered tasks, agents and search profiles."""

from __future__ import annotations

import dataclasses

import tyro

import envs
from rf_gym.lab.terminal import plain, printable
from rf_gym.meta.config import ConfigError


@dataclasses.dataclass
class TasksArgs:
    """List the registered tasks, one line each; with a task's name, that task: its goal,
    state variables, score and frames."""

    name: tyro.conf.Positional[str | None] = None
    """A task to show (default: list them all)."""


@dataclasses.dataclass
class AgentsArgs:
    """List the registered agents (searchers), one line each, with the profile each runs
    under `--profile paper`."""


@dataclasses.dataclass
class ProfilesArgs:
    """List the search profiles: each one's retries, LLM features and prompts."""


def cmd_tasks(args: TasksArgs) -> int:
    if args.name is not None:
        return show_task(args.name)
    print(f"{'task':<22} {'source':<10} {'simulator':<13} {'score':<17} {'frames':>8}  "
          f"{'ppo':<18} goal")
    for name in envs.list_tasks():
        spec = envs.make_task(name)
        first = spec.description.split(". ")[0].rstrip(".")
        ppo = ", ".join(f"{k}={v:g}" for k, v in spec.ppo_defaults.items()) or "-"
        print(f"{name:<22} {spec.source:<10} {envs.backend_name(spec):<13} "
              f"{spec.score_name:<17} {spec.frames_per_candidate:>8}  {ppo:<18} {first}.")
    return 0


def show_task(name: str) -> int:
    """One task: its goal, its state variables (what reward code reads), its score and the
    frames a candidate trains for."""
    try:
        spec = envs.make_task(name)
    except KeyError as exc:
        raise ConfigError(f"{exc.args[0]}") from None
    low, high = spec.score_range
    ppo = ", ".join(f"{k}={v:g}" for k, v in spec.ppo_defaults.items()) or "none"
    rewards = "native and sparse" if spec.has_native_reward else "sparse only (a novel task)"
    print(printable(f"{spec.name} ({spec.source}, {envs.backend_name(spec)})\n"
                    f"{spec.description}\n\n"
                    f"score: {spec.score_name}, from {low:g} to {high:g} (scaled to [0, 1] by "
                    f"this range), over episodes of {spec.episode_length} steps\n"
                    f"frames per candidate: {spec.frames_per_candidate:,}; its own PPO settings: "
                    f"{ppo}; rewards for reference: {rewards}\n\nstate variables (what "
                    f"compute_reward(state, action) reads):"))
    rows = [(v.name, "scalar" if not v.shape else "x".join(map(str, v.shape)), v.units or "-",
             v.description) for v in spec.state_variables.values()]
    width = [max(len(r[i]) for r in rows) for i in range(3)]
    print(printable(f"  {'name':<{width[0]}}  {'shape':<{width[1]}}  {'units':<{width[2]}}  "
                    "meaning"))
    for row in rows:
        print(printable("  " + "  ".join(f"{c:<{w}}" for c, w in zip(row, width, strict=False))
                        + f"  {row[3]}"))
    return 0


def cmd_agents(_: AgentsArgs) -> int:
    import agents

    for name in agents.list_agents():
        try:
            profile, about = agents.paper_profile(name), plain(agents.describe(name))
        except KeyError as exc:  # an installed plugin that does not load
            profile, about = "-", f"(cannot be loaded: {exc.args[0]})"
        print(printable(f"{name:<14} {profile:<11} {about}"))
    return 0


def cmd_profiles(_: ProfilesArgs) -> int:
    import agents
    from rf_gym.search.profiles import PROFILES

    for name, prof in PROFILES.items():
        users = [a for a in agents.list_agents() if agents.paper_profile(a) == name]
        r = prof.retry
        restart = f", restart after {r.restart_after}" if r.restart_after else ""
        trainings = "retried" if r.retry_training else "not retried"
        print(f"{name}: {prof.source}\n  retries: {r.attempts} attempts a candidate, feedback "
              f"{r.feedback}{restart}, failed trainings {trainings}"
              f"\n  self-verify: {prof.self_verify}; thought-align: "
              f"{'on' if prof.thought_align else 'off'}; prompts: {prof.prompts}\n"
              f"  score: {prof.score}; final re-evaluation: the {prof.reeval_frames}'s "
              "frames\n"
              f"  `--profile paper` for: {', '.join(users) or '-'}")
    return 0

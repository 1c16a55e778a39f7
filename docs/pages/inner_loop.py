"""The page of ``benchmarks/inner_loop.py``: one candidate's training against the physics,
dm-control and Stable-Baselines3, per task."""

from __future__ import annotations

import math

from .common import header, page, table

SUBJECT = "Inner loop: one candidate's training"
SOURCES = ("inner_loop", "candidate_parts")

RATIOS = (
    ("collect_vs_physics", "collection as a training runs it, over the batched physics alone"),
    ("collect_vs_raw", "the same collection over raw dm-control `env.step`"),
    ("collect_vs_collector", "the same collection over TorchRL's `Collector` on the same "
                             "simulator"),
    ("collect_vs_torch_sampler", "the collection with the numpy sampler over the torch-ops one"),
    ("sampler_numpy_vs_torch", "the sampler's time a call, numpy over torch ops"),
    ("train_fps_vs_sb3", "PPO at SB3's settings, frames/s over SB3's"),
    ("train_fps_vs_sb3_compiled", "the same with the update compiled once, compiling counted"),
    ("score_vs_sb3", "final score at SB3's settings over SB3's"),
    ("time_to_target_vs_sb3", "seconds to the target score, defaults over SB3's defaults"),
    ("candidate_vs_floor", "a one-seed candidate's wall time over its floor (physics and "
                           "gradients, `benchmarks/seed_floor.py`)"),
    ("candidate_seconds_100k", "seconds of one 100k-frame candidate, evaluation included"),
)


def _goal(name: str, task: str, goals: dict, goal_tasks: dict, row: dict
          ) -> tuple[str, str]:
    """The goal's text, and whether the value meets it (empty when there is no goal)."""
    value = row["ratios"].get(name)
    if name in goals and task in goal_tasks.get(name, (task,)):
        op, goal = goals[name]
    else:
        return "", ""
    if value is None:  # a side not measured (``--quick`` times SB3 on cartpole-swingup only)
        return f"{op} {goal:g}", "not measured"
    met = value >= goal if op == ">=" else value <= goal
    return f"{op} {goal:g}", "met" if met else "**missed**"


def _fmt(value) -> str:
    if value is None:
        return "n/a"
    return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"


def render(results: dict[str, dict]) -> str:
    result = results["inner_loop"]
    tasks = result["tasks"]
    names = list(tasks)
    first = next(iter(tasks.values()))
    quick = " (`--quick`: one trial)" if result["quick"] else ""
    lines = header(
        "Inner loop: one candidate's training", results,
        f"Per task, {first['copies']} simulator copies on {first['physics_threads']} physics "
        f"thread(s), one process on one core, as a search's workers run; seeds "
        f"{', '.join(map(str, result['seeds']))}{quick}."
        " Every ratio is against a baseline measured in the same process, interleaved with "
        "it, so the machine's drift hits both alike. A training steps the copies through "
        "`mujoco.batch.Batch` (MuJoCo's batched stepping), computes observations, state "
        "variables, rewards and scores in numpy over the batch and writes a preallocated "
        "TensorDict; TorchRL supplies the policy modules, GAE and `ClipPPOLoss`.")
    lines += _plateau(result)
    lines += ["## Rates, frames per second", ""]
    lines += table(["", *names], [
        ["raw dm-control `env.step`, random actions", *(_fmt(tasks[t]["raw_fps"]) for t in names)],
        ["batched physics alone, random controls", *(_fmt(tasks[t]["physics_fps"]) for t in names)],
        ["collection as a training runs it", *(_fmt(tasks[t]["collect_fps"]) for t in names)],
        ["TorchRL's `Collector`, same simulator", *(_fmt(tasks[t]["collector_fps"])
                                                    for t in names)],
        ["memory per simulator copy, KiB", *(_fmt(tasks[t]["memory_kib_per_copy"])
                                             for t in names)]])
    lines += ["", "## Ratios and goals", ""]
    rows = []
    for name, meaning in RATIOS:
        if not any(name in tasks[t]["ratios"] for t in names):
            continue
        cells = []
        for task in names:
            if name not in tasks[task]["ratios"]:
                cells.append("")
                continue
            goal, verdict = _goal(name, task, result["goals"], result.get("goal_tasks", {}),
                                  tasks[task])
            value = _fmt(tasks[task]["ratios"][name])
            cells.append(f"{value} ({goal}: {verdict})" if goal else value)
        rows.append([f"`{name}`: {meaning}", *cells])
    lines += table(["", *names], rows)
    lines += ["", "## Seed by seed", ""]
    rows = []
    for task in names:
        ttt, m = tasks[task]["time_to_target"], tasks[task]["matched"]
        rows.append([task, f"{ttt['target']:g}",
                     ", ".join(_fmt(v) for v in ttt["rf_gym"]) or "not run (`--quick`)",
                     ", ".join(_fmt(v) for v in ttt["sb3"]) or "not run (`--quick`)",
                     ", ".join(_fmt(v) for v in m["rf_scores"]),
                     ", ".join(_fmt(v) for v in m["sb3_scores"])])
    lines += table(["task", "target", "s to target, rf_gym defaults",
                    "s to target, SB3 defaults", "score at SB3's settings, rf_gym",
                    "same, SB3"], rows)
    compiled = next((tasks[t]["compile"] for t in names if "compile" in tasks[t]), None)
    if compiled:
        lines += ["", "A default-length cartpole-swingup candidate with the update compiled "
                  f"(`PPOConfig(compile=True)`): eager {compiled['eager_s']:.1f} s, the first "
                  f"compiled candidate of a worker {compiled['compiled_first_s']:.1f} s, a "
                  f"second one {compiled['compiled_reused_s']:.1f} s. Compiling stays off by "
                  "default; a long search can turn it on."]
    if "candidate_parts" in results:
        lines += _parts(results["candidate_parts"])
    return page(lines)


def _met(value: float | None, op: str, goal: float | None) -> str:
    if goal is None:
        return ""
    if value is None:
        return f" ({op} {goal:g}: **missed**)"
    met = value <= goal if op == "<=" else value >= goal
    return f" ({op} {goal:g}: {'met' if met else '**missed**'})"


def _plateau(result: dict) -> list[str]:
    """Time to the plateau and the spread at the default frames, per task."""
    rows, seeds = [], None
    for task, full in result["tasks"].items():
        row = full["plateau"]
        seeds = row["plateau_seeds"]
        times = ", ".join("-" if t is None else f"{t:.1f}" for t in row["plateau_seconds"])
        median = row["plateau_seconds_median"]
        enough = row["plateau_reached"] >= math.ceil(0.8 * seeds)
        rows.append([
            task, f"{row['plateau_target']:g}",
            f"{row['plateau_reached']} of {seeds}" + ("" if enough else " (**missed**)"),
            (_fmt(median) if median is not None else "not reached by half")
            + _met(median, "<=", row["plateau_goal_s"]), times,
            f"{row['default_frames']:,}",
            ", ".join(f"{v:.0f}" for v in row["native_scores_default_frames"]),
            f"{row['native_std_default_frames']:.1f}"
            + _met(row["native_std_default_frames"], "<=", row.get("std_goal")),
            f"{row['candidate_s']:.2f} / {row['floor_s']:.2f} = "
            f"{row['candidate_vs_floor']:.2f}x" + _met(row["candidate_vs_floor"], "<=",
                                                       row["floor_goal"])])
    every = next(iter(result["tasks"].values()))["plateau"]["eval_every"]
    return (["## Time to the plateau", "",
             f"Per task, {seeds} seeds, each one candidate's training with the defaults (one "
             "worker on one core, the native reward, the task's default frames per "
             f"candidate), evaluated every {every:,} frames along the way: the training "
             "seconds (collection and updates) until an evaluation first reaches the target "
             "(a seed that never did counts as infinitely late in the median; goal: at least "
             "4 of 5 seeds), the final scores (the native reward's score as a search's "
             "candidate) and their standard deviation, the spread a search sees. The last "
             "column is one candidate as a search trains it (no evaluations along the way) "
             "over its floor, the physics and gradients it cannot avoid "
             "(`benchmarks/seed_floor.py`), both timed alone on one core.", ""]
            + table(["task", "target", "seeds reaching it", "median s", "s, seed by seed",
                     "default frames", "native scores at default frames",
                     "native s.d.", "candidate / floor, s"], rows) + [""])


PART_ORDER = ("physics", "gradients", "loss", "gae", "minibatches", "policy", "reward",
              "normalizers", "buffer", "bookkeeping", "evaluation", "other")
"""The parts of ``benchmarks/candidate_parts.py``, the floor's two first."""


def _parts(result: dict) -> list[str]:
    """Where a default candidate's wall time goes, part by part (``candidate_parts``)."""
    tasks = result["tasks"]
    names = list(tasks)
    rows = [[part, *(f"{tasks[t]['parts_s'].get(part, 0.0):.2f} "
                     f"({100 * tasks[t]['share'].get(part, 0.0):.0f}%)" for t in names)]
            for part in PART_ORDER]
    rows.append(["**wall**", *(f"{tasks[t]['wall_s']:.2f}" for t in names)])
    rows.append(["wall over the floor (physics + gradients)",
                 *(f"{tasks[t]['wall_vs_floor']:.2f}x" for t in names)])
    frames = ", ".join(f"{tasks[t]['frames']:,}" for t in names)
    return (["", "## Where a candidate's time goes", "",
             f"One one-seed candidate per task ({frames} frames, the defaults, reward: "
             f"{result.get('reward', 'program')}), every part of the loop timed on its own "
             "(`benchmarks/candidate_parts.py`): seconds, and the share of the wall time. "
             "`loss` is ClipPPOLoss's forward around the gradients; `other` is the Python of "
             "each step and the set-up.", ""]
            + table(["part", *names], rows))


def headline(results: dict[str, dict]) -> str:
    tasks = results["inner_loop"]["tasks"]
    parts = []
    for task, row in tasks.items():
        median = row["plateau_seconds_median"]
        parts.append(f"{task} to {row['plateau_target']:g} within a candidate: "
                     + (f"{median:.0f} s" if median is not None else "not reached")
                     + f" ({row['plateau_reached']}/{row['plateau_seeds']} seeds), native "
                     f"s.d. {row['native_std_default_frames']:.0f}")
    for task, row in tasks.items():
        r = row["ratios"]
        ttt = r.get("time_to_target_vs_sb3")
        parts.append(f"{task}: collection {r['collect_vs_raw']:.1f}x raw dm-control, "
                     f"PPO {r['train_fps_vs_sb3']:.2f}x SB3's frames/s"
                     + (f", {ttt:.2f}x SB3's time to target" if ttt is not None else ""))
    return "; ".join(parts)

"""The page of ``benchmarks/inner_loop.py``: one candidate's training against the physics,
dm-control and Stable-Baselines3, per task."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Inner loop: one candidate's training"
SOURCES = ("inner_loop", "plateau", "candidate_parts")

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
    ("native_score_60s", "the native reward's score after 60 s of one worker (median)"),
    ("candidate_seconds_100k", "seconds of one 100k-frame candidate, evaluation included"),
)


def _goal(name: str, task: str, goals: dict, goal_tasks: dict, row: dict
          ) -> tuple[str, str]:
    """The goal's text, and whether the value meets it (empty when there is no goal)."""
    value = row["ratios"].get(name)
    if name == "native_score_60s":
        op, goal = ">=", row["native_60s"]["goal"]
    elif name in goals and task in goal_tasks.get(name, (task,)):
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
    if "plateau" in results:
        lines += _plateau(results["plateau"])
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
                     ", ".join(_fmt(v) for v in ttt["rf_gym"]),
                     ", ".join(_fmt(v) for v in ttt["sb3"]) or "not run (`--quick`)",
                     ", ".join(_fmt(v) for v in m["rf_scores"]),
                     ", ".join(_fmt(v) for v in m["sb3_scores"]),
                     ", ".join(_fmt(v) for v in tasks[task]["native_60s"]["scores"])])
    lines += table(["task", "target", "s to target, rf_gym defaults",
                    "s to target, SB3 defaults", "score at SB3's settings, rf_gym",
                    "same, SB3", "native score after 60 s"], rows)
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


def _plateau(result: dict) -> list[str]:
    """Time to the plateau, per task (``benchmarks/plateau.py``)."""
    tasks = result["tasks"]
    rows = []
    for task, row in tasks.items():
        seconds = ", ".join("-" if t is None else f"{t:.1f}" for t in row["plateau_seconds"])
        rows.append([task, f"{row['plateau_target']:g} in {row['plateau_goal_s']:g} s "
                     f"(cap {row['cap_s']:g} s)",
                     f"{row['plateau_reached']} of {row['plateau_seeds']}",
                     _fmt(row["plateau_seconds_median"]) if row["plateau_seconds_median"]
                     is not None else f"not reached by half in {row['cap_s']:g} s",
                     seconds, ", ".join(f"{v:.0f}" for v in row["score_at_cap"]),
                     f"{row['default_frames']:,}",
                     f"{row['native_std_default_frames']:.1f}"])
    return (["## Time to the plateau", "",
             f"Seconds of training (one worker, the defaults, the native reward; evaluated "
             f"every {result['eval_every']:,} frames, evaluation not counted) until the score "
             f"first reaches the target, seeds {', '.join(map(str, result['seeds']))}, each "
             "capped; a seed that never got there counts as infinitely late in the median "
             "(`benchmarks/plateau.py`). The last column is the spread a search sees: the "
             "native reward's standard deviation over those seeds at the task's default "
             "frames per candidate.", ""]
            + table(["task", "target (goal)", "seeds reaching it", "median s",
                     "s, seed by seed", "score at the cap", "default frames",
                     "native s.d. at default frames"],
                    rows) + [""])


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
    for task, row in results.get("plateau", {}).get("tasks", {}).items():
        median = row["plateau_seconds_median"]
        parts.append(f"{task} to {row['plateau_target']:g}: "
                     + (f"{median:.0f} s" if median is not None else "not reached")
                     + f" ({row['plateau_reached']}/{row['plateau_seeds']} seeds)")
    for task, row in tasks.items():
        r = row["ratios"]
        ttt = r.get("time_to_target_vs_sb3")
        parts.append(f"{task}: collection {r['collect_vs_raw']:.1f}x raw dm-control, "
                     f"PPO {r['train_fps_vs_sb3']:.2f}x SB3's frames/s"
                     + (f", {ttt:.2f}x SB3's time to target" if ttt is not None else ""))
    return "; ".join(parts)

"""The page of ``benchmarks/inner_loop.py``: one candidate's training against the physics,
dm-control and Stable-Baselines3, per task."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Inner loop: one candidate's training"
SOURCES = ("inner_loop",)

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
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    tasks = results["inner_loop"]["tasks"]
    parts = []
    for task, row in tasks.items():
        r = row["ratios"]
        ttt = r.get("time_to_target_vs_sb3")
        parts.append(f"{task}: collection {r['collect_vs_raw']:.1f}x raw dm-control, "
                     f"PPO {r['train_fps_vs_sb3']:.2f}x SB3's frames/s"
                     + (f", {ttt:.2f}x SB3's time to target" if ttt is not None else ""))
    return "; ".join(parts)

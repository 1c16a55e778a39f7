"""The page of ``benchmarks/seeds.py``: what k seeds per candidate cost and buy."""

from __future__ import annotations

from .common import frames, header, num, page, ratio, table

SUBJECT = "Seeds per candidate and racing"
SOURCES = ("seeds", "seeds_wall")


def render(results: dict[str, dict]) -> str:
    result = results["seeds"]
    walls = results.get("seeds_wall", result)  # the wall part alone, when measured since
    lines = header("Seeds per candidate: cost, noise, selection bias, racing", results) + [
        "## Wall time of one k-seed job",
        "",
        "One job, native reward, the task's default frames, one process on one thread; four "
        "one-seed trainings one after another would cost 4x. The floor is the work a k-seed "
        "job cannot share, timed alone (`benchmarks/seed_floor.py`): k times the physics "
        "(training and evaluation copies stepped with random actions) and k members' "
        "gradients (plain MLPs of the same sizes, squared loss, Adam, every minibatch "
        "step), with nothing around them.",
        "",
        *table(["task", "k=1 s", "k=4 s", "k=4 / k=1", "k=1: collection + updates s",
                "k=1: evaluation and set-up s", "floor k=1 s", "floor k=4 s",
                "floor k=4 / k=1"], [_wall_row(task, row)
                                     for task, row in walls["tasks"].items()
                                     if "k1_s" in row]),
        "",
    ]
    stack = walls.get("stacking") or result.get("stacking")
    lines += _wall_reading(walls["tasks"], stack or {})
    if stack:
        lines += [
            "",
            "One ClipPPOLoss minibatch step (1024 frames a member) for 4 members, ms: four "
            "losses one after another against one loss over a batched-linear ensemble "
            "(`torch.baddbmm`, per-member advantage normalization):",
            "",
            "| networks of | 4 separate | 1 stacked |",
            "|---|---|---|",
        ]
        lines += [f"| {task} | {row['separate_ms']} | {row['batched_linear_ms']} |"
                  for task, row in stack.items() if task != "same_floats"]
        same = stack.get("same_floats", {})
        if same:
            lines += ["", "Member 0 of `torch.baddbmm` over 4 members, against `torch.addmm` "
                      "and against `baddbmm` over 1 member, same floats:", "",
                      "| product | as addmm | as 1 member |", "|---|---|---|"]
            lines += [f"| {shape} | {'yes' if v['as_addmm'] else 'no'} | "
                      f"{'yes' if v['as_one_member'] else 'no'} |" for shape, v in same.items()]
        differs = [shape for shape, v in stack.get("same_floats", {}).items()
                   if not (v["as_addmm"] and v["as_one_member"])]
        if "same_floats" in stack:
            lines += ["", "A stacked update would save that fraction of the update time"
                      + (f", but not to the bit: the {', '.join(differs)} product(s) come "
                         "out otherwise in a batch of 4 (the table above), so seed i of a "
                         "k-seed job would not be its one-seed training, which the training "
                         "cache relies on to reuse seeds. The trainer keeps a loss per seed."
                         if differs else
                         "; every product agrees to the bit here (the table above).")]
    lines += ["", "The meta-environment's own step with k seeds and with racing is measured on "
              "[the search overhead page](meta_step.md)."]
    lines += ["", "## Noise of a candidate's score", "",
              f"Frames a seed trains: {frames(result.get('noise_frames'))}. "
              "Standard deviation of the score over independent evaluations: k=4 jobs on fresh "
              "seeds, and the same jobs' seeds one by one (each is exactly its one-seed "
              "training). Independent seeds give 0.5.", "",
              "| task | reward | evaluations | std, k=1 | std, k=4 | k=4 / k=1 |",
              "|---|---|---|---|---|---|"]
    for task, row in result["tasks"].items():
        for name, noise in row.get("noise", {}).get("rewards", {}).items():
            lines.append(f"| {task} | {name} | {noise['evaluations']} | {noise['k1_std']} | "
                         f"{noise['k4_std']} | {num(noise['noise_k4_vs_k1'], 3)} |")
    search_frames = result.get("settings_frames", "task default")
    lines += ["", "## Searches", "",
              f"The main job (`mcts`, programmatic designer) with {frames(search_frames)} frames a "
              "candidate "
              f"on search seeds {result.get('search_seeds')}: `k1` with a budget of "
              f"{result.get('budget')} candidates, `k4` and `intensify` (k=1 and racing) "
              "stopped at the k1 search's wall time. Selection bias: the best's search score "
              "minus its mean on 5 fresh seeds. Spearman: every node's search score against "
              "its fresh-seed mean, first search seed.", "",
              "| task | setting | selection bias | Spearman | re-evaluated best, mean | "
              "scaled mean [95% CI] (rliable) | nodes | wall s |",
              "|---|---|---|---|---|---|---|---|"]
    for task, row in result["tasks"].items():
        for setting, entry in row.get("settings", {}).items():
            best = entry["reeval_best_equal_wall"]
            ci = (best.get("scaled_ci") or {}).get("mean")
            interval = f"{ci[0]:.3f} [{ci[1]:.3f}, {ci[2]:.3f}]" if ci else "n/a"
            poi = entry.get("p_better_than_k1")
            if poi:
                interval += f"; P(> k1) {poi[0]:.2f} [{poi[1]:.2f}, {poi[2]:.2f}]"
            lines.append(f"| {task} | {setting} | {num(entry['selection_bias'])} | "
                         f"{num(entry['spearman'])} | {num(best['mean'])} | {interval} | "
                         f"{', '.join(map(str, entry['nodes']))} | "
                         f"{', '.join(map(str, entry['wall_s']))} |")
    reading = []
    for task, row in result["tasks"].items():
        settings = row.get("settings", {})
        if not settings:
            continue
        best = max(settings, key=lambda k: settings[k]["reeval_best_equal_wall"]["mean"])
        honest = min(settings, key=lambda k: abs(settings[k]["selection_bias"] or 0.0))
        reading.append(f"- {task}: at equal wall time the best re-evaluated mean came from "
                       f"`{best}` ({settings[best]['reeval_best_equal_wall']['mean']:.1f}); "
                       f"the smallest selection bias from `{honest}` "
                       f"({settings[honest]['selection_bias']:.1f}).")
    if reading:
        lines += ["", "Read from the table (means over the search seeds):", "", *reading]
    return page(lines)


def _wall_row(task: str, row: dict) -> list:
    parts, floor = row.get("k1_parts_s", {}), row.get("floor", {})
    floor_s = [floor[k]["floor_s"] if k in floor else "n/a" for k in ("k1", "k4")]
    bound = row.get("floor_k4_vs_k1")
    return [task, row["k1_s"], row["k4_s"], ratio(row["wall_k4_vs_k1"]),
            parts.get("train", "n/a"), parts.get("evaluation_and_setup", "n/a"), *floor_s,
            ratio(bound) if bound is not None else "n/a"]


def _wall_reading(tasks: dict[str, dict], stack: dict) -> list[str]:
    """What the wall table says about the 2x goal, from its own numbers."""
    rows = {t: r for t, r in tasks.items() if "floor" in r}
    text = ("A k-seed job shares the process, the set-up, each step's simulator call and "
            "the evaluation batch. Each seed still steps its own copies and runs its own PPO "
            "updates, a ClipPPOLoss of its own, so that it trains exactly what a one-seed "
            "training trains.")
    if not rows:
        return [text + " Physics and updates are nearly all of a training (the k=1 "
                "columns), so the ratio stays near k, far above 2x."]
    out = [text, ""]
    for task, row in rows.items():
        bound, k1, floor4 = row["floor_k4_vs_k1"], row["k1_s"], row["floor"]["k4"]["floor_s"]
        rest_k1, left = k1 - row["floor"]["k1"]["floor_s"], 2.0 * k1 - floor4
        if left <= 0:
            out.append(f"- {task}: the floor alone is {ratio(bound)} the one-seed job: four "
                       f"seeds' physics and gradients take {floor4} s, more than twice the "
                       f"whole one-seed job ({k1} s), so nothing that keeps the frames, the "
                       f"copies and the networks reaches 2x here on one thread.")
            continue
        out.append(f"- {task}: no k=4 job can take less than {ratio(bound)} the one-seed job "
                   f"here. A 2x goal leaves {left:.1f} s for all the rest of four seeds (the "
                   f"policy's forward passes, the reward, GAE, the loss around the gradients "
                   f"and the Python of each step), which the one-seed job spends "
                   f"{rest_k1:.1f} s on for one seed." + _loss_overhead(row, stack.get(task), left))
    return out


def _loss_overhead(row: dict, stacked: dict | None, left: float) -> str:
    """What TorchRL's loss over a stacked ensemble adds to the plain gradients."""
    if not stacked:
        return ""
    plain = row["floor"]["k4"]["gradient_step_ms"]
    steps = row["floor"]["k4"]["minibatch_steps"]
    extra = (stacked["batched_linear_ms"] - plain) * steps / 1e3
    return (f" ClipPPOLoss over a stacked ensemble of the four (the table below) takes "
            f"{stacked['batched_linear_ms']} ms a minibatch step against the plain "
            f"gradients' {plain} ms, so over the {steps:,} steps it alone adds {extra:.1f} s"
            + (", more than the goal leaves: with TorchRL's loss, even stacked, a k=4 job "
               "cannot reach 2x here." if extra > left else "."))


def headline(results: dict[str, dict]) -> str:
    tasks = results["seeds"]["tasks"]
    walls = results.get("seeds_wall", results["seeds"])["tasks"]
    wall = ", ".join(f"{t} {row['wall_k4_vs_k1']:.1f}x" for t, row in walls.items()
                     if "wall_k4_vs_k1" in row)
    noise = [n["noise_k4_vs_k1"] for row in tasks.values()
             for n in row.get("noise", {}).get("rewards", {}).values()
             if n.get("noise_k4_vs_k1") is not None]
    floors = ", ".join(f"{row['floor_k4_vs_k1']:.1f}x" for row in walls.values()
                       if "floor_k4_vs_k1" in row)
    text = f"a 4-seed job costs {wall} a one-seed job"
    if floors:
        text += f" (the physics and gradients it cannot share alone: {floors})"
    if noise:
        text += (f"; the score's s.d. with 4 seeds is {min(noise):.2f}-{max(noise):.2f}x that "
                 "of one")
    return text

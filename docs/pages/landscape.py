"""The page of ``benchmarks/landscape.py``: whether refining a reward carries information a
searcher can use (from ``docs/results/landscape.json``, and ``landscape_cheetah.json``: the
same benchmark on cheetah-run, in a sitting of its own)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from .common import frames, header, num, page, provenance, table

SUBJECT = "Search landscape"
SOURCES = ("landscape", "landscape_cheetah")
BENCHMARK = Path(__file__).resolve().parents[2] / "benchmarks" / "landscape.py"
GOALS = {"heritability_ge_0.5_each_task": "heritability ρ ≥ 0.5 on each task",
         "mutation_gains_over_init_on_2_tasks": "mutation gains over a fresh init (95% CI "
         "above 0) on 2 tasks",
         "crossover_gains_over_init_on_2_tasks": "crossover gains over a fresh init on 2 tasks",
         "path_reasoning_gains_over_init_on_2_tasks": "path reasoning gains over a fresh init "
         "on 2 tasks",
         "best_first_over_worst_first": "best-first over worst-first: P ≥ 0.8, CI above 0.5",
         "best_first_over_init_only": "best-first over init-only: P ≥ 0.7",
         "feedback_over_no_feedback": "feedback read over feedback hidden: P ≥ 0.7",
         "refinement_pays_on_2_tasks": "refinement pays: best-first's re-evaluated best above "
         "init-only's and at the native reward's or above, on 2 tasks"}
"""What each goal of the benchmark's JSON asks, in words."""
ARM_NAMES = {"best_first": "best-first", "worst_first": "worst-first",
             "init_only": "init-only", "no_feedback": "best-first, feedback hidden"}


def _interval(v: dict | None, digits: int = 2) -> str:
    if not v or v.get("p", v.get("mean")) is None:
        return "n/a"
    point = v.get("p", v.get("mean"))
    bounds = "" if v.get("lo") is None else f" [{v['lo']:.{digits}f}, {v['hi']:.{digits}f}]"
    return f"{point:.{digits}f}{bounds}"


def _goal_rows(goals: dict) -> list[list]:
    rows = []
    for name, goal in goals.items():
        figures = {k: v for k, v in goal.items() if k != "met"}
        if "p" in figures:
            shown = f"P = {_interval(figures)} (goal {figures['goal']})"
        elif "rho" in figures:
            shown = ", ".join(f"{t}: {num(r)}" for t, r in figures["rho"].items())
        elif "tasks_above_0" in figures:
            shown = "interval above 0 on: " + (", ".join(figures["tasks_above_0"]) or "none")
        else:
            shown = "; ".join(f"{t}: best-first {num(m['best_first'], 1)}, init-only "
                              f"{num(m['init_only'], 1)}, native {num(m['native'], 1)}"
                              for t, m in figures["means"].items())
        rows.append([GOALS.get(name, name), "yes" if goal["met"] else "**no**", shown])
    return rows


def _task(task: str, r: dict) -> list[str]:
    lines = [f"## {task}", "", f"{frames(r['frames'])} frames a training; search seeds "
             f"complete: {', '.join(map(str, r['seeds_complete'])) or 'none yet'}; the native "
             f"reward on the fresh seeds: {num(r['native_mean'], 1)} "
             f"({', '.join(num(s, 1) for s in r['native_scores'] or [])}).", "",
             *([r["measured"], ""] if "measured" in r else [])]
    if "heritability" not in r:
        return lines + ["No search seed is complete for every arm yet.", ""]
    lines += table(["arm", "re-evaluated best (mean over search seeds)",
                    "search's own best", "failed candidates"],
                   [[ARM_NAMES[a], num(r[f"{a}_reeval_mean"], 1),
                     num(r[f"{a}_search_best_mean"], 1), r["failed"][a]] for a in ARM_NAMES])
    lines += ["", *table(["operator", "heritability ρ", "ρ within seeds", "families",
                          "gain over a fresh init (95% CI)", "pairs"],
                         [[op, num(rho), num(r["heritability_within_seeds"][op]),
                           r["heritability_families"][op],
                           _interval(r["gain_over_init"].get(op), 1),
                           r["gain_over_init"].get(op, {}).get("n", "")]
                          for op, rho in r["heritability"].items()])]
    lines += ["", *table(["pair", "probability of improvement (95% CI)"],
                         [[p.replace(">", " > "), _interval(v)]
                          for p, v in r["p_improvement"].items()]), ""]
    return lines


_MERGED: dict[str, dict] = {}
""":func:`merged`'s answers by their JSON, so the pages that read it (this one and the
designer's) bootstrap the aggregate once."""


def merged(results: dict[str, dict]) -> dict:
    """``landscape`` with the tasks of every other sitting added, each task keeping where it
    was measured (``measured``), and the aggregate and the goals computed again over all of
    them by the benchmark's own functions."""
    key = json.dumps(results, sort_keys=True, default=str)
    if key not in _MERGED:
        _MERGED[key] = _merge(results)
    return _MERGED[key]


def _merge(results: dict[str, dict]) -> dict:
    result = dict(results["landscape"])
    others = [r for name, r in results.items() if name != "landscape"]
    if not others:
        return result
    spec = importlib.util.spec_from_file_location("landscape_benchmark", BENCHMARK)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    tasks = {}
    for r in (result, *others):
        tasks.update({t: {**v, "measured": provenance(r)} for t, v in r["tasks"].items()})
    aggregate = bench.aggregate_over_tasks(tasks)
    for key in ("cells_done", "cells_total", "search_hours"):
        result[key] = round(sum(r[key] for r in (result, *others)), 3)
    return {**result, "tasks": tasks, "aggregate": aggregate,
            "goals": bench.goals(tasks, aggregate)}


def render(results: dict[str, dict]) -> str:
    result = merged(results)
    lines = header("Search landscape: does refining a reward carry information?", results) + [
        "The calibration searchers (`agents/calibration.py`) with the default offline "
        "designer under the `controlled` profile: `best-first` and `worst-first` start with "
        "two inits, then refine the best (or worst) trained candidate with "
        f"{', '.join(result['refinements'])} in turn; `init-only` draws inits only; the "
        "fourth arm is best-first with the feedback hidden from the designer. "
        f"Search seeds {', '.join(map(str, result['search_seeds']))}, budget "
        f"{result['budget']}, {result['seeds_per_candidate']} seeds a candidate (every score "
        "is that mean), each run's best re-evaluated on "
        f"{result['reeval_seeds']} fresh seeds, the native reward trained on the same fresh "
        "seeds at the same frames.",
        "",
        f"*{result['note'][0].upper()}{result['note'][1:]}.*" if result["quick"] else
        "Each task trains at its default frames per candidate (below).",
        "",
        "Heritability is Spearman's ρ between a parent's score and the mean of its children "
        "by one operator (one point per parent and operator, over both climbers' trees); "
        "within seeds, each score is first taken relative to the init-only search on the "
        "same training seeds. A gain over a fresh init is a best-first child at step t "
        "minus the init-only node at step t of the same search seed (the same training "
        "seeds), in the task's score units. A failed candidate counts at the bottom of its "
        "task's score range.",
        "",
        f"Cells done: {result['cells_done']} of {result['cells_total']}; "
        f"{result['search_hours']} search hours.",
        "",
        "## Goals",
        "",
        *table(["goal", "met", "figures"], _goal_rows(result["goals"])),
        "",
    ]
    agg = result.get("aggregate", {})
    if agg.get("p_improvement"):
        lines += [f"Over all {agg['tasks']} task(s), on search seeds "
                  f"{', '.join(map(str, agg['seeds']))} (rliable, stratified bootstrap; the "
                  "goals read these):", "",
                  *table(["pair", "probability of improvement (95% CI)"],
                         [[p.replace(">", " > "), _interval(v)]
                          for p, v in agg["p_improvement"].items()]), ""]
    for task, r in result["tasks"].items():
        lines += _task(task, r)
    return page(lines[:-1] if lines[-1] == "" else lines)

"""The page of ``benchmarks/search_efficiency.py``: the searchers compared, as their papers
ran them (from ``docs/results/search_efficiency.json``)."""

from __future__ import annotations

from pathlib import Path

from .common import header, page

INTERVALS_PNG = "search_efficiency_intervals.png"
PROFILES_PNG = "search_efficiency_profiles.png"


def _ci(value) -> str:
    point, lo, hi = value
    return f"{point:.3f} [{lo:.3f}, {hi:.3f}]"


SUBJECT = "Searcher comparison"
SOURCES = ("search_efficiency", "landscape_search_length")


def render(results: dict[str, dict]) -> str:
    result = results["search_efficiency"]
    done, total = result["cells_done"], result["cells_total"]
    seeds = result["seeds_complete"]
    lines = header("Searcher comparison: each searcher as its paper ran it", results) + [
        f"Searchers {', '.join(f'`{a}`' for a in result['agents'])} under `--profile paper` "
        f"(profiles: {', '.join(result['profiles'])}), every search scoring its candidates "
        f"by `{result.get('search_score', 'its profile')}` (`--score`; at the search's "
        "length a "
        "training's score curve has one point, the first episodes of a barely trained policy, "
        "so the paper profiles' `peak` and `window` would search blind), the offline "
        "programmatic designer, "
        f"budget {result['budget']}, {result['frames']:,} frames per candidate during a "
        "search, one PPO seed a candidate (at a budget counted in candidates, k seeds a "
        "candidate cost k times the trainings; [the seeds page](seeds.md) compares k seeds "
        "and racing at equal wall time). Each run's best reward is re-evaluated on "
        f"{result['reeval_seeds']} fresh seeds at one length per task, the longest any "
        "searcher's profile asks (" + ", ".join(
            f"{task}: {n:,} frames, score `{result['reeval_score'][task]}`"
            for task, n in result["reeval_frames"].items()) + "); that mean is the run's score. "
        "Scores are random-normalized per task: 0 is a random policy, 1 the native reward "
        "trained at the re-evaluation's frames on the same fresh seeds.",
        "",
        "What was cut: the searches' trainings. At the re-evaluation's length a candidate "
        "would train " + ", ".join(
            f"{n / result['frames']:.0f}x as long on {task}"
            for task, n in result["reeval_frames"].items()) + " (and the table cost as many "
        f"times more); at {result['frames']:,} frames a search ranks its candidates on the "
        "start of their trainings, while the score that ranks the searchers is their best "
        "reward trained at the full length.",
        "",
        f"**Cells done: {done} of {total}** (task × searcher × seed); the statistics use the "
        f"{len(seeds)} seed(s) every searcher finished on every task: "
        f"{', '.join(map(str, seeds)) or 'none yet'}. Cell hours so far: "
        f"{result['cell_hours']}.",
        "",
    ]
    for s in result.get("sittings", []):
        m = s.get("machine", {})
        workers = f"{s['workers']} worker(s)" if s.get("workers") else "one worker per core"
        if s.get("processes", 1) > 1:
            workers = (f"{s['processes']} cells at a time, {s.get('workers') or 1} "
                       "worker(s) each")
        lines.append(f"- a sitting started {s['started']} at commit `{s['commit']}` on "
                     f"{m.get('cpu', '?')} ({m.get('cores', '?')} cores), {workers}")
    lines += ["", *_search_length(results.get("landscape_search_length")),
              "## References at the re-evaluation's length", "",
              "| task | native reward | random policy | native − random |", "|---|---|---|---|"]
    for task, ref in result["references"].items():
        spread = f" ± {ref['native_std']:.1f}" if ref.get("native_std") else ""
        lines.append(f"| {task} | {ref['native_mean']:.1f}{spread} | {ref['random_mean']:.1f} "
                     f"| {ref['native_over_random']:.1f} |")
    if "aggregate" not in result:
        return "\n".join(lines + ["", "No seed is complete for every searcher yet."]) + "\n"
    lines += ["", "## Ranking and calibration", "",
              f"By IQM over {len(seeds)} search seed(s): "
              + " > ".join(f"`{a}`" for a in result["ranking"]) + ".", ""]
    for pair, v in result.get("calibration", {}).items():
        verdict = {True: "separated (interval above 0.5)",
                   False: "not separated (the interval holds 0.5)",
                   None: f"not yet judged: {v['seeds']} seed(s) leave the bootstrap no spread"}
        lines.append(f"- {pair}: probability of improvement {v['p']:.2f} [{v['lo']:.2f}, "
                     f"{v['hi']:.2f}]: " + verdict[v["separates"]])
    lines += ["", "The calibration pair is the test of the table's power: a best-first hill "
              "climber can beat a worst-first one only where refinements carry information "
              "and the scores see it; where it is not separated, neither is any pair of "
              "searchers whose difference is smaller.",
              "", "## Aggregate (rliable, stratified bootstrap, 95% CIs)", "",
              "| searcher | IQM | mean | median |", "|---|---|---|---|"]
    for agent, m in result["aggregate"].items():
        lines.append(f"| {agent} | {_ci(m['IQM'])} | {_ci(m['Mean'])} | {_ci(m['Median'])} |")
    if len(result["tasks"]) == 2:
        lines += ["", "rliable's median is the median of the per-task means, so with two tasks it "
                  "equals the mean."]
    same = all(n == result["frames"] for n in result["reeval_frames"].values())
    reach_head = (" reached the native reward's score | candidates to it (median) |"
                  if same else "")
    lines += ["", f"![intervals]({INTERVALS_PNG}) ![performance profiles]({PROFILES_PNG})", "",
              "## Per task", "",
              "| task | searcher | runs | re-evaluated score | search's own best | normalized |"
              + reach_head + " tokens |", "|---|---|---|---|---|---|" + "---|" * (3 if same
                                                                                   else 1)]
    for r in result["per_task"]:
        reach = r["candidates_to_native_median"]
        reached = (f" {r['reached_native']} of {r['runs']} | "
                   f"{'not reached by half' if reach is None else f'{reach:g}'} |"
                   if same else "")
        lines.append(f"| {r['task']} | {r['agent']} | {r['runs']} | {r['score_mean']:.1f} ± "
                     f"{r['score_std']:.1f} | {r['search_best_mean']:.1f} | "
                     f"{r['normalized_mean']:.3f} |{reached} {r['tokens']} |")
    lines += ["", "The search's own best is its best node's score (one training seed a candidate, "
              f"the run's common seed, {result['frames']:,} frames), the number a search acts "
              "on" + ("" if same else ", on shorter trainings than the re-evaluation's, so "
                      "the two do not compare") + "; " + ("the gap between it and the "
              "re-evaluated score is the selection bias of picking the best of "
              f"{result['budget']} single-seed trainings; " if same else "")
              + "tokens are 0: the programmatic designer calls no model.", "",
              "## Probability of improvement (row over column)", ""]
    agents = result["agents"]
    lines += ["| | " + " | ".join(agents) + " |", "|---|" + "---|" * len(agents)]
    for a in agents:
        cells = []
        for b in agents:
            v = result["improvement"].get(f"{a} > {b}")
            cells.append("—" if v is None else f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]")
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    difference = _difference(result)
    lines += ["", f"## Search seeds a {difference:g} difference needs", "",
              "At the measured spread of a run's random-normalized score (standard deviation "
              "over search seeds, pooled over searchers), a two-sided 5% test with 80% power "
              "needs this many search seeds per searcher to detect a difference of "
              f"{difference:g} (that share of what the native reward gains over a random "
              "policy) on one task:",
              "", "| task | pooled std (random-normalized) | seeds per searcher |",
              "|---|---|---|"]
    for task, v in result["seeds_for_difference"].items():
        if v["seeds_per_searcher"] is None:
            lines.append(f"| {task} | not measured (one seed) | — |")
        else:
            lines.append(f"| {task} | {v['pooled_std_normalized']:.3f} | "
                         f"{v['seeds_per_searcher']} |")
    return page(lines)


def _difference(result: dict) -> float:
    """The difference the recorded power statement is for (the same for every task)."""
    return next(iter(result["seeds_for_difference"].values()))["difference"]


def _gain(g: dict) -> str:
    return f"{g['mean']:+.0f} [{g['lo']:+.0f}, {g['hi']:+.0f}]"


def _search_length(land: dict | None) -> list[str]:
    """The landscape measured at the table's search length: what a searcher can use there."""
    if not land:
        return []
    ops = land["refinements"]
    lines = ["## The search length, checked with the landscape", "",
             f"`benchmarks/landscape.py` at {land['tasks'][next(iter(land['tasks']))]['frames']:,} "
             f"frames a candidate, {land['seeds_per_candidate']} seed a candidate, search seeds "
             f"{', '.join(map(str, land['search_seeds']))}, budget {land['budget']} (the "
             "calibration searchers and the feedback ablation; every score re-evaluated on "
             f"{land['reeval_seeds']} fresh seeds at that length). The same figures at the "
             "tasks' default frames are in [the landscape page](landscape.md).", "",
             "| task | heritability ρ | " + " | ".join(f"{op} over a fresh init" for op in ops)
             + " | best-first > worst-first | best-first > init-only |",
             "|---|---|" + "---|" * len(ops) + "---|---|"]
    for task, t in land["tasks"].items():
        p = t["p_improvement"]
        lines.append(f"| {task} | {t['heritability']['all']:.2f} | "
                     + " | ".join(_gain(t["gain_over_init"][op]) for op in ops) + " | "
                     + " | ".join(f"{p[k]['p']:.2f} [{p[k]['lo']:.2f}, {p[k]['hi']:.2f}]"
                                  for k in ("best_first>worst_first", "best_first>init_only"))
                     + " |")
    return lines + ["", "Over 3 search seeds the calibration pair's interval is as wide as the "
                    "whole range at this length as at the default one; the 10 seeds and budget "
                    "48 of this table are its test.", ""]


def plots(results: dict[str, dict], folder: Path) -> None:
    """The intervals and performance-profile plots the page shows."""
    result = results["search_efficiency"]
    if "aggregate" not in result:
        return
    import numpy as np

    from rf_gym.lab import stats

    stats.plot_intervals({a: {k: tuple(v) for k, v in m.items()}
                          for a, m in result["aggregate"].items()}, folder / INTERVALS_PNG)
    stats.plot_profiles({a: np.array(v) for a, v in result["normalized"].items()},
                        folder / PROFILES_PNG)


def headline(results: dict[str, dict]) -> str:
    result = results["search_efficiency"]
    done = f"{result['cells_done']} of {result['cells_total']} cells done"
    if "aggregate" not in result:
        return done
    iqm = ", ".join(f"{a} {m['IQM'][0]:.2f}" for a, m in sorted(
        result["aggregate"].items(), key=lambda item: -item[1]["IQM"][0]))
    need = ", ".join(f"{v['seeds_per_searcher']} on {task}"
                     for task, v in result["seeds_for_difference"].items()
                     if v["seeds_per_searcher"] is not None)
    return (f"{done}; random-normalized IQM over {len(result['seeds_complete'])} search "
            f"seed(s): {iqm}" + (f"; a {_difference(result):g} difference needs {need} "
                                 "search seeds per searcher" if need else ""))

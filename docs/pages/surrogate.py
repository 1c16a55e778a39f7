"""The page of ``benchmarks/surrogate.py``: how good and how fast the surrogate executor is."""

from __future__ import annotations

from .common import header, num, page, table

SUBJECT = "Surrogate executor"
SOURCES = ("surrogate",)


def render(results: dict[str, dict]) -> str:
    result = results["surrogate"]
    lines = header(
        "The surrogate executor: scores predicted from reward code", results,
        "`--executor surrogate` answers each candidate with a score predicted from its "
        "reward code (counts from its syntax tree: the state variables it reads, the shaping "
        "functions it calls, its constants in decades, its size and components), by "
        "scikit-learn's `GradientBoostingRegressor` fitted per task on the recorded real "
        "trainings packaged in `rf_gym/surrogate/data/`, plus one draw of the model's own "
        "held-out error. Its reward and component curves are copied from the nearest recorded "
        "trainings. Every output made with it says so. No other page uses it.")
    lines += ["## Held out, run by run", "",
              "Each training predicted by a model fitted without its run (5 folds grouped by "
              "run; every training of one code in the group of the run where it first "
              "appeared). Scores are scaled to [0, 1].", ""]
    rows = []
    for task, row in result["held_out"].items():
        rows.append([task, f"{row['records']} ({row['runs']})", num(row["spearman"]),
                     num(row["mae"], 3), num(row["mae_of_the_mean"], 3),
                     num(row["nearest_error_corr"]), row["repeated_codes"],
                     num(row["repeat_sd"], 3), num(row["error_sd"], 3)])
    lines += table(["task", "trainings (runs)", "Spearman ρ, predicted vs real",
                    "mean abs. error", "error of predicting the mean",
                    "error's correlation with its nearest training's",
                    "codes trained more than once", "their training-to-training s.d.",
                    "held-out error s.d."], rows)
    lines += ["", "Where the model's error is no smaller than the mean's, code counts do not "
              "predict the training's outcome. A negative correlation of each error with its "
              "nearest neighbour's (from another run) means no code quality that nearby codes "
              "share is left for a searcher's heritage to exploit; where repeated trainings of "
              "one code differ about as much as the held-out error, a training's own luck is "
              "as large as what the model gets wrong.", "",
              "Copied curves: how often they flag a component flat or dominant as its real "
              "curves do (agreement / agreement of always answering the commoner value / "
              "the real rate):", ""]
    rows = []
    for task, row in result["held_out"].items():
        flags = row["copied_curve_flags"]
        rows.append([task, f"{flags['components']} ({flags['covered']:.0%})",
                     *(" / ".join(num(flags[k][m]) for m in ("agreement", "base",
                                                              "real_rate"))
                       for k in ("flat", "dominant"))])
    lines += table(["task", "components (copied)", "flat", "dominant"], rows)
    lines += ["", "## Does it rank the searchers as real trainings do?", "",
              "The packaged real comparisons (`searchers_real.json`, re-evaluated scores of "
              "real `rf-gym compare` runs) against the same comparisons rerun on the "
              "surrogate:", ""]
    rows = [[task, row["seeds"], " > ".join(row["real_order"]),
             " > ".join(row["surrogate_order"]), num(row["kendall_tau"])]
            for task, row in result["searchers"].items()]
    lines += table(["task", "seeds", "real order", "surrogate order", "Kendall τ"], rows)
    lines += ["", "## How much the search choices matter on it", "",
              "The surrogate's noise-free estimate of the best node after searches of budget "
              "16, for rules that always apply one operator (on a best-scored node or on any "
              "node; init acts on the root only, so always init means fresh designs only), "
              "minus that of uniformly random choices on the same seeds, ± its standard "
              "error:", ""]
    first = next(iter(result["rules"].values()))
    names = [k for k in first if k not in ("random", "searches")]
    rows = [[task, row["searches"], num(row["random"], 3),
             *(f"{row[n]['gain']:+.3f} ± {row[n]['se']:.3f}" for n in names)]
            for task, row in result["rules"].items()]
    lines += table(["task", "searches", "random", *names], rows)
    lines += ["", "## One surrogate meta-step", "",
              "At the benchmark's tree size, alternating rounds of surrogate steps with rounds "
              "of the same step on an instant stand-in (the surrogate's own share is the "
              "difference), median and best round, ms:", ""]
    rows = []
    for agent, s in result["step"].items():
        met = "met" if s["surrogate_step_ms_median"] < s["goal_ms"] else "**missed**"
        rows.append([agent, num(s["surrogate_step_ms_median"]),
                     num(s["surrogate_step_ms_best_round"]), num(s["instant_step_ms_median"]),
                     num(s["surrogate_share_ms"]), f"{s['goal_ms']:g} ({met})"])
    lines += table(["agent", "surrogate step", "best round", "instant stand-in",
                    "surrogate's share", "goal"], rows)
    if any(s["surrogate_share_ms"] < 0 for s in result["step"].values()):
        lines += ["", "A negative share means the stand-in's steps took longer than the "
                  "surrogate's in this run: the two sides differ in more than the executor "
                  "(the stand-in's results carry no curves), and this machine's speed drifts."]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    rho = ", ".join(f"{t} {row['spearman']:.2f}" for t, row in
                    results["surrogate"]["held_out"].items())
    return f"held-out Spearman ρ, predicted vs real score: {rho}"

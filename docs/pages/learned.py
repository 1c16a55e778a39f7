"""The page of ``benchmarks/learned_searcher.py``: what a short RL training of the learned
searcher gains over random, training seed by training seed, on the surrogate."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Learned searcher"
SOURCES = ("learned_searcher",)


def render(results: dict[str, dict]) -> str:
    result = results["learned_searcher"]
    settings = ", ".join(f"`{k}={v}`" for k, v in result["settings"].items()) or "as shipped"
    lines = header(
        "The learned searcher: what a short training gains", results,
        "`--agent learned` is `sb3_contrib.MaskablePPO` with a policy whose one small network "
        "scores every node from the same features (`agents/learned_policy.py`), trained on "
        "`rf_gym.meta.rl.FlatActions` over the surrogate meta-env (`examples/train_searcher.py`; "
        "the package ships one, `agents/data/learned_searcher.zip`). Here, for each training "
        f"seed, a searcher trains for {result['steps']} meta-steps on the {result['task']} "
        f"surrogate (training budget {result['train_budget']}; settings {settings}), then it "
        f"and the random agent search the same {result['searches']} seeds at budget "
        f"{result['search_budget']}. The figure is the gain in the surrogate's noise-free "
        "estimate of the best node, with its paired standard error. These are "
        f"{result['scores']}; the learned searcher on real trainings is in "
        "[the searcher comparison](search_efficiency.md).")
    rows = [[row["seed"], f"{row['gain']:+.4f} ± {row['se']:.4f}", f"{row['train_seconds']:.0f}",
             ", ".join(f"{k} {v:.2f}" for k, v in row["operators"].items())]
            for row in result["training_seeds"]]
    lines += table(["training seed", "gain over random", "training s",
                    "share of each operator in its searches"], rows)
    spread = result["se_across_seeds"]
    lines += ["", f"Random's estimated best: {result['random']:.4f}. Above random: "
              f"{result['above_random']} of {len(result['training_seeds'])} training seeds; "
              f"mean gain {result['mean_gain']:+.4f}"
              + (f" ± {spread:.4f} (standard error across seeds)." if spread else "."), "",
              "What each operator's steps gain under random choice, against the mean gain of "
              "all steps at the same point of the search (what a training scored step by "
              "step learns from), and random's share of each:", ""]
    paid, chance = result["random_gain_per_step_by_operator"], result["random_operators"]
    lines += table(["operator", "gain per step", "random's share"],
                   [[op, f"{paid[op]:+.4f}", f"{chance[op]:.2f}"] for op in paid])
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    r = results["learned_searcher"]
    return (f"{r['steps']} meta-steps of training on the {r['task']} surrogate: "
            f"{r['mean_gain']:+.4f} over random's {r['random']:.3f} (estimated best), "
            f"{r['above_random']} of {len(r['training_seeds'])} training seeds above it")

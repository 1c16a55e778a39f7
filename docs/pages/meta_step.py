"""The page of ``benchmarks/meta_env_overhead.py``: what a meta-step costs besides training."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Search overhead"
SOURCES = ("meta_env_overhead",)


def render(results: dict[str, dict]) -> str:
    result = results["meta_env_overhead"]
    goal = result["goal_ms"]
    k = result["seeds_per_candidate"]
    lines = header(
        "Search overhead: the meta-environment's own step", results,
        f"The `{result['agent']}` agent on cartpole-swingup with the offline programmatic "
        f"designer, {k} seed(s) a candidate{', racing' if result['intensify'] else ''}; the "
        "training is replaced by an instant stand-in, so a step here is everything else: the "
        "designer's proposal, the sandbox's compile and smoke test (in the reused smoke-test "
        "child), self-verify, partner choice, the SQLite commit, the action mask and the "
        f"observation. The tree is grown to each size, then {result['steps']} steps are timed "
        f"one by one. Goal: under {goal:g} ms a step.")
    rows = []
    for size, row in result["sizes"].items():
        verdict = "met" if row["step_ms_median"] < goal else "**missed**"
        rows.append([size, f"{row['step_ms_median']:.2f} ({verdict})",
                     f"{row['step_ms_p90']:.2f}",
                     f"{row['sandbox_compile_and_smoke_ms']:.2f}", f"{row['mask_ms']:.3f}",
                     f"{row['tree_arrays_ms']:.4f}"])
    lines += table(["nodes", "step, median ms", "step, 90th percentile ms",
                    "of which at most: compile and smoke test of a new code, ms",
                    "action mask, ms", "observation arrays, ms"], rows)
    lines += ["", "The compile and smoke-test column times a fresh compile of the tree's last "
              "codes with the smoke test's outcome forgotten; in a step the smoke test runs "
              "while the designer rates the candidate, and a code seen before skips both "
              "(they are kept by code hash). The step does not grow with the tree: the mask "
              "and the observation arrays are kept up to date as nodes are added."]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    result = results["meta_env_overhead"]
    return ", ".join(f"{row['step_ms_median']:.1f} ms a meta-step at {size} nodes"
                     for size, row in result["sizes"].items()) + \
        f" (goal {result['goal_ms']:g} ms), training excluded"

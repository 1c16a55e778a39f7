"""The page of ``benchmarks/meta_env_overhead.py``: what a meta-step costs besides training."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Search overhead"
SOURCES = ("meta_env_overhead",)


LABELS = {"k1": "one seed a candidate", "k4": "4 seeds a candidate",
          "k4_intensify": "4 seeds a candidate, racing", "custom": "the setting named"}


def render(results: dict[str, dict]) -> str:
    result = results["meta_env_overhead"]
    goal = result["goal_ms"]
    lines = header(
        "Search overhead: the meta-environment's own step", results,
        f"The `{result['agent']}` agent on cartpole-swingup with the offline programmatic "
        "designer; the training is replaced by an instant stand-in, so a step here is "
        "everything else: the designer's proposal, the sandbox's compile and smoke test (in "
        "the reused smoke-test child), self-verify, partner choice, racing where it is on, the "
        "SQLite commit, the action mask and the observation. The tree is grown to each size, "
        f"then {result['steps']} steps are timed one by one. Goal: under {goal:g} ms a step.")
    rows = []
    for name, setting in result["settings"].items():
        for size, row in setting["sizes"].items():
            verdict = "met" if row["step_ms_median"] < goal else "**missed**"
            rows.append([LABELS.get(name, name), size,
                         f"{row['step_ms_median']:.2f} ({verdict})", f"{row['step_ms_p90']:.2f}",
                         f"{row['sandbox_compile_and_smoke_ms']:.2f}", f"{row['mask_ms']:.4f}",
                         f"{row['tree_arrays_ms']:.4f}"])
    lines += table(["setting", "nodes", "step, median ms", "step, 90th percentile ms",
                    "a fresh compile and smoke test, ms", "action mask, ms",
                    "observation arrays, ms"], rows)
    lines += ["", "The compile and smoke-test column times a fresh compile of the tree's last "
              "codes with the smoke test's outcome forgotten; in a step the smoke test runs "
              "while the designer rates the candidate, and a code seen before skips both "
              "(they are kept by code hash). The step does not grow with the tree: the mask "
              "and the observation arrays are kept up to date as nodes are added."]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    result = results["meta_env_overhead"]
    largest = {name: max(setting["sizes"], key=int) for name, setting in
               result["settings"].items()}
    parts = [f"{setting['sizes'][largest[name]]['step_ms_median']:.1f} ms "
             f"({LABELS.get(name, name)})" for name, setting in result["settings"].items()]
    size = next(iter(largest.values()))
    return (f"a meta-step at {size} nodes, training excluded: {', '.join(parts)}; goal "
            f"{result['goal_ms']:g} ms")

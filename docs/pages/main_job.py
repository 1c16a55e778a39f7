"""The page of ``benchmarks/main_job.py``: the README's first command, as a user runs it."""

from __future__ import annotations

from .common import header, page

SUBJECT = "Main job"
SOURCES = ("main_job",)


def render(results: dict[str, dict]) -> str:
    r = results["main_job"]
    best = r["best"]
    scores = ", ".join(f"{s:.1f}" for s in r["reeval_scores"])
    curve = ", ".join(f"{v:.3f}" for v in r["best_scaled_score_curve"])
    lines = header(
        "The main job", results,
        f"`{r['run']}` from the command line, with an empty training cache: the offline "
        f"programmatic designer, the `{r['profile']}` profile, seeds a candidate: "
        f"{r['seeds_per_candidate']}, each task's default frames, one worker per core.")
    lines += [
        f"- Wall time of the whole command (search, re-evaluation, report): {r['wall_s']:.0f} s.",
        f"- Candidates: {r['candidates']}, of which {r['failed']} failed.",
        *_throughput(r),
        f"- The best is node {best['id']} (operator `{best['operator']}`), {best['score']:.2f} in "
        "its own training in the search.",
        f"- **The run's score**, its reward retrained on seeds "
        f"{', '.join(map(str, r['reeval_seeds']))}: **{r['run_score']:.1f} ± "
        f"{r['run_score_std']:.1f}** ({scores}), scaled {r['run_score_scaled']:.3f}.",
        f"- The best scaled score after each candidate: {curve}.",
        "",
        "With native float kernels the same command builds the same tree on the same machine; "
        "another CPU's kernels build another unless the run is `--reproducible` "
        "([reproducibility](numerics.md)).",
    ]
    return page(lines)


def _throughput(r: dict) -> list[str]:
    if "candidates_per_hour" not in r:
        return []
    return [f"- The search alone ({r['search_s']:.0f} s, {r['workers']} workers, "
            f"{r['frames_trained']:,} frames): **{r['candidates_per_hour']:.0f} candidates an "
            f"hour**, against a physics bound of {r['physics_bound_per_hour']:.0f} (every "
            f"frame at the batched physics' rate alone, {r['physics_fps']:,.0f} frames/s a "
            f"core, [inner loop](inner_loop.md)): {r['vs_physics_bound']:.2f} of the bound."]


def headline(results: dict[str, dict]) -> str:
    job = results["main_job"]
    best = f"best node {job['best']['id']}, {job['best']['score']:.1f} in the search"
    score = f"{job['run_score']:.1f} ± {job['run_score_std']:.1f}"
    seeds = len(job["reeval_seeds"])
    return f"run score {score} on {seeds} fresh seeds ({best}); {job['wall_s']:.0f} s"

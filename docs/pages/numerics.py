"""The page of ``benchmarks/numerics.py``: what pinned float kernels cost."""

from __future__ import annotations

from .common import header, page, ratio

SUBJECT = "Reproducibility"
SOURCES = ("numerics",)


def render(results: dict[str, dict]) -> str:
    result = results["numerics"]
    lines = header("Reproducibility: pinned float kernels", results) + [
        "`--reproducible` trains (and, under `rf-gym run`, searches) with the float kernels "
        "of `rf_gym.training.numerics.PINNED_ENV`, so a training gives the same floats on any "
        "x86-64 machine. Every figure is native kernels against pinned ones in the same run, "
        "each training in a fresh process.",
        "",
        "| task | frames | candidate s, native | candidate s, pinned | pinned / native | "
        "repeatable | same floats under an imitated CPU | imitation changes native |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task, row in result["tasks"].items():
        times = row["candidate_s"]
        lines.append(
            f"| {task} | {result['frames']} | {', '.join(map(str, times['native']))} | "
            f"{', '.join(map(str, times['pinned']))} | {ratio(row['pinned_vs_native'])} | "
            f"{'yes' if all(row['repeatable'].values()) else 'NO'} | "
            f"{'yes' if row['identical_under_imitation'] else 'NO'} | "
            f"{'yes' if row['native_changes'] else 'no'} |")
    step, start = result["meta_step_ms"], result["worker_start_s"]
    lines += [
        "",
        f"- Meta-step (64 nodes, instant training, median of 60 steps): "
        f"{step['native']:.2f} ms native, "
        f"{step['pinned']:.2f} ms in a search process started pinned "
        f"({ratio(step['pinned_vs_native'])}).",
        f"- Two workers started and one tiny job run: {start['native']} s forked (native), "
        f"{start['pinned']} s spawned pinned (a fresh interpreter imports torch).",
        "- An imitated CPU: the environment sets `ATEN_CPU_CAPABILITY`, `MKL_CBWR`, "
        "`OPENBLAS_CORETYPE`, `NPY_DISABLE_CPU_FEATURES` and `GLIBC_TUNABLES` the way another "
        "CPU would make the libraries choose, and the pinned training still gives the same "
        "curves to the last bit.",
    ]
    base = result.get("vs_baseline")
    if base:
        lines += [
            "",
            "Against the code before this change (`--baseline`), native kernels, a reward "
            "program on cartpole-swingup at its default frames:",
            "",
            "| | this code | code before | ratio |",
            "|---|---|---|---|",
            f"| candidate s | {', '.join(map(str, base['candidate_s']['this']))} | "
            f"{', '.join(map(str, base['candidate_s']['baseline']))} | "
            f"{ratio(base['candidate_this_vs_baseline'])} |",
            f"| meta-step ms | {', '.join(map(str, base['meta_step_ms']['this']))} | "
            f"{', '.join(map(str, base['meta_step_ms']['baseline']))} | "
            f"{ratio(base['meta_step_this_vs_baseline'])} |",
            "",
            f"Same candidate score with both: {'yes' if base['same_score'] else 'no'}.",
        ]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    tasks = results["numerics"]["tasks"]
    return "pinned float kernels cost " + ", ".join(
        f"{t} {row['pinned_vs_native']:.2f}x" for t, row in tasks.items()) + " a candidate"

"""The feedback text a designer reads about a trained candidate.

For every reward component and for the task score and episode length: values at ~10 evenly
spaced points of training, then max, mean and min; then analysis tips. A failed candidate's
feedback is its error.
"""

from __future__ import annotations

import dataclasses

import numpy as np

FAILURE_KINDS: dict[str, str] = {
    "designer": "The designer gave no usable reward code, so nothing was trained.",
    "reward_code": "The reward code was rejected before training, so no policy was trained.",
    "reward_runtime": "The reward function failed during training, so no policy was scored.",
    "training": "The training failed for a reason outside the reward code, so no policy was "
                "scored.",
    "timeout": "The training ran past its time limit and was stopped, so no policy was scored.",
    "memory": "The training ran out of memory and was stopped, so no policy was scored.",
    "worker": "The worker process running the training died, so no policy was scored.",
}
"""What can fail about a candidate, and the headline its feedback opens with."""

POINTS = 10
FLAT_RELATIVE_RANGE = 0.05
DOMINANT_SHARE = 0.8
NEAR_ZERO_SCORE = 0.05


@dataclasses.dataclass(frozen=True)
class FeedbackOptions:
    """What the feedback shows (the switches of the feedback ablation).

    Attributes:
        trajectories: Show the values at evenly spaced points of training.
        statistics: Show max, mean and min.
        tips: Append the analysis tips.
    """

    trajectories: bool = True
    statistics: bool = True
    tips: bool = True


def sample_points(values: list[float], n: int = POINTS) -> list[float]:
    """``n`` values taken at evenly spaced indices (all of them when there are fewer)."""
    if len(values) <= n:
        return list(values)
    idx = np.linspace(0, len(values) - 1, n).round().astype(int)
    return [values[i] for i in idx]


def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"


def _header(result, seeds: list, points: int, opts: FeedbackOptions, scaled: bool,
            components: bool) -> str:
    trained = (f"We trained {len(seeds)} PPO policies (independent seeds) for "
               f"{result.frames} frames each with this reward." if len(seeds) > 1 else
               f"We trained a PPO policy for {result.frames} frames with this reward.")
    mean = " (mean over the seeds)" if len(seeds) > 1 else ""
    shown = f" Values{mean} at {points} evenly spaced points of training" \
        if opts.trajectories and points else f" Values{mean}" if opts.statistics else ""
    if shown and opts.statistics:
        shown += ", then their max, mean and min"
    scale = "" if not (shown and scaled) else (
        " The components are the reward code's own values, unscaled; the total is the reward "
        "as PPO learned from it, divided by a running scale of its return." if components
        else " The total is the reward as PPO learned from it, divided by a running scale of "
        "its return.")
    return f"{trained}{scale}{shown + ':' if shown else ''}"


def _line(label: str, values: list[float], opts: FeedbackOptions, points: int = POINTS
          ) -> str:
    shown = sample_points(values)
    parts = [f"{label}:"]
    if opts.trajectories and len(shown) < points:
        parts.append(f"({len(shown)} points logged)")
    if opts.trajectories:
        parts.append("[" + ", ".join(_fmt(v) for v in shown) + "]")
    if opts.statistics:
        parts.append(f"Max: {_fmt(max(values))}, Mean: {_fmt(float(np.mean(values)))}, "
                     f"Min: {_fmt(min(values))}")
    return " ".join(parts)


MIN_POINTS_FOR_TREND = 3


def is_flat(values: list[float]) -> bool:
    if len(values) < MIN_POINTS_FOR_TREND:
        return False
    lo, hi = min(values), max(values)
    scale = max(abs(lo), abs(hi), 1e-8)
    return (hi - lo) / scale < FLAT_RELATIVE_RANGE


def component_curves(curves: dict[str, list]) -> dict[str, list[float]]:
    """The ``component/<name>`` training curves as ``name -> values``."""
    return {k.split("/", 1)[1]: [v for _, v in c] for k, c in curves.items()
            if k.startswith("component/")}


def component_shares(components: dict[str, list[float]]) -> dict[str, float]:
    """Each component's share of the summed mean magnitudes (components without values are
    left out)."""
    means = {k: abs(float(np.mean(v))) for k, v in components.items() if v}
    total = sum(means.values()) or 1.0
    return {k: m / total for k, m in means.items()}


def is_dominant(name: str, shares: dict[str, float]) -> bool:
    """Whether ``name`` dominates the other components (:data:`DOMINANT_SHARE`)."""
    return len(shares) > 1 and shares.get(name, 0.0) > DOMINANT_SHARE


def component_tips(components: dict[str, list[float]]) -> list[str]:
    """Tips on components that barely move or that dominate the others."""
    tips = []
    shares = component_shares(components)
    for name, values in components.items():
        if not values:
            continue
        if is_flat(values):
            tips.append(f"Component '{name}' barely changes during training: rescale it, "
                        "change its temperature, or drop it.")
        if is_dominant(name, shares):
            tips.append(f"Component '{name}' is {shares[name]:.0%} of the total reward "
                        "magnitude and dominates the others: scale it down.")
    return tips


TOTAL_LABEL = "total reward as PPO learned from it (mean per step, scaled)"
"""The label of the reward curve: the reward after PPO's reward scaling (divided by a
running scale of the discounted return), where the components are the reward code's own."""


def build_feedback(result, options: FeedbackOptions | None = None) -> str:
    """Feedback text for a :class:`~rf_gym.training.TrainingResult`. Each line of values
    says how many points it shows when it shows fewer than the header's count (a curve with
    fewer logged points: the task score of long episodes)."""
    opts = options or FeedbackOptions()
    if not result.ok:
        return failure_feedback(result.failure or "training", result.error or "unknown error")
    curves = result.curves
    seeds = getattr(result, "seed_results", None) or []
    components = component_curves(curves)
    rows = [(f"{name} (mean per step)", values) for name, values in components.items()]
    if "reward" in curves:
        rows.append((TOTAL_LABEL, [v for _, v in curves["reward"]]))
    rows += [(label, [v for _, v in curves[key]])
             for key, label in (("score", f"task score ({result.score_name})"),
                                ("episode_length", "episode length")) if key in curves]
    if len(seeds) > 1 and (spread := _spread(seeds, "score")):
        rows.append(("task score spread across seeds (std)", spread))
    points = max((len(sample_points(v)) for _, v in rows), default=0)
    lines = [_header(result, seeds, points, opts, "reward" in curves, bool(components))]
    lines += [_line(label, values, opts, points) for label, values in rows]
    pruned = getattr(result, "pruned", None)
    if pruned is not None:
        lines.append(f"Training was stopped early, after {pruned[0]} frames: its task score "
                     f"there, {_fmt(result.score)} (scaled: {result.scaled_score:.3f}, "
                     f"deterministic evaluation, {len(result.eval_scores)} episodes), trailed "
                     f"the median of the earlier candidates at that point ({_fmt(pruned[1])}).")
    elif len(seeds) > 1:
        per_seed = ", ".join(_fmt(r.score) for r in seeds)
        lines.append(f"Final task score, mean over {len(seeds)} seeds (deterministic "
                     f"evaluation, {len(seeds[0].eval_scores)} episodes each): "
                     f"{_fmt(result.score)} +- {_fmt(result.score_se)} standard error "
                     f"(scaled: {result.scaled_score:.3f}); per seed: {per_seed}")
    else:
        lines.append(f"Final task score (deterministic evaluation, {len(result.eval_scores)} "
                     f"episodes): {_fmt(result.score)} (scaled: {result.scaled_score:.3f})")
    if getattr(result, "diverged_episodes", 0):
        lines.append(f"The physics became unstable (NaN or diverging state) in "
                     f"{result.diverged_episodes} training episodes; each was ended there. "
                     "Extreme actions or forces may be what the reward encourages.")
    if opts.tips:
        lines += _tips(result, components)
    return "\n".join(lines)


def _spread(results, key: str) -> list[float]:
    """The standard deviation across seeds of a curve, at the points every seed logged."""
    by_frames: dict[int, list[float]] = {}
    for result in results:
        for frames, value in result.curves.get(key, []):
            by_frames.setdefault(int(frames), []).append(float(value))
    return [float(np.std(v, ddof=1)) for _, v in sorted(by_frames.items())
            if len(v) == len(results)]


def failure_feedback(kind: str, error: str) -> str:
    """The feedback of a failed candidate: what failed (a :data:`FAILURE_KINDS` key), then
    the error."""
    return f"{FAILURE_KINDS[kind]}\nError: {error}"


TIPS_HEADER = "Analysis tips:"
"""The line that opens the feedback's analysis tips."""


def without_tips(feedback: str) -> str:
    """A feedback text without its analysis tips (its statistics and score only)."""
    head, _, _ = feedback.partition("\n" + TIPS_HEADER)
    return head.rstrip()


def _tips(result, components: dict[str, list[float]]) -> list[str]:
    tips = ["", TIPS_HEADER]
    if result.scaled_score < NEAR_ZERO_SCORE:
        tips.append("The task score is near zero: the policy did not learn the task. "
                    "Rethink the whole reward function rather than tuning it.")
    tips += component_tips(components)
    if len(tips) > 2:
        return tips
    if not components:
        tips.append("The reward reports no components, so none can be judged flat or "
                    "dominant; name its terms as components to see each one's share.")
    elif len(components) == 1:
        tips.append("The reward has one component, and it changes during training; refine "
                    "it, or add terms that relate directly to the task score.")
    else:
        tips.append("No component is flat or dominant; refine the terms that relate most "
                    "directly to the task score.")
    return tips

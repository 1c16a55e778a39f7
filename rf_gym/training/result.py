"""What a training produced: :class:`TrainingResult`, one seed's or a k-seed job's.

A k-seed job's result is its seeds' results combined (:func:`combine_seeds`): the score is
the mean of the seeds' scores, with its standard error, and each seed's own result is kept
(``seed_results``), so the training cache can store and reuse every seed on its own.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
import torch

from rf_gym.reward import RewardCodeError
from rf_gym.reward.text_limits import MAX_ERROR_CHARS, clip
from rf_gym.training import jsonio
from rf_gym.training.feedback import FAILURE_KINDS, build_feedback

Curve = list[tuple[int, float]]
SCORES = ("final", "peak")
"""Score definitions of a training: ``final`` (the deterministic evaluation of the policy
at the end) or ``peak`` (the highest point of the training's ``score`` curve, the mean task
score of the episodes finished in a batch, as the official codes take the maximum of their
training curve; the final evaluation where no episode finished)."""


@dataclasses.dataclass
class TrainingResult:
    """What one inner training produced.

    Attributes:
        task: Task name.
        reward: ``"native"``, ``"sparse"`` or ``"program"``.
        ok: False when the training failed; ``error`` then says why.
        score: Mean task score of the deterministic evaluation episodes (NaN when failed);
            with several seeds, the mean of the seeds' scores.
        scaled_score: ``score`` mapped to ``[0, 1]`` by the task's declared range (0 when failed).
        eval_scores: Score of each evaluation episode (every seed's, seed by seed).
        curves: ``name -> [(frames, value), ...]``: ``score`` and ``episode_length`` of finished
            training episodes, ``reward`` and ``component/<name>`` as mean per step per batch;
            with several seeds, the mean over the seeds at each point.
        frames: Environment frames each seed trained on.
        wall_time: Seconds, training and evaluation.
        seed: The training seed (the first, with several).
        error: The failure, as text, or None (clipped at
            :data:`~rf_gym.reward.text_limits.MAX_ERROR_CHARS`).
        score_name: What the score is.
        train_time: Seconds spent collecting and updating (no evaluation).
        checkpoints: ``(frames, train_time, score)`` of the evaluations run during training
            (``eval_every``), for time-to-score measurements.
        failure: What failed (a key of :data:`~rf_gym.training.feedback.FAILURE_KINDS`),
            or None.
        diverged_episodes: Training episodes cut because the physics became invalid.
        pruned: ``(frames, median)`` when the training was stopped early at that checkpoint
            because its score trailed the earlier candidates' median there (``score`` is
            then that checkpoint's); None when it ran to the end.
        seeds: Every seed trained, in order (one: ``[seed]``).
        seed_scores: With several seeds, each seed's score, in ``seeds`` order (one seed:
            empty, its score is ``score``; :meth:`scores_by_seed` gives both alike).
        score_se: Standard error of ``score`` over the seeds (NaN with one seed).
        seed_results: With several seeds, each seed's own result; else empty.
        policy: The final policy (the first seed's, with several), as
            :meth:`~rf_gym.training.policy_io.Policy.to_dict` stores it; None when the
            training failed or trained nothing (a surrogate's prediction).
    """

    task: str
    reward: str
    ok: bool
    score: float
    scaled_score: float
    eval_scores: list[float]
    curves: dict[str, Curve]
    frames: int
    wall_time: float
    seed: int
    error: str | None = None
    score_name: str = "episode return"
    train_time: float = 0.0
    checkpoints: list[tuple[int, float, float]] = dataclasses.field(default_factory=list)
    failure: str | None = None
    diverged_episodes: int = 0
    pruned: tuple[int, float] | None = None
    seeds: list[int] = dataclasses.field(default_factory=list)
    seed_scores: list[float] = dataclasses.field(default_factory=list)
    score_se: float = math.nan
    seed_results: list[TrainingResult] = dataclasses.field(default_factory=list)
    policy: dict | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not self.seeds:
            self.seeds = [self.seed]
        if self.error is not None:  # whatever the failure's text held (an exception's repr)
            self.error = clip(self.error, MAX_ERROR_CHARS)

    @classmethod
    def failed(cls, task: str, reward: str, error: str, seed: int, wall_time: float = 0.0,
               score_name: str = "episode return", failure: str = "training",
               seeds: Sequence[int] = ()) -> TrainingResult:
        """A failed result: no score, no curves; ``failure`` says what failed and ``error``
        how."""
        if failure not in FAILURE_KINDS:
            raise ValueError(f"failure must be one of {sorted(FAILURE_KINDS)}, got {failure!r}")
        return cls(task, reward, False, math.nan, 0.0, [], {}, 0, wall_time, seed, error,
                   score_name, failure=failure, seeds=list(seeds) or [seed])

    @property
    def feedback(self) -> str:
        """The training feedback text a designer reads."""
        return build_feedback(self)

    def scores_by_seed(self) -> list[float]:
        """Each seed's score, in ``seeds`` order (empty when the training failed)."""
        return [r.score for r in self.per_seed()] if self.ok else []

    def per_seed(self) -> list[TrainingResult]:
        """Each seed's own result (this result itself when it has one seed)."""
        return self.seed_results or [self]

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, record: dict) -> TrainingResult:
        """The inverse of :meth:`to_dict` (JSON lists back to tuples, ``null`` scores back to
        NaN)."""
        record = dict(record)
        for key in ("score", "score_se"):
            record[key] = jsonio.number(record.get(key))
        record["curves"] = {k: [tuple(p) for p in v] for k, v in record["curves"].items()}
        record["checkpoints"] = [tuple(c) for c in record.get("checkpoints", [])]
        if record.get("pruned") is not None:
            record["pruned"] = tuple(record["pruned"])
        record["seed_results"] = [cls.from_dict(r) for r in record.get("seed_results", [])]
        return cls(**record)


def curve_mean(name: str, values: torch.Tensor | Sequence[float]) -> float:
    """The mean of one batch's ``values`` for the training curve ``name``, summed in
    float64: float32 values that are each finite (the sandbox checks every output) cannot
    overflow it, as a float32 sum of a few 1e38 does.

    Raises:
        RewardCodeError: kind ``nonfinite``, if the mean is not finite all the same.
    """
    mean = torch.as_tensor(values, dtype=torch.float64).mean().item()
    return finite_statistic(f"the mean of the {name!r} curve over a batch", mean)


def finite_statistic(what: str, value: float) -> float:
    """``value``, a statistic of a training, if it is finite.

    Raises:
        RewardCodeError: kind ``nonfinite`` naming ``what``: the training fails there (as
            the reward's own NaN does), so no NaN or inf reaches its curves, its feedback or
            the files it is stored in.
    """
    value = float(value)
    if not math.isfinite(value):
        raise RewardCodeError("nonfinite", f"{what} is {value}, not a finite number")
    return value


def standard_error(values: Sequence[float]) -> float:
    """Sample standard deviation over sqrt(n) (NaN for fewer than two values)."""
    if len(values) < 2:
        return math.nan
    return float(np.std(values, ddof=1) / math.sqrt(len(values)))


def combine_seeds(results: Sequence[TrainingResult], scale: Callable[[float], float],
                  wall_time: float | None = None, train_time: float | None = None
                  ) -> TrainingResult:
    """One result for a job from its seeds' results (in seed order).

    The job is ok when every seed is; a failed seed fails the job, its error naming the
    seed, and the seeds that finished keep their results in ``seed_results``. The score is
    the mean of the seeds' scores (scaled by ``scale``, the task's own scaling), the curves
    the mean over seeds at each point, the checkpoints the mean score at each."""
    results = list(results)
    if len(results) == 1:
        return results[0]
    first = results[0]
    seeds = [r.seed for r in results]
    wall = wall_time if wall_time is not None else sum(r.wall_time for r in results)
    train_time = train_time if train_time is not None else sum(r.train_time for r in results)
    failed = [r for r in results if not r.ok]
    if failed:
        bad = failed[0]
        out = TrainingResult.failed(first.task, first.reward,
                                    f"seed {bad.seed} ({seeds.index(bad.seed) + 1} of "
                                    f"{len(seeds)}): {bad.error}", first.seed, wall,
                                    first.score_name, bad.failure or "training", seeds)
        out.seed_results = results
        return out
    scores = [r.score for r in results]
    score = float(np.mean(scores))
    pruned = first.pruned if all(r.pruned is not None for r in results) else None
    return TrainingResult(
        first.task, first.reward, True, score, scale(score),
        [s for r in results for s in r.eval_scores], _mean_curves(results), first.frames,
        wall, first.seed, None, first.score_name, train_time, _mean_checkpoints(results),
        diverged_episodes=sum(r.diverged_episodes for r in results), pruned=pruned,
        seeds=seeds, seed_scores=scores, score_se=standard_error(scores),
        seed_results=results, policy=first.policy)


def _mean_curves(results: Sequence[TrainingResult]) -> dict[str, Curve]:
    """Pointwise means of the curves every seed logged at the same frames."""
    out: dict[str, Curve] = {}
    for name in results[0].curves:
        by_frames: dict[int, list[float]] = {}
        for result in results:
            for frames, value in result.curves.get(name, []):
                by_frames.setdefault(int(frames), []).append(float(value))
        out[name] = [(f, float(np.mean(v))) for f, v in sorted(by_frames.items())]
    return out


def _mean_checkpoints(results: Sequence[TrainingResult]) -> list[tuple[int, float, float]]:
    points = [r.checkpoints for r in results]
    if not all(len(p) == len(points[0]) for p in points):
        return []
    return [(rows[0][0], float(np.mean([r[1] for r in rows])),
             float(np.mean([r[2] for r in rows]))) for rows in zip(*points, strict=True)]


def peak_score(result: TrainingResult) -> float:
    """The highest point of one seed's training ``score`` curve (its final score if the
    curve is empty)."""
    points = [value for _, value in result.curves.get("score", [])]
    return float(max(points)) if points else result.score


def rescore(result: TrainingResult, kind: str, scale: Callable[[float], float]
            ) -> TrainingResult:
    """``result`` scored by definition ``kind`` (:data:`SCORES`), seed by seed and then
    combined as a k-seed job is; a failed result is returned as it is."""
    if kind not in SCORES:
        raise ValueError(f"unknown score {kind!r}; expected one of {', '.join(SCORES)}")
    if kind == "final" or not result.ok:
        return result
    if result.seed_results:
        return combine_seeds([rescore(r, kind, scale) for r in result.seed_results], scale,
                             result.wall_time, result.train_time)
    score = peak_score(result)
    return dataclasses.replace(result, score=score, scaled_score=scale(score))

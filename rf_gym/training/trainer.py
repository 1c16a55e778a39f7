"""``train``: one inner PPO training with a candidate reward, scored by the task's fitness."""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
from collections.abc import Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase

from envs import TaskSpec, make_task
from rf_gym.reward import RewardCodeError, reset_torch_state
from rf_gym.training.feedback import FAILURE_KINDS, build_feedback
from rf_gym.training.limits import DEFAULT_LIMITS, TrainingLimits, TrainingTimeLimit
from rf_gym.training.normalize import ObservationNormalizer, ReturnScaler
from rf_gym.training.ppo import PPOConfig, build_learner
from rf_gym.training.pruning import CHECKPOINT_CURVE
from rf_gym.training.rollout import Episodes, Rollout
from rf_gym.training.sampler import GaussianSampler

Curve = list[tuple[int, float]]
EVAL_SEED_OFFSET = 1_000_003
"""A training with seed s is evaluated on episodes seeded from s + this."""


@dataclasses.dataclass
class TrainingResult:
    """What one inner training produced.

    Attributes:
        task: Task name.
        reward: ``"native"``, ``"sparse"`` or ``"program"``.
        ok: False when the training failed; ``error`` then says why.
        score: Mean task score of the deterministic evaluation episodes (NaN when failed).
        scaled_score: ``score`` mapped to ``[0, 1]`` by the task's declared range (0 when failed).
        eval_scores: Score of each evaluation episode.
        curves: ``name -> [(frames, value), ...]``: ``score`` and ``episode_length`` of finished
            training episodes, ``reward`` and ``component/<name>`` as mean per step per batch.
        frames: Environment frames used for training.
        wall_time: Seconds, training and evaluation.
        seed: The training seed.
        error: The failure, as text, or None.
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

    @classmethod
    def failed(cls, task: str, reward: str, error: str, seed: int, wall_time: float = 0.0,
               score_name: str = "episode return", failure: str = "training"
               ) -> TrainingResult:
        """A failed result: no score, no curves; ``failure`` says what failed and ``error``
        how."""
        if failure not in FAILURE_KINDS:
            raise ValueError(f"failure must be one of {sorted(FAILURE_KINDS)}, got {failure!r}")
        return cls(task, reward, False, math.nan, 0.0, [], {}, 0, wall_time, seed, error,
                   score_name, failure=failure)

    @property
    def feedback(self) -> str:
        """The training feedback text a designer reads (DESIGN §6)."""
        return build_feedback(self)

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return dataclasses.asdict(self)


def train(
    task: str | TaskSpec,
    reward="native",
    *,
    frames: int | None = None,
    seed: int = 0,
    config: PPOConfig | None = None,
    device: str | torch.device = "cpu",
    num_threads: int | None = 1,
    eval_every: int | None = None,
    stop_score: float | None = None,
    max_train_seconds: float | None = None,
    progress: Callable[[int, float | None], None] | None = None,
    limits: TrainingLimits | None = None,
    checkpoint_frames: Sequence[int] = (),
    prune_below: Sequence[tuple[int, float]] = (),
) -> TrainingResult:
    """Trains a PPO policy on ``task`` with ``reward`` and measures the task's own score.

    Args:
        task: A task name or spec.
        reward: ``"native"``, ``"sparse"`` or a :class:`~rf_gym.reward.RewardProgram`.
        frames: Training frames (default: the task's ``frames_per_candidate``).
        seed: Seeds the networks, the minibatch order and every simulator copy.
        config: PPO hyperparameters; the fields it leaves to the task (None) take the
            task's ``ppo_defaults``.
        device: Where the networks live; physics always runs on the CPU.
        num_threads: torch intra-op threads (1 keeps runs reproducible and leaves the other
            cores to parallel candidates); None leaves torch's setting alone.
        eval_every: Also evaluate every this many frames (``checkpoints``); None: only at
            the end.
        stop_score: With ``eval_every``, stop once a checkpoint's score reaches this.
        max_train_seconds: Stop collecting once training (collection and updates, not
            evaluation) has taken this long, whatever ``frames`` says: the score a reward
            reaches in a given wall time.
        progress: Called after each batch with the frames so far and the mean task score
            of the episodes the batch finished (None if none did), for live views.
        limits: Wall time of the whole training (checked after each batch), and the reward
            code's share of it (see :class:`~rf_gym.training.limits.TrainingLimits`).
        checkpoint_frames: Also evaluate when training reaches each of these frame counts
            (kept in ``checkpoints`` and in the ``checkpoint_score`` curve), for a pruner.
        prune_below: ``(frames, threshold)``: stop at that checkpoint if its score is below
            the threshold (see :mod:`rf_gym.training.pruning`); the result is then
            ``pruned``, with the checkpoint's score.

    Returns:
        A :class:`TrainingResult`. A crash inside training (for example the reward code
        raising on a state the smoke test never saw) gives ``ok=False`` with the error.
    """
    spec = make_task(task)
    frames = int(frames if frames is not None else spec.frames_per_candidate)
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    cfg = fit_config((config or PPOConfig()).for_task(spec.ppo_defaults), frames)
    _check_reward(reward, spec)
    if num_threads is not None:
        torch.set_num_threads(num_threads)
    start = time.perf_counter()
    source = reward if isinstance(reward, str) else "program"
    try:
        plan = _Plan(eval_every, stop_score, max_train_seconds, limits or DEFAULT_LIMITS,
                     tuple(sorted(set(checkpoint_frames) | {f for f, _ in prune_below})),
                     dict(prune_below))
        run = _run(spec, reward, frames, seed, cfg, torch.device(device), plan, progress)
    except Exception as exc:  # noqa: BLE001 - a failed candidate is a result, not a crash
        kind, text = _describe(exc)
        return TrainingResult.failed(spec.name, source, text, seed,
                                     time.perf_counter() - start, spec.score_name, kind)
    score = float(np.mean(run.scores))
    return TrainingResult(spec.name, source, True, score, spec.scale_score(score), run.scores,
                          run.curves, run.frames, time.perf_counter() - start, seed, None,
                          spec.score_name, run.train_time, run.checkpoints,
                          diverged_episodes=run.diverged, pruned=run.pruned)


def fit_config(cfg: PPOConfig, frames: int) -> PPOConfig:
    """Shrinks the batch (and minibatch) for trainings shorter than one batch."""
    if frames >= cfg.frames_per_batch:
        return cfg
    batch = max(cfg.num_envs, math.ceil(frames / cfg.num_envs) * cfg.num_envs)
    return dataclasses.replace(cfg, frames_per_batch=batch,
                               minibatch_size=min(cfg.minibatch_size, batch))


def _check_reward(reward, spec: TaskSpec) -> None:
    if isinstance(reward, str):
        if reward not in ("native", "sparse"):
            raise ValueError("reward must be 'native', 'sparse' or a RewardProgram, "
                             f"got {reward!r}")
        if reward == "native" and not spec.has_native_reward:
            raise ValueError(f"task {spec.name!r} has no native reward (it is a novel task); "
                             "use 'sparse' or a reward program")
    elif not callable(reward):
        raise TypeError(f"reward must be 'native', 'sparse' or a RewardProgram, "
                        f"got {type(reward).__name__}")


def _describe(exc: Exception) -> tuple[str, str]:
    """``(failure kind, message)`` of an exception raised inside a training."""
    if isinstance(exc, RewardCodeError):
        kind = "memory" if exc.kind == "memory" else "reward_runtime"
        return kind, f"reward code failed during training: {exc}"
    if isinstance(exc, TrainingTimeLimit):
        return "timeout", str(exc)
    if isinstance(exc, MemoryError):
        return "memory", "out of memory during training"
    tail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return "training", f"training crashed: {tail}"


def _components(reward) -> tuple[str, ...]:
    return tuple(getattr(reward, "component_names", ()) or ())


@dataclasses.dataclass
class _Run:
    curves: dict[str, Curve] = dataclasses.field(default_factory=dict)
    frames: int = 0
    train_time: float = 0.0
    scores: list[float] = dataclasses.field(default_factory=list)
    checkpoints: list[tuple[int, float, float]] = dataclasses.field(default_factory=list)
    diverged: int = 0
    pruned: tuple[int, float] | None = None


@dataclasses.dataclass(frozen=True)
class _Plan:
    """When a training evaluates, stops or gives up, besides its frames."""

    eval_every: int | None
    stop_score: float | None
    max_train_seconds: float | None
    limits: TrainingLimits
    checkpoint_frames: tuple[int, ...] = ()
    prune_below: dict[int, float] = dataclasses.field(default_factory=dict)


def training_rollout(spec: TaskSpec, reward, cfg: PPOConfig, seed: int,
                     device: torch.device | str = "cpu",
                     limits: TrainingLimits = DEFAULT_LIMITS) -> Rollout:
    """The collection of one training: ``cfg``'s copies, backend, observation normalizer
    and reward scaler, every copy seeded from ``seed`` (fields ``cfg`` leaves to the task
    filled in)."""
    cfg = cfg.for_task(spec.ppo_defaults)
    normalizer = ObservationNormalizer(spec.observation_dim) if cfg.normalize_observations \
        else None
    scaler = ReturnScaler(cfg.num_envs, cfg.gamma) if cfg.scale_rewards else None
    return Rollout(spec, cfg.num_envs, reward, _components(reward), seed=seed * 7919,
                   device=device, backend=cfg.backend, threads=cfg.physics_threads,
                   normalizer=normalizer, scaler=scaler, limits=limits)


def _run(spec: TaskSpec, reward, frames: int, seed: int, cfg: PPOConfig, device: torch.device,
         plan: _Plan, progress=None) -> _Run:
    limits, max_train_seconds = plan.limits, plan.max_train_seconds
    start, time_limit = time.perf_counter(), limits.time_s(frames)
    reset_torch_state()  # whatever ran before in this process (another candidate's code)
    torch.manual_seed(seed)
    if hasattr(reward, "reseed"):  # the reward's own random ops draw from the training seed
        reward.reseed(seed)
    if hasattr(reward, "call_limit_s"):  # a reward program interrupts a call past its limit
        reward.call_limit_s = limits.call_s
    rollout = training_rollout(spec, reward, cfg, seed, device, limits)
    names, normalizer = rollout.component_names, rollout.normalizer
    actor, critic, updater = build_learner(spec.observation_dim, spec.action_dim, cfg, device,
                                           seed)
    sampler = GaussianSampler(actor)
    steps = cfg.frames_per_batch // cfg.num_envs
    run, next_eval = _Run(), plan.eval_every or math.inf
    checkpoints = set(plan.checkpoint_frames)
    eval_seed = seed + EVAL_SEED_OFFSET
    batches = math.ceil(frames / cfg.frames_per_batch)
    try:
        for k in range(batches):
            tick = time.perf_counter()
            done = max(k / batches, run.train_time / max_train_seconds if max_train_seconds
                       else 0.0)
            updater.set_progress(done)
            data, episodes = rollout.collect(sampler, steps)
            run.frames += data.numel()
            run.diverged += episodes.diverged
            _record(run.curves, data, episodes, run.frames, names)
            updater.update(data)
            run.train_time += time.perf_counter() - tick
            if not isinstance(reward, str):
                limits.check_reward_time(rollout.reward_seconds, run.train_time, run.frames)
            if time.perf_counter() - start > time_limit:
                raise TrainingTimeLimit(f"timed out: {run.frames:,} of {frames:,} frames after "
                                        f"{time.perf_counter() - start:.0f} s (the limit for "
                                        f"{frames:,} frames is {time_limit:g} s)")
            if progress is not None:
                progress(run.frames, float(np.mean(episodes.score)) if episodes.score else None)
            if max_train_seconds is not None and run.train_time >= max_train_seconds:
                break
            if run.frames >= next_eval or run.frames in checkpoints:
                scores = evaluate(spec, actor, cfg, eval_seed, device, normalizer)
                score = float(np.mean(scores))
                run.checkpoints.append((run.frames, run.train_time, score))
                if run.frames in checkpoints:
                    run.curves.setdefault(CHECKPOINT_CURVE, []).append((run.frames, score))
                    threshold = plan.prune_below.get(run.frames)
                    if threshold is not None and score < threshold:
                        run.pruned, run.scores = (run.frames, threshold), scores
                        break
                if run.frames >= next_eval:
                    next_eval += plan.eval_every
                    if plan.stop_score is not None and score >= plan.stop_score:
                        break
    except RewardCodeError as exc:
        if exc.kind == "timeout":
            raise
        raise RewardCodeError(exc.kind, f"{exc.detail} (in training, after "
                              f"{rollout.frames_done:,} frames)", exc.lineno, exc.line) from None
    finally:
        rollout.close()
    if run.pruned is None:
        run.scores = evaluate(spec, actor, cfg, eval_seed, device, normalizer)
    return run


def _record(curves: dict[str, Curve], data: TensorDictBase, episodes: Episodes, frames: int,
            components: tuple[str, ...]) -> None:
    nxt = data["next"]
    curves.setdefault("reward", []).append((frames, float(nxt["reward"].mean())))
    comps = nxt["components"]
    for i, name in enumerate(components):
        curves.setdefault(f"component/{name}", []).append((frames, float(comps[..., i].mean())))
    if episodes.score:
        curves.setdefault("score", []).append((frames, float(np.mean(episodes.score))))
        curves.setdefault("episode_length", []).append((frames, float(np.mean(episodes.length))))


def evaluate(spec: TaskSpec, actor, cfg: PPOConfig, seed: int,
             device: torch.device | str = "cpu",
             normalizer: ObservationNormalizer | None = None) -> list[float]:
    """Task score of ``cfg.eval_episodes`` deterministic episodes, run as one batch.

    The deterministic action of the Gaussian policy is its mean, so the actor's location
    module (``actor[0]``, which outputs ``loc``) is run without building the distribution.
    """
    frozen = None if normalizer is None else normalizer.frozen_copy()
    rollout = Rollout(spec, cfg.eval_episodes, None, seed=seed, device=device,
                      backend=cfg.backend, threads=cfg.physics_threads, normalizer=frozen)
    try:
        return rollout.first_episode_scores(actor[0], action_key="loc")
    finally:
        rollout.close()


def random_policy_scores(spec: TaskSpec, seeds: list[int], cfg: PPOConfig | None = None
                         ) -> list[float]:
    """Per seed, the mean score of uniformly random actions over the evaluation episodes a
    policy trained with that seed is scored on (the same initial states)."""
    cfg = cfg or PPOConfig()
    out = []
    for seed in seeds:
        gen = torch.Generator().manual_seed(seed)

        def act(td: TensorDictBase, gen: torch.Generator = gen) -> TensorDictBase:
            shape = (td.batch_size[0], spec.action_dim)
            return td.set("action", torch.rand(shape, generator=gen) * 2 - 1)

        rollout = Rollout(spec, cfg.eval_episodes, None, seed=seed + EVAL_SEED_OFFSET,
                          backend=cfg.backend, threads=cfg.physics_threads)
        try:
            out.append(float(np.mean(rollout.first_episode_scores(act))))
        finally:
            rollout.close()
    return out

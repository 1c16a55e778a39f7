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
from rf_gym.reward.text_limits import MAX_DETAIL_CHARS, clip
from rf_gym.training.evaluation import evaluate_members
from rf_gym.training.limits import DEFAULT_LIMITS, TrainingLimits, TrainingTimeLimit
from rf_gym.training.normalize import ObservationNormalizer, ReturnScaler
from rf_gym.training.plan import TrainingPlan
from rf_gym.training.policy_io import Policy
from rf_gym.training.ppo import PPOConfig, build_learner
from rf_gym.training.pruning import CHECKPOINT_CURVE
from rf_gym.training.result import (
    Curve,
    TrainingResult,
    combine_seeds,
    curve_mean,
    finite_statistic,
)
from rf_gym.training.rollout import Episodes, Rollout
from rf_gym.training.sampler import GaussianSampler


def train(task: str | TaskSpec, reward="native", plan: TrainingPlan | None = None, *,
          progress: Callable[[int, float | None], None] | None = None) -> TrainingResult:
    """Trains a PPO policy on ``task`` with ``reward`` as ``plan`` says and measures the
    task's own score.

    Args:
        task: A task name or spec.
        reward: ``"native"``, ``"sparse"`` or a :class:`~rf_gym.reward.RewardProgram`.
        plan: Frames, seeds, PPO settings, evaluations, limits and pruning
            (:class:`~rf_gym.training.plan.TrainingPlan`, resolved here for ``task``;
            default: the task's frames, seed 0).
        progress: Called after each batch with the frames so far and the mean task score
            of the episodes the batch finished (None if none did), for live views.

    Returns:
        A :class:`TrainingResult` (with several seeds, their mean score, its standard error
        and each seed's result). A crash inside training (for example the reward code
        raising on a state the smoke test never saw) gives ``ok=False`` with the error; with
        several seeds it stops every seed, and the error names the seed it came from.
    """
    spec = make_task(task)
    plan = (plan or TrainingPlan()).for_task(spec)
    _check_reward(reward, spec)
    if plan.num_threads is not None:
        torch.set_num_threads(plan.num_threads)
    start = time.perf_counter()
    source = reward if isinstance(reward, str) else "program"
    try:
        members, job = _run(spec, reward, plan, progress)
    except Exception as exc:  # noqa: BLE001 - a failed candidate is a result, not a crash
        kind, text = _describe(exc)
        return TrainingResult.failed(spec.name, source, text, plan.seeds[0],
                                     time.perf_counter() - start, spec.score_name, kind,
                                     list(plan.seeds))
    wall, k = time.perf_counter() - start, len(members)
    results = []
    for member in members:
        run = member.run
        score = float(np.mean(run.scores))
        results.append(TrainingResult(
            spec.name, source, True, score, spec.scale_score(score), run.scores, run.curves,
            run.frames, wall / k, member.seed, None, spec.score_name, job.train_time / k,
            run.checkpoints, diverged_episodes=run.diverged, pruned=run.pruned,
            policy=run.policy))
    return combine_seeds(results, spec.scale_score, wall, job.train_time)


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
    scores: list[float] = dataclasses.field(default_factory=list)
    checkpoints: list[tuple[int, float, float]] = dataclasses.field(default_factory=list)
    diverged: int = 0
    pruned: tuple[int, float] | None = None
    policy: dict | None = None


@dataclasses.dataclass
class _SeedTraining:
    """One seed of a training: its networks, updater, noise stream and record."""

    seed: int
    actor: object
    critic: object
    updater: object
    noise: torch.Generator
    reward: object
    run: _Run = dataclasses.field(default_factory=_Run)


@dataclasses.dataclass
class _Job:
    train_time: float = 0.0


def training_rollout(spec: TaskSpec, reward, cfg: PPOConfig, seed: int | Sequence[int],
                     device: torch.device | str = "cpu",
                     limits: TrainingLimits = DEFAULT_LIMITS) -> Rollout:
    """The collection of one training: ``cfg``'s copies, backend, observation normalizer
    and reward scaler, every copy seeded from ``seed`` (fields ``cfg`` leaves to the task
    filled in); with several seeds, one block of copies each (``reward`` then one reward per
    seed, or a shared ``"native"`` / ``"sparse"``)."""
    cfg = cfg.for_task(spec.ppo_defaults)
    seeds = [seed] if isinstance(seed, (int, np.integer)) else list(seed)
    rewards = reward if isinstance(reward, (str, list, tuple)) else [reward]
    first = rewards if isinstance(rewards, str) else rewards[0]
    return Rollout(spec, cfg.num_envs, rewards, _components(first),
                   seed=[s * 7919 for s in seeds], device=device, backend=cfg.backend,
                   threads=cfg.physics_threads,
                   normalizer=[ObservationNormalizer(spec.observation_dim)
                               if cfg.normalize_observations else None for _ in seeds],
                   scaler=[ReturnScaler(cfg.num_envs, cfg.gamma) if cfg.scale_rewards
                           else None for _ in seeds], limits=limits)


def _member_rewards(reward, k: int) -> list:
    """One reward per seed: a program gets a fresh instance per seed (its module state and
    random stream its own), a built-in reward is shared."""
    if isinstance(reward, str):
        return [reward] * k
    if k == 1:
        return [reward]
    if not hasattr(reward, "fresh"):
        raise TypeError("training several seeds with a reward callable needs its fresh() "
                        "(one instance per seed, as RewardProgram has)")
    return [reward] + [reward.fresh() for _ in range(k - 1)]


def _build_members(spec: TaskSpec, reward, seeds: list[int], cfg: PPOConfig,
                   device: torch.device, limits: TrainingLimits, stop_at: float
                   ) -> list[_SeedTraining]:
    members = []
    for slot, (seed, program) in enumerate(zip(seeds, _member_rewards(reward, len(seeds)),
                                               strict=True)):
        torch.manual_seed(seed)
        if hasattr(program, "reseed"):  # the reward's own random ops draw from its seed
            program.reseed(seed)
        if hasattr(program, "call_limit_s"):  # a program interrupts a call past its limit,
            program.call_limit_s = limits.call_s  # and one that would outlast the training
            program.stop_at = stop_at
        actor, critic, updater = build_learner(spec.observation_dim, spec.action_dim, cfg,
                                               device, seed, slot)
        noise = torch.Generator()  # the stream torch's global generator goes on with
        noise.set_state(torch.get_rng_state())
        members.append(_SeedTraining(seed, actor, critic, updater, noise, program))
    return members


def _run(spec: TaskSpec, reward, plan: TrainingPlan, progress=None
         ) -> tuple[list[_SeedTraining], _Job]:
    frames, seeds, cfg, device = plan.frames, list(plan.seeds), plan.ppo, torch.device(plan.device)
    limits, max_train_seconds, k = plan.limits, plan.max_train_seconds, len(seeds)
    start, time_limit = time.perf_counter(), limits.time_s(frames * k)
    reset_torch_state()  # whatever ran before in this process (another candidate's code)
    members = _build_members(spec, reward, seeds, cfg, device, limits,
                             time.monotonic() + time_limit)
    rewards = members[0].reward if isinstance(reward, str) else [m.reward for m in members]
    rollout = training_rollout(spec, rewards, cfg, seeds if k > 1 else seeds[0], device,
                               limits)
    names = rollout.component_names
    sampler = GaussianSampler([m.actor for m in members], generators=[m.noise for m in members])
    steps = cfg.frames_per_batch // cfg.num_envs
    job, next_eval = _Job(), plan.eval_every or math.inf
    checkpoints = set(plan.checkpoint_frames)
    batches, done_frames, prune_below = plan.batches, 0, dict(plan.prune_below)
    try:
        for b in range(batches):
            tick = time.perf_counter()
            done = max(b / batches, job.train_time / max_train_seconds if max_train_seconds
                       else 0.0)
            data, episodes = rollout.collect_blocks(sampler, steps)
            done_frames += data[0].numel()
            for member, block, finished in zip(members, data, episodes, strict=True):
                run = member.run
                run.frames = done_frames
                run.diverged += finished.diverged
                _record(run.curves, block, finished, run.frames, names)
                member.updater.set_progress(done)
                member.updater.update(block)
            job.train_time += time.perf_counter() - tick
            if not isinstance(reward, str):
                limits.check_reward_time(rollout.reward_seconds, job.train_time,
                                         done_frames * k)
            if time.perf_counter() - start > time_limit:
                raise TrainingTimeLimit(f"timed out: {done_frames:,} of {frames:,} frames "
                                        f"{_of_seeds(k)}after {time.perf_counter() - start:.0f}"
                                        f" s (the limit for {frames * k:,} frames is "
                                        f"{time_limit:g} s)")
            if progress is not None:
                scores = [s for e in episodes for s in e.score]
                progress(done_frames, float(np.mean(scores)) if scores else None)
            if max_train_seconds is not None and job.train_time >= max_train_seconds:
                break
            if done_frames >= next_eval or done_frames in checkpoints:
                per_seed = evaluate_members(spec, members, rollout.normalizers, cfg, device)
                score = float(np.mean([np.mean(s) for s in per_seed]))
                for member, scores in zip(members, per_seed, strict=True):
                    run = member.run
                    run.checkpoints.append((done_frames, job.train_time,
                                            float(np.mean(scores))))
                    if done_frames in checkpoints:
                        run.curves.setdefault(CHECKPOINT_CURVE, []).append(
                            (done_frames, float(np.mean(scores))))
                threshold = prune_below.get(done_frames)
                if done_frames in checkpoints and threshold is not None and score < threshold:
                    for member, scores in zip(members, per_seed, strict=True):
                        member.run.pruned, member.run.scores = (done_frames, threshold), scores
                    break
                if done_frames >= next_eval:
                    next_eval += plan.eval_every
                    if plan.stop_score is not None and score >= plan.stop_score:
                        break
    except RewardCodeError as exc:
        if exc.kind == "timeout":
            raise
        where = f"seed {seeds[exc.block]}, " if k > 1 and getattr(exc, "block", None) \
            is not None else ""
        suffix = f" (in training, {where}after {rollout.frames_done // k:,} frames)"
        detail = clip(exc.detail, MAX_DETAIL_CHARS - len(suffix))  # the suffix is kept whole
        raise RewardCodeError(exc.kind, detail + suffix, exc.lineno, exc.line) from None
    finally:
        rollout.close()
        for member in members[1:]:
            if hasattr(member.reward, "close"):
                member.reward.close()
    if members[0].run.pruned is None:
        for member, scores in zip(members, evaluate_members(spec, members, rollout.normalizers,
                                                            cfg, device), strict=True):
            member.run.scores = scores
    for member, normalizer in zip(members, rollout.normalizers, strict=True):
        finite_statistic("the final evaluation's mean task score", np.mean(member.run.scores))
        member.run.policy = Policy.from_training(member.actor, normalizer, cfg).to_dict()
    return members, job


def _of_seeds(k: int) -> str:
    return f"(each of {k} seeds) " if k > 1 else ""


def _record(curves: dict[str, Curve], data: TensorDictBase, episodes: Episodes, frames: int,
            components: tuple[str, ...]) -> None:
    """One batch's point on each training curve (means summed in float64: :func:`curve_mean`)."""
    nxt = data["next"]
    batch = {"reward": nxt["reward"]}
    batch |= {f"component/{name}": nxt["components"][..., i] for i, name in enumerate(components)}
    if episodes.score:
        batch |= {"score": episodes.score, "episode_length": episodes.length}
    for name, values in batch.items():
        curves.setdefault(name, []).append((frames, curve_mean(name, values)))

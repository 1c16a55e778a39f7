"""Collecting experience: the policy, the batched simulator and the reward in one tight loop.

:class:`Rollout` steps B copies of a task behind a :class:`~envs.simulator.BatchedSimulator`,
runs TorchRL's policy module on the batched observation, computes the candidate reward on the
batch in torch, and writes each step into tensors preallocated for the whole batch of
experience; the result is the ``[B, T]`` TensorDict that TorchRL's GAE and ``ClipPPOLoss``
read. Measured against TorchRL's ``Collector`` over the same simulator in
``benchmarks/inner_loop.py`` (``collector_vs_loop``): the collector's per-step TensorDict
machinery costs more than the physics of B copies.

Episodes run on across batches; every finished episode's task score, length, designed return
and component returns are logged.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from threadpoolctl import ThreadpoolController
from torchrl.envs.utils import ExplorationType, set_exploration_type

from envs import TaskSpec, make_simulator
from rf_gym.reward import RewardCodeError
from rf_gym.training.limits import DEFAULT_LIMITS, TrainingLimits
from rf_gym.training.normalize import ObservationNormalizer, ReturnScaler

Sampler = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
RewardFn = Callable[[dict[str, torch.Tensor], torch.Tensor], tuple[torch.Tensor, dict]]
REWARD_SOURCES = ("native", "sparse")


@functools.cache
def _blas():
    """numpy's BLAS libraries, found once per process. A collection holds them to one thread:
    the sampler's matrices are too small to gain from more, and OpenBLAS's idle threads spin
    on the cores a batched simulator's own threads step on."""
    return ThreadpoolController().select(user_api="blas")


@dataclasses.dataclass
class Episodes:
    """Episodes finished during one collection: one entry per episode, in finishing order."""

    score: list[float] = dataclasses.field(default_factory=list)
    length: list[float] = dataclasses.field(default_factory=list)
    designed_return: list[float] = dataclasses.field(default_factory=list)
    diverged: int = 0


class Rollout:
    """B copies of a task per seed, a reward, and episode bookkeeping; :meth:`collect` fills
    a batch.

    With k seeds (a k-seed training) the simulator steps k blocks of B copies together, one
    physics call for all of them, and everything else stays the block's own: its reset seeds,
    its reward (a program instance per block, so a reward's state or random draws never cross
    seeds), its observation normalizer and its reward scaler. Block ``i`` of a k-seed
    rollout collects exactly what a one-seed rollout with seed ``seeds[i]`` collects.

    Args:
        spec: The task.
        num_envs: Copies B (per seed).
        reward: ``"native"``, ``"sparse"``, a callable ``(state, action) -> (reward,
            components)`` such as a :class:`~rf_gym.reward.RewardProgram`, or one such callable
            per seed; None: no reward (evaluation).
        component_names: The reward components to log, in order.
        seed: Starts the stream every reset of every copy draws its seed from; a sequence:
            one stream per block.
        device: Where the policy lives (the simulator stays on the CPU).
        backend: Simulator backend (see :func:`envs.make_simulator`).
        threads: Threads of a batched simulator.
        normalizer: Normalizes observations as they arrive (None: raw observations); a
            sequence: one per block.
        scaler: Scales the rewards PPO learns from (None: unscaled); a sequence: one per
            block.
        limits: Bounds one call of a reward program (``call_s``); the time all calls took
            is kept in :attr:`reward_seconds` for the trainer's reward-time budget.
    """

    def __init__(self, spec: TaskSpec, num_envs: int, reward: str | RewardFn | None = "native",
                 component_names: tuple[str, ...] = (), seed: int | Sequence[int] = 0,
                 device: torch.device | str = "cpu", backend: str = "auto",
                 threads: int = 1,
                 normalizer: ObservationNormalizer | Sequence | None = None,
                 scaler: ReturnScaler | Sequence | None = None,
                 limits: TrainingLimits = DEFAULT_LIMITS) -> None:
        if isinstance(reward, str) and reward not in REWARD_SOURCES:
            raise ValueError(f"reward must be one of {REWARD_SOURCES} or a program, "
                             f"got {reward!r}")
        seeds = [seed] if isinstance(seed, (int, np.integer)) else [int(s) for s in seed]
        if not seeds:
            raise ValueError("a rollout needs at least one seed")
        self.k, self.num_envs = len(seeds), num_envs
        self.spec, self.reward = spec, reward
        self.rewards = _per_block(reward, self.k, "reward") \
            if reward is not None and not isinstance(reward, str) else [reward] * self.k
        self.component_names = tuple(component_names)
        self.device = torch.device(device)
        n = self.k * num_envs
        self.sim = make_simulator(spec, n, backend=backend, threads=threads)
        self._seeds = [np.random.SeedSequence(s) for s in seeds]
        self._sums = np.zeros((n, 3 + len(self.component_names)))
        self.normalizers = _per_block(normalizer, self.k, "normalizer")
        self.scalers = _per_block(scaler, self.k, "scaler")
        self.normalizer, self.scaler = self.normalizers[0], self.scalers[0]
        self.limits = limits
        self.reward_seconds, self.frames_done = 0.0, 0
        self.obs = np.empty((n, spec.observation_dim), np.float32)
        for i in range(self.k):
            rows = np.arange(i * num_envs, (i + 1) * num_envs)
            self.obs[rows] = self._observe(i, self.sim.reset(rows, self._next_seeds(i, num_envs)))

    def _block(self, i: int) -> slice:
        return slice(i * self.num_envs, (i + 1) * self.num_envs)

    def _observe(self, block: int, raw: np.ndarray) -> np.ndarray:
        """What the policy sees of newly arrived observations of one block (normalized once,
        now)."""
        normalizer = self.normalizers[block]
        if normalizer is None:
            return raw.astype(np.float32)
        return normalizer(raw)

    def _next_seeds(self, block: int, n: int) -> list[int]:
        return [int(s.generate_state(1)[0]) for s in self._seeds[block].spawn(n)]

    def close(self) -> None:
        self.sim.close()

    # -------------------------------------------------------------- collection
    def collect(self, policy: TensorDictModuleBase | Sampler, steps: int
                ) -> tuple[TensorDict, Episodes]:
        """``steps`` steps of every copy with ``policy`` (sampling): a ``[B, steps]`` batch
        with the keys GAE and ``ClipPPOLoss`` read, and the episodes that finished (one
        seed; :meth:`collect_blocks` gives each seed's).

        ``policy`` is a TorchRL policy module (writing ``action`` and ``action_log_prob``)
        or a sampler ``obs -> (action, log_prob)`` such as
        :class:`~rf_gym.training.sampler.GaussianSampler`."""
        if self.k != 1:
            raise ValueError(f"this rollout has {self.k} seeds; use collect_blocks")
        data, episodes = self.collect_blocks(policy, steps)
        return data[0], episodes[0]

    def collect_blocks(self, policy: TensorDictModuleBase | Sampler, steps: int
                       ) -> tuple[list[TensorDict], list[Episodes]]:
        """:meth:`collect` for every seed at once: per seed, its ``[B, steps]`` batch (a
        view of one buffer) and its finished episodes."""
        sample = _as_sampler(policy)
        n, dev = self.k * self.num_envs, self.device
        buf = _Buffer(n, steps, self.spec, len(self.component_names), dev)
        episodes = [Episodes() for _ in range(self.k)]
        diverged = np.zeros(n, np.int64)
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM), \
                _blas().limit(limits=1):
            for t in range(steps):
                obs = torch.from_numpy(self.obs).to(dev)
                action, log_prob = sample(obs)
                clamped = action.clamp(-1.0, 1.0).cpu()
                out = self.sim.step(clamped.numpy())
                self.frames_done += n
                diverged += out.diverged
                reward, comps = self._reward(out, clamped)
                next_obs = np.empty_like(self.obs)
                learned = np.empty(n, np.float32)
                for i in range(self.k):
                    rows = self._block(i)
                    next_obs[rows] = self._observe(i, out.observation[rows])
                    scaler = self.scalers[i]
                    learned[rows] = reward[rows].numpy() if scaler is None else \
                        scaler(reward[rows].numpy().astype(np.float64), out.done[rows])
                buf.write(t, obs, action, log_prob, out, next_obs, learned, comps)
                self._log(out, next_obs, reward, comps, episodes)
        for i, block in enumerate(episodes):
            block.diverged = int(diverged[self._block(i)].sum())
        data = buf.tensordict()  # each seed's batch a fresh copy (see sampler.blocks)
        return [data[self._block(i)].clone() for i in range(self.k)], episodes

    def _reward(self, out, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.reward in (None, "native"):
            return torch.from_numpy(out.native_reward.astype(np.float32)), _NONE
        if self.reward == "sparse":
            return torch.from_numpy(out.sparse_reward.astype(np.float32)), _NONE
        rewards, columns = [], []
        for i, program in enumerate(self.rewards):
            rows = self._block(i)
            state = {name: torch.from_numpy(value[rows].astype(np.float32))
                     for name, value in out.state.items()}
            tick = time.perf_counter()
            try:
                reward, comps = program(state, action[rows])
            except RewardCodeError as exc:
                exc.block = i  # which seed's data it failed on
                raise
            seconds = time.perf_counter() - tick
            self.reward_seconds += seconds
            self.limits.check_call_time(seconds, self.num_envs)
            rewards.append(reward.reshape(-1).float())
            if self.component_names:
                columns.append(torch.stack([comps[name] for name in self.component_names],
                                           dim=-1).float())
        reward = rewards[0] if self.k == 1 else torch.cat(rewards)
        if not self.component_names:
            return reward, _NONE
        return reward, columns[0] if self.k == 1 else torch.cat(columns)

    def _log(self, out, next_obs: np.ndarray, reward: torch.Tensor, comps: torch.Tensor,
             episodes: list[Episodes]) -> None:
        sums = self._sums
        if self.spec.score_reduction == "sum":
            sums[:, 0] += out.fitness
        else:
            sums[:, 0] = np.maximum(sums[:, 0], out.fitness)
        sums[:, 1] += 1.0
        sums[:, 2] += reward.double().numpy()
        if comps.shape[-1]:
            sums[:, 3:] += comps.double().numpy()
        done = np.flatnonzero(out.done)
        self.obs = next_obs
        if len(done):
            self.obs = next_obs.copy()
            for i in np.unique(done // self.num_envs):
                rows = done[done // self.num_envs == i]
                block = episodes[i]
                block.score += sums[rows, 0].tolist()
                block.length += sums[rows, 1].tolist()
                block.designed_return += sums[rows, 2].tolist()
                sums[rows] = 0.0
                self.obs[rows] = self._observe(
                    i, self.sim.reset(rows, self._next_seeds(i, len(rows))))

    # -------------------------------------------------------------- evaluation
    def first_episode_scores(self, policy: Callable[[TensorDictBase], TensorDictBase],
                             action_key: str = "action") -> list[float]:
        """Each copy's score over its first episode from now, acting deterministically
        (``policy`` may be the actor's location module, with ``action_key="loc"``, or a
        function from an observation tensor to actions, with ``action_key=None``)."""
        n, dev = self.k * self.num_envs, self.device
        score = np.zeros(n)
        running = np.ones(n, bool)
        ignored = [Episodes() for _ in range(self.k)]
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(self.spec.episode_length):
                obs = torch.from_numpy(self.obs).to(dev)
                if action_key is None:
                    action = policy(obs)
                else:
                    action = policy(TensorDict({"observation": obs}, batch_size=[n],
                                               device=dev))[action_key]
                out = self.sim.step(action.clamp(-1.0, 1.0).cpu().numpy())
                fitness = np.where(running, out.fitness, 0.0)
                score = score + fitness if self.spec.score_reduction == "sum" else \
                    np.maximum(score, fitness)
                running &= ~out.done
                if not running.any():
                    break
                next_obs = np.empty_like(self.obs)
                for i in range(self.k):
                    next_obs[self._block(i)] = self._observe(i, out.observation[self._block(i)])
                self._log(out, next_obs, torch.zeros(n), _NONE, ignored)
        return score.tolist()


def _per_block(value, k: int, what: str) -> list:
    """One value per block: a sequence of k, or one value for a single block (None is
    shared: nothing to share)."""
    if isinstance(value, (list, tuple)):
        if len(value) != k:
            raise ValueError(f"a rollout of {k} seeds needs {k} of {what}, got {len(value)}")
        return list(value)
    if value is not None and k > 1:
        raise ValueError(f"a rollout of {k} seeds needs one {what} per seed, got one")
    return [value] * k


_NONE = torch.zeros(0)


def _as_sampler(policy: TensorDictModuleBase | Sampler) -> Sampler:
    if not isinstance(policy, TensorDictModuleBase):
        return policy

    def sample(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        td = policy(TensorDict({"observation": obs}, batch_size=obs.shape[:1],
                               device=obs.device))
        return td["action"], td["action_log_prob"]

    return sample


class _Buffer:
    """Preallocated ``[B, T]`` arrays for one batch of experience, filled step by step in
    numpy (cheaper per step than tensor indexing) and handed to torch without a copy."""

    def __init__(self, b: int, t: int, spec: TaskSpec, n_comps: int, dev: torch.device) -> None:
        o, a = spec.observation_dim, spec.action_dim
        self.obs = np.empty((b, t, o), np.float32)
        self.next_obs = np.empty((b, t, o), np.float32)
        self.action = np.empty((b, t, a), np.float32)
        self.log_prob = np.empty((b, t), np.float32)
        self.reward = np.empty((b, t, 1), np.float32)
        self.terminated = np.empty((b, t, 1), bool)
        self.truncated = np.empty((b, t, 1), bool)
        self.comps = np.empty((b, t, n_comps), np.float32)
        self.b, self.t, self.dev = b, t, dev

    def write(self, t: int, obs, action, log_prob, out, next_obs, reward, comps) -> None:
        self.obs[:, t] = obs.numpy(force=True)
        self.action[:, t] = action.numpy(force=True)
        self.log_prob[:, t] = log_prob.reshape(-1).numpy(force=True)
        self.next_obs[:, t] = next_obs
        self.reward[:, t, 0] = reward
        self.terminated[:, t, 0] = out.terminated
        self.truncated[:, t, 0] = out.truncated
        if comps.numel():
            self.comps[:, t] = comps.numpy()

    def tensordict(self) -> TensorDict:
        def tensor(array: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(array).to(self.dev)

        nxt = {"observation": tensor(self.next_obs), "reward": tensor(self.reward),
               "done": tensor(self.terminated | self.truncated),
               "terminated": tensor(self.terminated), "truncated": tensor(self.truncated),
               "components": tensor(self.comps)}
        return TensorDict({"observation": tensor(self.obs), "action": tensor(self.action),
                           "action_log_prob": tensor(self.log_prob), "next": nxt},
                          batch_size=[self.b, self.t], device=self.dev)

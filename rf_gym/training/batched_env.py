"""A TorchRL environment over a :class:`~envs.simulator.BatchedSimulator` of B task copies.

Stepping B simulator copies inside one :class:`~torchrl.envs.EnvBase` spreads TorchRL's
per-step overhead (spec checks, TensorDict construction) over B frames. The env reads the
task's named state variables from the simulator, calls the candidate reward program on the
whole batch in torch, and keeps the native reward and the task's fitness alongside, plus
running per-episode sums so a collected batch carries finished episodes' statistics in its
``done`` rows.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from envs import TaskSpec, make_simulator

RewardFn = Callable[[dict[str, torch.Tensor], torch.Tensor], tuple[torch.Tensor, dict]]
REWARD_SOURCES = ("native", "sparse")


class BatchedTaskEnv(EnvBase):
    """B copies of a task as one TorchRL env with batch size ``[B]``.

    Args:
        task: The task to simulate.
        num_envs: Number of copies B.
        reward: ``"native"``, ``"sparse"`` or a callable ``(state, action) -> (reward,
            components)`` such as a :class:`~rf_gym.reward.RewardProgram`.
        component_names: Names of the reward components to log, in order.
        seed: Starts the seed stream every reset of every copy draws from.
        threads: Threads of a batched simulator.

    ``episode_stats`` columns: task score so far, episode length, designed return, then each
    component's return, in ``component_names`` order.
    """

    def __init__(
        self,
        task: TaskSpec,
        num_envs: int,
        reward: str | RewardFn = "native",
        component_names: tuple[str, ...] = (),
        seed: int = 0,
        threads: int = 1,
    ) -> None:
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        if isinstance(reward, str) and reward not in REWARD_SOURCES:
            raise ValueError(f"reward must be one of {REWARD_SOURCES} or a program, got {reward!r}")
        self.task = task
        self.num_envs = num_envs
        self.reward_source = reward
        self.component_names = tuple(component_names)
        self.simulator = make_simulator(task, num_envs, threads=threads)
        self._seed_sequence = np.random.SeedSequence(seed)
        self._episode = np.zeros((num_envs, 3 + len(self.component_names)), dtype=np.float64)
        self._last_obs = np.zeros((num_envs, task.observation_dim), dtype=np.float32)
        self._make_specs()

    # ----------------------------------------------------------------- specs
    def _make_specs(self) -> None:
        b, task = self.batch_size, self.task
        n_stats = 3 + len(self.component_names)
        self.observation_spec = Composite(
            observation=Unbounded((*b, task.observation_dim), dtype=torch.float32),
            native_reward=Unbounded((*b, 1), dtype=torch.float32),
            fitness=Unbounded((*b, 1), dtype=torch.float32),
            components=Unbounded((*b, len(self.component_names)), dtype=torch.float32),
            episode_stats=Unbounded((*b, n_stats), dtype=torch.float32),
            shape=b,
        )
        self.action_spec = Bounded(-1.0, 1.0, (*b, task.action_dim), dtype=torch.float32)
        self.reward_spec = Unbounded((*b, 1), dtype=torch.float32)
        self.done_spec = Composite(
            done=Categorical(2, (*b, 1), dtype=torch.bool),
            terminated=Categorical(2, (*b, 1), dtype=torch.bool),
            truncated=Categorical(2, (*b, 1), dtype=torch.bool),
            shape=b,
        )

    # --------------------------------------------------------------- helpers
    def _designed_reward(self, state, action, native, sparse):
        if self.reward_source == "native":
            return native, torch.zeros(self.num_envs, 0)
        if self.reward_source == "sparse":
            return sparse, torch.zeros(self.num_envs, 0)
        reward, comps = self.reward_source(state, action)
        if self.component_names:
            columns = [comps[name] for name in self.component_names]
            return reward, torch.stack(columns, dim=-1)
        return reward, torch.zeros(self.num_envs, 0)

    # ----------------------------------------------------------- TorchRL API
    def _reset(self, tensordict: TensorDictBase | None) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        rows = list(range(self.num_envs)) if mask is None else \
            mask.view(-1).nonzero().view(-1).tolist()
        seeds = [int(self._seed_sequence.spawn(1)[0].generate_state(1)[0]) for _ in rows]
        obs = self._last_obs
        if rows:
            obs[rows] = self.simulator.reset(rows, seeds)
        self._episode[rows] = 0.0
        zeros = torch.zeros(*self.batch_size, 1)
        return TensorDict(
            {
                "observation": torch.from_numpy(obs.copy()),
                "native_reward": zeros,
                "fitness": zeros.clone(),
                "components": torch.zeros(*self.batch_size, len(self.component_names)),
                "episode_stats": torch.zeros(*self.batch_size, self._episode.shape[1]),
                "done": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
                "terminated": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
                "truncated": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
            },
            batch_size=self.batch_size,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").clamp(-1.0, 1.0)
        out = self.simulator.step(action.numpy())
        obs = out.observation.astype(np.float32)
        self._last_obs = obs
        state = {name: torch.from_numpy(value.astype(np.float32))
                 for name, value in out.state.items()}
        native = torch.from_numpy(out.native_reward.astype(np.float32))
        sparse = torch.from_numpy(out.sparse_reward.astype(np.float32))
        reward, comps = self._designed_reward(state, action, native, sparse)
        self._accumulate(out.fitness, reward, comps)
        terminated = torch.from_numpy(out.terminated.reshape(-1, 1))
        truncated = torch.from_numpy(out.truncated.reshape(-1, 1))
        return TensorDict(
            {
                "observation": torch.from_numpy(obs),
                "reward": reward.reshape(-1, 1).to(torch.float32),
                "native_reward": native.unsqueeze(-1),
                "fitness": torch.from_numpy(out.fitness.astype(np.float32).reshape(-1, 1)),
                "components": comps.to(torch.float32),
                "episode_stats": torch.from_numpy(self._episode.astype(np.float32)),
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=self.batch_size,
        )

    def _accumulate(self, fitness: np.ndarray, reward: torch.Tensor, comps: torch.Tensor) -> None:
        ep = self._episode
        if self.task.score_reduction == "sum":
            ep[:, 0] += fitness
        else:
            ep[:, 0] = np.maximum(ep[:, 0], fitness)
        ep[:, 1] += 1.0
        ep[:, 2] += reward.detach().reshape(-1).double().numpy()
        if comps.shape[-1]:
            ep[:, 3:] += comps.detach().double().numpy()

    def _set_seed(self, seed: int | None) -> None:
        self._seed_sequence = np.random.SeedSequence(seed)

    def close(self, *, raise_if_closed: bool = True) -> None:
        if hasattr(self, "simulator"):
            self.simulator.close()
        super().close(raise_if_closed=raise_if_closed)

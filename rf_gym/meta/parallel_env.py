"""``parallel_env``: the meta-environment as a PettingZoo ``ParallelEnv`` of expansion slots.

All slots act at once; their trainings run concurrently through the executor (RF-Agent's
parallel expansion). The Gymnasium env is the one-slot case over the same
:class:`~rf_gym.meta.core.SearchCore`.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from rf_gym.meta.config import EpisodeConfig, RuntimeConfig, SearchConfig
from rf_gym.meta.core import SearchCore
from rf_gym.meta.factories import default_workers
from rf_gym.meta.options import check_option, positive_int
from rf_gym.meta.spaces import action_space, observation_space
from rf_gym.search.tree import SearchTree

SLOTS_RULE = ("slots", positive_int, "an integer >= 1")
"""The slots' check, for the env and for the lab's options that build one."""


class RewardDesignParallelEnv(ParallelEnv):
    """Reward design with ``slots`` concurrent expansions per step.

    Agents are ``slot_0 … slot_{k-1}``; each acts with the Gymnasium env's action space and
    sees the same tree observation. Legal actions are designed in slot order (so the tree is
    the same whatever the number of workers) and trained together. A slot's reward is the
    improvement of the best scaled score its node brings, counted in slot order, so the
    rewards of a step add up to the step's improvement. Legal actions beyond the budget left
    are illegal for this step. All slots terminate when the budget is spent and truncate
    after ``max_steps`` steps; a reset onto a tree whose budget is spent (a finished run
    resumed) has no agents.

    Args:
        config, runtime, episode: The option parts, as for
            :class:`~rf_gym.meta.meta_env.RewardDesignEnv`.
        slots: Expansion slots acting at once; ``workers`` defaults to ``slots`` capped at
            the number of cores.
        render_mode: ``"ansi"`` or None.
        **options: Any field of the option parts, as for
            :class:`~rf_gym.meta.meta_env.RewardDesignEnv`.

    Example:
        >>> env = rf_gym.parallel_env(task="cartpole-swingup", slots=8, budget=16)
    """

    metadata = {"name": "rf_gym_reward_design_v0", "render_modes": ["ansi"]}

    def __init__(self, config: SearchConfig | None = None, *,
                 runtime: RuntimeConfig | None = None, episode: EpisodeConfig | None = None,
                 slots: int = 8, render_mode: str | None = None, **options: Any) -> None:
        check_option(SLOTS_RULE, slots)
        self.core = SearchCore.build(config, runtime=runtime, episode=episode,
                                     default_workers=default_workers(slots), **options)
        self.possible_agents = [f"slot_{i}" for i in range(slots)]
        self.agents: list[str] = []
        self.render_mode = render_mode

    @property
    def tree(self) -> SearchTree:
        """The :class:`~rf_gym.search.tree.SearchTree` of this episode."""
        return self.core.tree

    @functools.cache  # noqa: B019 - PettingZoo's documented pattern
    def observation_space(self, agent: str):
        return observation_space(self.core.capacity, self.core.budget)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str):
        return action_space(self.core.capacity)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        run_seed = int(np.random.default_rng(seed).integers(2**31)) if seed is None else seed
        resume = self.core.episode.resume or bool((options or {}).get("resume"))
        self.core.reset(int(run_seed), resume=resume)
        self.agents = list(self.possible_agents) if self.core.budget_left > 0 else []
        obs = self.core.observation()
        return ({a: obs for a in self.agents},
                {a: self.core.info() for a in self.agents})

    def step(self, actions: dict[str, Any]):
        outcome = self.core.step({a: actions[a] for a in self.agents if a in actions})
        infos = {a: self.core.info() for a in self.agents}
        for agent, reason in outcome.illegal.items():
            infos[agent]["illegal_action"] = reason
        for agent, node in outcome.nodes.items():
            infos[agent]["node"] = node.record()
        rewards = {a: outcome.rewards.get(a, 0.0) for a in self.agents}
        obs, agents = self.core.observation(), list(self.agents)
        if outcome.terminated or outcome.truncated:
            self.agents = []
        return ({a: obs for a in agents}, rewards, {a: outcome.terminated for a in agents},
                {a: outcome.truncated for a in agents}, infos)

    def render(self) -> str | None:
        return self.core.render() if self.render_mode == "ansi" else None

    def close(self) -> None:
        self.core.close()


def parallel_env(config: SearchConfig | None = None, **options: Any) -> RewardDesignParallelEnv:
    """The PettingZoo front end: ``rf_gym.parallel_env(task=..., slots=8, budget=...)``."""
    return RewardDesignParallelEnv(config, **options)

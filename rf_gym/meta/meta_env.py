"""``RewardDesignEnv``: reward-function design as a Gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rf_gym.meta.config import EpisodeConfig, RuntimeConfig, SearchConfig
from rf_gym.meta.core import SearchCore
from rf_gym.meta.spaces import action_space, observation_space
from rf_gym.search.tree import SearchTree

ENV_ID = "rf_gym/RewardDesign-v0"
"""The Gymnasium id ``import rf_gym`` registers this environment under."""
AGENT = "agent"
"""The one slot's name in the core's step."""


class RewardDesignEnv(gym.Env):
    """Reward-function design for one inner task, one candidate per step.

    The state is the search tree of reward candidates. An action picks an operator and the
    node(s) it acts on; the transition asks the designer for a new design thought and reward
    code, trains a PPO policy with it on the inner task and adds the scored node.

    ## Action Space
    ``Dict(operator=Discrete(5), node=Discrete(N), partners=MultiBinary(N))`` with
    ``N = budget + 1`` (node 0 is the root). Operators, in order: ``init`` (root only),
    ``mutation``, ``crossover``, ``path_reasoning``, ``different_thought``. ``partners`` marks
    crossover's other parents or different-thought's nodes to move away from (at most 3);
    all zeros lets the env choose them (1–3 elites by rank weight, or 1–3 other subtrees).

    ## Observation Space
    A ``Dict`` of fixed-size arrays over the N node slots: ``score`` (scaled task score in
    [0, 1]), ``parent`` (-1 for none), ``depth``, ``visits`` (subtree size), ``operator``
    (-1 for the root and empty slots), ``status`` (0 empty, 1 ok, 2 failed), ``self_verify``,
    ``budget_left`` and ``action_mask`` (int8 ``[5, N]``, the legal (operator, node) pairs).

    ## Rewards
    The improvement of the best scaled task score: new best − previous best (so an episode's
    return is its final best scaled score). Illegal actions get 0.

    ## Episode End
    Terminated when the budget of candidates is spent; truncated after ``max_steps`` steps
    (default 4 × budget), so an agent that keeps acting illegally still ends. An illegal
    action trains nothing and ``info["illegal_action"]`` says why (``strict=True`` raises
    ``ValueError`` instead).

    ## Version History
    * v0: Initial version.

    Args:
        config: What the search is, a :class:`~rf_gym.meta.config.SearchConfig` (default:
            its defaults; profile ``paper`` runs ``controlled`` here, as no searcher is
            named to resolve it).
        runtime: Where it runs, a :class:`~rf_gym.meta.config.RuntimeConfig` (executor,
            workers, cache, run folder).
        episode: The step limit, illegal actions and resuming, an
            :class:`~rf_gym.meta.config.EpisodeConfig`.
        render_mode: ``"ansi"`` (the tree as text), ``"rgb_array"`` (the tree drawn: nodes
            coloured by score on the run's own range, an ``[400, 640, 3]`` uint8 image) or
            None.
        **options: Any field of the three, overriding the part that declares it
            (``task``, ``designer`` and ``executor`` may also be a TaskSpec, a Designer and
            an Executor). An unknown option raises :class:`~rf_gym.meta.config.ConfigError`.

    Example:
        >>> env = gym.make("rf_gym/RewardDesign-v0", task="cartpole-swingup", budget=16)
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 1}

    def __init__(self, config: SearchConfig | None = None, *,
                 runtime: RuntimeConfig | None = None, episode: EpisodeConfig | None = None,
                 render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.core = SearchCore.build(config, runtime=runtime, episode=episode, **options)
        self.render_mode = render_mode
        self.observation_space = observation_space(self.core.capacity, self.core.budget)
        self.action_space = action_space(self.core.capacity)

    @property
    def tree(self) -> SearchTree:
        """The :class:`~rf_gym.search.tree.SearchTree` of this episode."""
        return self.core.tree

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        run_seed = int(self.np_random.integers(2**31)) if seed is None else int(seed)
        resume = self.core.episode.resume or bool((options or {}).get("resume"))
        self.core.reset(run_seed, resume=resume)
        return self.core.observation(), self.core.info()

    def step(self, action: dict[str, Any]):
        outcome = self.core.step({AGENT: action}, name_slots=False)
        info = self.core.info()
        if AGENT in outcome.illegal:
            info["illegal_action"] = outcome.illegal[AGENT]
        else:
            info["node"] = outcome.nodes[AGENT].record()
        return (self.core.observation(), outcome.rewards.get(AGENT, 0.0), outcome.terminated,
                outcome.truncated, info)

    def render(self) -> str | np.ndarray | None:
        if self.render_mode == "rgb_array":
            from rf_gym.meta.tree_image import draw_tree

            return draw_tree(self.tree)
        return self.core.render() if self.render_mode == "ansi" else None

    def close(self) -> None:
        self.core.close()
        super().close()

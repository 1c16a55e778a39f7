"""``RandomAgent``: uniform over the legal (operator, node) pairs."""

from __future__ import annotations

import numpy as np

from agents.base import Action, Agent, make_action


class RandomAgent(Agent):
    """Picks a legal (operator, node) pair uniformly; the env chooses partners.

    The simplest baseline for comparisons: any searcher should beat it at equal budget.
    """

    name = "random"


    def plan(self, obs, info, slots: int) -> list[Action]:
        mask = obs["action_mask"]
        legal = np.argwhere(mask > 0)
        if len(legal) == 0:
            raise ValueError("no legal action: the budget is spent")
        rng = self.rng(info["tree"])
        picks = rng.integers(len(legal), size=max(1, min(slots, int(obs["budget_left"][0]))))
        capacity = mask.shape[1]
        return [make_action(int(legal[i][0]), int(legal[i][1]), capacity) for i in picks]

"""``RandomAgent``: uniform over the legal (operator, node) pairs."""

from __future__ import annotations

import numpy as np

from agents.base import Action, Agent, make_action


class RandomAgent(Agent):
    """Picks a legal (operator, node) pair uniformly; the env chooses partners, mutations
    are open and the designer sees the whole tree.

    The simplest baseline for comparisons: any searcher should beat it at equal budget. It
    follows no paper (under ``--profile paper`` it runs the ``controlled`` profile). Its
    draws are seeded by the tree's size, so through ``parallel_env`` (several actions drawn
    from one tree) it takes other decisions than through the Gymnasium env (one action per
    tree): the only built-in whose decisions depend on the front end, by design, since a
    uniform draw has no notion of an expansion to share.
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

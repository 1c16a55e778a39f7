"""Agents that the command-line tests name by import path (``cli_agents:AlwaysIllegal``):
real agents, defined outside the package, as a user's own would be."""

from __future__ import annotations

import agents
from rf_gym.search.tree import ROOT


class AlwaysIllegal(agents.Agent):
    """Mutates the root, which no operator but init may act on: every action is illegal."""

    name = "always-illegal"

    def plan(self, obs, info, slots):
        return [agents.make_action("mutation", ROOT, info["tree"].capacity)] * slots


class InitThenIllegal(agents.Agent):
    """One init on the root per step, and in the other slots a crossover on the root."""

    def plan(self, obs, info, slots):
        capacity = info["tree"].capacity
        return [agents.make_action("init", ROOT, capacity),
                *[agents.make_action("crossover", ROOT, capacity)] * (slots - 1)]


class AlwaysBest(agents.Agent):
    """Mutates the best node, after one init (a hill climber)."""

    name = "always-best"

    def plan(self, obs, info, slots):
        tree = info["tree"]
        best = tree.best()
        if best is None:
            return [agents.make_action("init", ROOT, tree.capacity)]
        return [agents.make_action("mutation", best.id, tree.capacity)]

"""Outer searchers as interchangeable agents on the reward-design environment."""

from __future__ import annotations

from agents.base import Action, Agent, make_action
from agents.calibration import BestFirstAgent, InitOnlyAgent, WorstFirstAgent
from agents.evolutionary import EvolutionaryAgent
from agents.greedy import GreedyAgent
from agents.learned import LearnedAgent
from agents.mcts import MCTSAgent
from agents.random_agent import RandomAgent
from agents.registry import (
    ENTRY_POINT_GROUP,
    agent_class,
    describe,
    label,
    list_agents,
    make,
    paper_profile,
    register,
    resolve_profile,
    spec_of,
)

for _cls in (MCTSAgent, GreedyAgent, EvolutionaryAgent, RandomAgent, LearnedAgent,
             BestFirstAgent, WorstFirstAgent, InitOnlyAgent):
    register(_cls.name, _cls)

__all__ = [
    "ENTRY_POINT_GROUP",
    "Action",
    "Agent",
    "BestFirstAgent",
    "EvolutionaryAgent",
    "GreedyAgent",
    "InitOnlyAgent",
    "LearnedAgent",
    "MCTSAgent",
    "RandomAgent",
    "WorstFirstAgent",
    "agent_class",
    "describe",
    "label",
    "list_agents",
    "make",
    "make_action",
    "paper_profile",
    "register",
    "resolve_profile",
    "spec_of",
]

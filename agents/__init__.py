"""Outer searchers as interchangeable agents on the reward-design environment."""

from __future__ import annotations

from agents.base import Action, Agent, make_action
from agents.evolutionary import EvolutionaryAgent
from agents.greedy import GreedyAgent
from agents.learned import LearnedAgent
from agents.mcts import MCTSAgent
from agents.random_agent import RandomAgent
from agents.registry import describe, list_agents, make, register

for _cls in (MCTSAgent, GreedyAgent, EvolutionaryAgent, RandomAgent, LearnedAgent):
    register(_cls.name, _cls)

__all__ = [
    "Action",
    "Agent",
    "EvolutionaryAgent",
    "GreedyAgent",
    "LearnedAgent",
    "MCTSAgent",
    "RandomAgent",
    "describe",
    "list_agents",
    "make",
    "make_action",
    "register",
]

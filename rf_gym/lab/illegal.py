"""Illegal actions of a run, counted by kind: an agent whose actions the mask forbids is told
so in the run's last lines and in ``summary.json`` (a meta-environment made with
``strict=True`` raises at the first instead).

An illegal action trains nothing (the meta-environment's rule); its message names the
operator, the node and why. Two messages are of one kind when they differ only in numbers
(``mutation on node 3 is illegal: ...`` and ``... node 7 ...``).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

from rf_gym.meta.actions import IllegalActionError
from rf_gym.meta.parallel_env import RewardDesignParallelEnv

ILLEGAL_KEY = "illegal_action"
"""The ``info`` entry of an illegal action's message."""


def kind(message: str) -> str:
    """The message with every number written ``N``."""
    return re.sub(r"\d+", "N", message)


class IllegalTally:
    """The actions an agent took and those that were illegal, by kind."""

    def __init__(self) -> None:
        self.actions = 0
        self.kinds: Counter[str] = Counter()

    def add(self, infos: Mapping[str, Mapping[str, Any]], taken: Iterable[str]) -> None:
        """Counts the actions of the slots ``taken`` from a step's ``infos``."""
        for name in taken:
            self.actions += 1
            message = infos[name].get(ILLEGAL_KEY)
            if message:
                self.kinds[kind(message)] += 1

    def to_dict(self) -> dict[str, Any]:
        return {"count": sum(self.kinds.values()), "actions": self.actions,
                "kinds": dict(self.kinds.most_common())}


def report_lines(record: Mapping[str, Any] | None) -> list[str]:
    """A run's lines about its illegal actions (none when there were none)."""
    if not record or not record.get("count"):
        return []
    lines = [f"illegal actions: {record['count']} of the {record['actions']} actions taken "
             "trained nothing:"]
    lines += [f"  {n:>5} x {message}" for message, n in record["kinds"].items()]
    return lines


def all_illegal(record: Mapping[str, Any] | None) -> bool:
    """Whether every action of the run was illegal."""
    return bool(record) and record["actions"] > 0 and record["count"] == record["actions"]


def legal_actions(env: RewardDesignParallelEnv, actions: Mapping[str, Any]) -> list[dict]:
    """The actions of ``actions`` the step will train, in slot order (the mask's check and
    the budget left, as the step applies them)."""
    mask, room, out = env.core.action_mask(), env.core.budget_left, []
    for action in actions.values():
        try:
            env.core.check(action, mask)
        except IllegalActionError:
            continue
        if len(out) < room:
            out.append(action)
    return out

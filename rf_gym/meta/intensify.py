"""Racing a challenger against the incumbent: SMAC3's intensification, over PPO seeds.

With ``SearchConfig.intensify``, a search keeps an *incumbent*, the candidate it currently
believes best, and a candidate whose mean score would make it the best is a *challenger*
before it is believed. Every candidate trains on the run's common seeds (seed ``j`` of any
candidate is :func:`~rf_gym.meta.core.training_seeds`'s ``j``-th), so a race compares two
candidates seed by seed:

1. the incumbent gains one seed (until ``intensify_max_seeds``), so that over a search the
   best is scored on more and more seeds;
2. the challenger is trained on the incumbent's seeds it lacks, in doubling chunks; after
   each chunk, if its mean over the seeds both have is not above the incumbent's mean over
   the same seeds, it is rejected (SMAC3's rule) and stays an ordinary node with the seeds
   it has;
3. once it has every seed of the incumbent and is still ahead on them, it becomes the
   incumbent.

The meta-reward follows the incumbent's mean (``SearchTree.best``), so a step's reward is the
gain in the incumbent's mean: it can be negative when a new seed lowers the incumbent.
A race's trainings go through the search's executor (so its cache answers seeds already
trained) and each one is committed to the tree as it finishes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rf_gym.executors.base import TrainJob
from rf_gym.search.scoring import rescore
from rf_gym.search.tree import Node
from rf_gym.training.result import standard_error


def race_challengers(core: Any, nodes: Sequence[Node]) -> None:
    """Races each new fully trained node that would become the best, in id order."""
    for node in nodes:
        if node.ok and not node.pruned:
            race(core, node)


def race(core: Any, challenger: Node) -> bool:
    """One race (see the module docstring); True when the challenger became the incumbent."""
    tree, cap = core.tree, core.config.intensify_max_seeds
    incumbent = tree.best()
    if incumbent is None or incumbent.id == challenger.id:
        tree.set_incumbent(challenger.id)
        return True
    if challenger.score <= incumbent.score:
        return False
    if len(incumbent.seeds) < cap:
        add_seeds(core, incumbent, core.seeds_for(len(incumbent.seeds) + 1)[-1:])
    chunk = max(len(challenger.seeds), 1)
    while True:
        mine, theirs = paired_scores(challenger, incumbent)
        if not np.mean(mine) > np.mean(theirs):
            return False
        missing = [s for s in incumbent.seeds if s not in challenger.seeds]
        if not missing or len(challenger.seeds) >= cap:
            tree.set_incumbent(challenger.id)
            return True
        add_seeds(core, challenger, missing[:min(chunk, cap - len(challenger.seeds))])
        chunk *= 2


def paired_scores(a: Node, b: Node) -> tuple[list[float], list[float]]:
    """The two nodes' scores on the seeds both were trained on, in ``b``'s seed order."""
    mine = dict(zip(a.seeds, a.seed_scores, strict=True))
    pairs = [(mine[s], score) for s, score in zip(b.seeds, b.seed_scores, strict=True)
             if s in mine]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def add_seeds(core: Any, node: Node, seeds: Sequence[int]) -> bool:
    """Trains ``node``'s reward on ``seeds`` too and folds their scores into its score
    (committed to the tree); False, and the node unchanged, when the training failed."""
    components = tuple(name.split("/", 1)[1] for name in node.curves
                       if name.startswith("component/"))
    seeds = [int(s) for s in seeds]
    job = TrainJob(core.task, node.code, core.frames_per_candidate, seeds[0],
                   config=core.config.ppo, job_id=node.id, components=components,
                   seeds=tuple(seeds) if len(seeds) > 1 else ())
    result = rescore(core.executor.run([job])[0], core.config.score_kind, core.task.scale_score)
    if not result.ok:
        return False
    node.seeds = list(node.seeds) + [r.seed for r in result.per_seed()]
    node.seed_scores = list(node.seed_scores) + [r.score for r in result.per_seed()]
    node.score = float(np.mean(node.seed_scores))
    node.scaled_score = core.task.scale_score(node.score)
    node.score_se = standard_error(node.seed_scores)
    node.wall_time += result.wall_time
    tree = core.tree
    tree.update(node)
    return True


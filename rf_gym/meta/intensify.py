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

from collections.abc import Callable, Sequence

import numpy as np

from rf_gym.meta.lifecycle import Lifecycle
from rf_gym.search.tree import Node, SearchTree


def race_challengers(tree: SearchTree, nodes: Sequence[Node], lifecycle: Lifecycle,
                     seeds_for: Callable[[int], list[int]]) -> None:
    """Races each new fully trained node that would become the best, in id order.
    ``seeds_for(n)``: the run's first ``n`` training seeds."""
    for node in nodes:
        if node.ok and not node.pruned:
            race(tree, tree[node.id], lifecycle, seeds_for)


def race(tree: SearchTree, challenger: Node, lifecycle: Lifecycle,
         seeds_for: Callable[[int], list[int]]) -> bool:
    """One race (see the module docstring); True when the challenger became the incumbent."""
    cap = lifecycle.config.intensify_max_seeds
    incumbent = tree.best()
    if incumbent is None or incumbent.id == challenger.id:
        tree.set_incumbent(challenger.id)
        return True
    if challenger.score <= incumbent.score:
        return False
    if len(incumbent.seeds) < cap:
        incumbent = add_seeds(tree, incumbent, seeds_for(len(incumbent.seeds) + 1)[-1:],
                              lifecycle)
    chunk = max(len(challenger.seeds), 1)
    while True:
        mine, theirs = paired_scores(challenger, incumbent)
        if not np.mean(mine) > np.mean(theirs):
            return False
        missing = [s for s in incumbent.seeds if s not in challenger.seeds]
        if not missing or len(challenger.seeds) >= cap:
            tree.set_incumbent(challenger.id)
            return True
        challenger = add_seeds(tree, challenger,
                               missing[:min(chunk, cap - len(challenger.seeds))], lifecycle)
        chunk *= 2


def paired_scores(a: Node, b: Node) -> tuple[list[float], list[float]]:
    """The two nodes' scores on the seeds both were trained on, in ``b``'s seed order."""
    mine = dict(zip(a.seeds, a.seed_scores, strict=True))
    pairs = [(mine[s], score) for s, score in zip(b.seeds, b.seed_scores, strict=True)
             if s in mine]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def add_seeds(tree: SearchTree, node: Node, seeds: Sequence[int], lifecycle: Lifecycle
              ) -> Node:
    """``node`` trained on ``seeds`` too, put in the tree in its place (committed); the node
    unchanged when the training failed."""
    trained = lifecycle.train_more_seeds(node, seeds)
    return node if trained is None else tree.replace(trained)

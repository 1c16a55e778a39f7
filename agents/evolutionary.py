"""``EvolutionaryAgent``: REvolve's island model over reward candidates, by generations."""

from __future__ import annotations

import dataclasses

import numpy as np

from agents.base import Action, Agent, make_action, softmax
from rf_gym import ROOT, SearchTree

MIGRANT_TEMPERATURE = 1.0
"""REvolve draws the migrant with softmax(fitness) at temperature 1, whatever the run's."""


def fitness(tree: SearchTree, node_id: int) -> float:
    """A member's fitness: its task score on the task's own scale, as the search scored it
    (REvolve's softmaxes read its fitness as measured, never rescaled to [0, 1])."""
    return float(tree[node_id].score)


def draw_distinct(rng: np.random.Generator, p: np.ndarray, k: int) -> np.ndarray:
    """``k`` distinct indices drawn with weights ``p``, one after another (numpy's draw
    without replacement); where fewer than ``k`` weights are above zero (a softmax over a
    spread of hundreds underflows), the rest come from the zero-weight indices uniformly,
    where the official draw would raise."""
    if np.count_nonzero(p) >= k:
        return rng.choice(len(p), size=k, replace=False, p=p)
    live = np.flatnonzero(p)
    first = rng.choice(live, size=len(live), replace=False, p=p[live] / p[live].sum())
    rest = rng.permutation(np.flatnonzero(p == 0))[:k - len(live)]
    return np.concatenate([first, rest]).astype(int)


@dataclasses.dataclass
class Islands:
    """Island membership rebuilt from the tree: node ids per island in the order they joined,
    and the island each member is in now (migrants move)."""

    members: list[list[int]]
    island_of: dict[int, int]

    def fitness(self, tree: SearchTree, island: int) -> np.ndarray:
        return np.array([fitness(tree, i) for i in self.members[island]])

    def mean(self, tree: SearchTree, island: int) -> float:
        f = self.fitness(tree, island)
        return float(f.mean()) if len(f) else 0.0

    def best(self, tree: SearchTree, island: int) -> int:
        """The fittest member (the first of the fittest)."""
        return self.members[island][int(np.argmax(self.fitness(tree, island)))]


@dataclasses.dataclass(frozen=True)
class Decision:
    """One child: the operator, its parents (one, or two for crossover) and its island."""

    operator: str
    parents: tuple[int, ...]
    island: int


class EvolutionaryAgent(Agent):
    """REvolve (Hazra et al., 2024) as an agent, following its official code
    (``RishiHazra/Revolve``: ``main.py``, ``rewards_database.py``).

    The run is a sequence of generations of ``generation_size`` (15) children. Generation 0
    is 15 init candidates, each put on a uniformly random island and all kept. Every later
    generation draws all its children from the islands as they stood when it began: for each
    child, the operator first (crossover with probability 0.5, else mutation), then an island
    with probability softmax(mean fitness / T) among those large enough for the operator,
    then its parents with softmax(fitness / T) without replacement. After the generation, its
    children are processed in order: a child joins the island it was drawn from if its
    fitness is at least the island's mean (a failed child never joins), and the island is
    trimmed back to 8 by removing its lowest member (the first among ties). Then, with
    probability 0.3 (once per generation), the weaker half of the islands by *best* fitness
    is reset to its best member plus a migrant: a member of a uniformly chosen stronger island
    (of more than one member) drawn with softmax(fitness) at temperature 1 among its non-best
    members, which is *moved* (removed from the donor). The children of a generation are
    designed against the tree as it was when the generation began (``context``), so the
    Gymnasium env and ``parallel_env`` take the same decisions. Every draw comes from a
    generator seeded by (seed, node or generation, purpose), and the islands are replayed
    from the tree: the agent keeps no state.

    A generation in which no child trained adds none and migrates none (REvolve's
    ``continue``), and still counts.

    Under its paper profile (``--profile paper``: ``revolve``) a child is regenerated up to 10
    times from the same prompt with no error fed back, no self-verify and no thought-align
    run, and the designers follow REvolve's mutation and crossover: the LLM designer shows
    each parent as its code, its fitness and its components' values and asks to change one
    single component (mutation) or to combine the parents' strongest components
    (crossover); the programmatic designer's mutation changes exactly one component
    (rescaled, rewritten or, when flat, dropped).

    Fitness is the candidate's task score on the task's own scale, as the search scored it
    (under the paper profile, the mean of the training curve around its peak, as REvolve's
    ``calculate_average_around_max``), and the softmaxes read it unscaled, as REvolve's
    ``normalized`` reads its velocities in m/s. On a task scored 0 to 1000 a spread of tens
    makes the draw at T = 1 all but greedy, as REvolve's rule is on numbers that far apart;
    ``temperature`` rescales it. Remaining differences from the official code: where it
    would loop forever (no island has two members for a crossover) the child is a mutation,
    and where it would crash (an empty island to reset; a training that fails, which aborts
    REvolve's run; ten failed regenerations; fewer parents with a weight above zero than a
    crossover needs) the step is skipped, the child fails or the missing parent is drawn
    uniformly; ties in trimming follow join order, where REvolve reads members in filesystem
    order; a migrant keeps its history (REvolve loses its reward-history file, a bug); the
    component values are means per step at 10 points of training, where REvolve sums each
    component per episode; the final best is re-evaluated by the lab on fresh seeds at the
    task's frames (REvolve has no final evaluation; RF-Agent's re-run of REvolve trains its
    best for ``test_max_iterations``); the first generation's user prompt is one line asking
    for the function (REvolve sends the system prompt alone).

    Args:
        seed: Seeds every random choice.
        islands: Number of islands (4).
        island_size: Most members of an island (8).
        temperature: T of the island and parent softmaxes (1).
        crossover_prob: Probability of a crossover child (0.5).
        migration_prob: Probability of a migration after a generation (0.3).
        generation_size: Children per generation (15).
    """

    name = "evolutionary"
    paper_profile = "revolve"

    def __init__(self, seed: int | None = 0, islands: int = 4, island_size: int = 8,
                 temperature: float = 1.0, crossover_prob: float = 0.5,
                 migration_prob: float = 0.3, generation_size: int = 15) -> None:
        super().__init__(seed)
        if islands < 2 or island_size < 1 or temperature <= 0 or generation_size < 1:
            raise ValueError("need islands >= 2, island_size >= 1, temperature > 0 and "
                             f"generation_size >= 1; got {islands}, {island_size}, "
                             f"{temperature}, {generation_size}")
        self.n_islands, self.island_size = islands, island_size
        self.temperature, self.crossover_prob = temperature, crossover_prob
        self.migration_prob, self.generation_size = migration_prob, generation_size

    # ---------------------------------------------------------------- replay
    def generation(self, node_id: int) -> int:
        return (node_id - 1) // self.generation_size

    def first_of(self, generation: int) -> int:
        return 1 + generation * self.generation_size

    def islands(self, tree: SearchTree, generation: int | None = None) -> Islands:
        """The islands as they stood when ``generation`` began (default: the open one)."""
        if generation is None:
            generation = self.generation(len(tree))
        isl = Islands([[] for _ in range(self.n_islands)], {})
        for g in range(min(generation, self.generation(len(tree) - 1) + 1)):
            ids = range(self.first_of(g), min(self.first_of(g + 1), len(tree)))
            if g == 0:
                for i in ids:
                    home = int(np.random.default_rng([self.seed, i, 0]).integers(self.n_islands))
                    isl.island_of[i] = home
                    if tree[i].ok:
                        isl.members[home].append(i)
                continue
            decisions = [self.decide(tree, isl, i) for i in ids]
            for i, decision in zip(ids, decisions, strict=True):
                isl.island_of[i] = decision.island
                self.accept(tree, isl, decision.island, i)
            if not any(tree[i].ok for i in ids):
                continue  # REvolve: a generation with no valid child adds none, migrates none
            if np.random.default_rng([self.seed, g, 5]).random() <= self.migration_prob:
                self.migrate(tree, isl, np.random.default_rng([self.seed, g, 6]))
        return isl

    def accept(self, tree: SearchTree, isl: Islands, home: int, node_id: int) -> bool:
        """Adds the node to island ``home`` if its fitness ≥ the island's mean; trims."""
        node = tree[node_id]
        if not node.ok or (isl.members[home] and fitness(tree, node_id) < isl.mean(tree, home)):
            return False
        isl.members[home].append(node_id)
        while len(isl.members[home]) > self.island_size:
            del isl.members[home][int(np.argmin(isl.fitness(tree, home)))]
        return node_id in isl.members[home]

    def migrate(self, tree: SearchTree, isl: Islands, rng: np.random.Generator) -> None:
        """Resets the weaker half (by best fitness) to its best member plus a moved migrant."""
        best = np.array([isl.fitness(tree, i).max() if isl.members[i] else -np.inf
                         for i in range(self.n_islands)])
        order = np.argsort(best + rng.standard_normal(self.n_islands) * 1e-6)
        half = self.n_islands // 2
        weak, strong = order[:half], order[half:]
        for i in weak:
            if not isl.members[i]:
                continue  # REvolve crashes here
            isl.members[i] = [isl.best(tree, i)]
            donors = [int(d) for d in strong if len(isl.members[d]) > 1]
            if not donors:
                continue
            donor = donors[int(rng.integers(len(donors)))]
            champion = isl.best(tree, donor)
            others = [m for m in isl.members[donor] if m != champion]
            p = softmax([fitness(tree, m) for m in others], MIGRANT_TEMPERATURE)
            migrant = others[int(rng.choice(len(others), p=p))]
            isl.members[donor].remove(migrant)
            isl.members[i].append(migrant)
            isl.island_of[migrant] = int(i)

    # -------------------------------------------------------------- decisions
    def decide(self, tree: SearchTree, isl: Islands, node_id: int) -> Decision:
        """The child ``node_id`` of a generation ≥ 1, from the islands at its start."""
        rng = np.random.default_rng([self.seed, node_id, 3])
        operator = "mutation" if rng.random() >= self.crossover_prob else "crossover"
        sizes = [len(m) for m in isl.members]
        need = 2 if operator == "crossover" else 1
        if max(sizes) < need:
            operator, need = "mutation", 1
        if max(sizes) < 1:
            return Decision("init", (ROOT,), int(rng.integers(self.n_islands)))
        eligible = [i for i in range(self.n_islands) if sizes[i] >= need]
        weights = softmax([isl.mean(tree, i) for i in eligible], self.temperature)
        island = eligible[int(rng.choice(len(eligible), p=weights))]
        members = isl.members[island]
        p = softmax(isl.fitness(tree, island), self.temperature)
        picked = draw_distinct(rng, p, need)
        return Decision(operator, tuple(members[int(j)] for j in picked), island)

    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        g = self.generation(len(tree))
        start = self.first_of(g)
        left = self.first_of(g + 1) - len(tree)
        count = max(1, min(slots, left, int(obs["budget_left"][0])))
        if g == 0:
            return [make_action("init", ROOT, tree.capacity, context=1) for _ in range(count)]
        isl = self.islands(tree, g)
        actions = []
        for i in range(len(tree), len(tree) + count):
            d = self.decide(tree, isl, i)
            actions.append(make_action(d.operator, d.parents[0], tree.capacity,
                                       partners=d.parents[1:], context=start))
        return actions

    def _params(self):
        return {"seed": self.seed, "islands": self.n_islands, "island_size": self.island_size,
                "temperature": self.temperature, "generation_size": self.generation_size}

"""``EvolutionaryAgent``: REvolve's island model over reward candidates."""

from __future__ import annotations

import dataclasses

import numpy as np

from agents.base import Action, Agent, make_action, softmax
from rf_gym import ROOT, Node, SearchTree


@dataclasses.dataclass
class Islands:
    """Island membership rebuilt from the tree: node ids per island, and each node's island."""

    members: list[list[int]]
    island_of: dict[int, int]

    def fitness(self, tree: SearchTree, island: int) -> np.ndarray:
        return np.array([tree[i].scaled_score for i in self.members[island]])

    def mean(self, tree: SearchTree, island: int) -> float:
        f = self.fitness(tree, island)
        return float(f.mean()) if len(f) else 0.0


class EvolutionaryAgent(Agent):
    """REvolve (Hazra et al., 2024) as an agent (DESIGN §7).

    Paper settings: 4 islands of at most 8 members; an island is chosen with probability
    softmax(mean fitness / T) and parents with softmax(fitness / T) without replacement;
    crossover with probability 0.5, else mutation; a child joins its parent's island if its
    fitness is at least the island's mean, and the island is trimmed from the bottom; after
    each child, with probability 0.3, the weaker half of the islands is reset to its best
    member plus a migrant (the best member of a random stronger island). The population
    starts from ``init_per_island`` init candidates per island (assigned round-robin).
    Fitness is the scaled task score in [0, 1], hence the default T = 0.1.

    Every random draw comes from a generator seeded by (seed, node id, purpose), and the
    islands are replayed from the tree, so the agent keeps no state.
    """

    name = "evolutionary"

    def __init__(self, seed: int | None = 0, islands: int = 4, island_size: int = 8,
                 temperature: float = 0.1, crossover_prob: float = 0.5,
                 migration_prob: float = 0.3, init_per_island: int = 2) -> None:
        super().__init__(seed)
        if islands < 2 or island_size < 1 or temperature <= 0 or init_per_island < 1:
            raise ValueError("need islands >= 2, island_size >= 1, temperature > 0 and "
                             f"init_per_island >= 1; got {islands}, {island_size}, "
                             f"{temperature}, {init_per_island}")
        self.n_islands, self.island_size = islands, island_size
        self.temperature, self.crossover_prob = temperature, crossover_prob
        self.migration_prob, self.init_per_island = migration_prob, init_per_island

    # ---------------------------------------------------------------- replay
    def islands(self, tree: SearchTree) -> Islands:
        """Replays initialization, acceptance, trimming and migration in node order."""
        isl = Islands([[] for _ in range(self.n_islands)], {})
        inits = 0
        for node in tree.candidates:
            if node.operator == "init":
                home, inits = inits % self.n_islands, inits + 1
                isl.island_of[node.id] = home
                if node.ok:
                    isl.members[home].append(node.id)
                continue
            home = isl.island_of.get(node.parent, 0)
            isl.island_of[node.id] = home
            self.accept(tree, isl, home, node)
            if np.random.default_rng([self.seed, node.id, 7]).random() < self.migration_prob:
                self.migrate(tree, isl, np.random.default_rng([self.seed, node.id, 8]))
        return isl

    def accept(self, tree: SearchTree, isl: Islands, home: int, node: Node) -> bool:
        """Adds ``node`` to island ``home`` if its fitness ≥ the island's mean; trims."""
        if not node.ok or (isl.members[home] and node.scaled_score < isl.mean(tree, home)):
            return False
        isl.members[home].append(node.id)
        isl.members[home].sort(key=lambda i: (-tree[i].scaled_score, i))
        del isl.members[home][self.island_size:]
        return node.id in isl.members[home]

    def migrate(self, tree: SearchTree, isl: Islands, rng: np.random.Generator) -> None:
        """Resets the weaker half to its best member plus a migrant from a stronger island."""
        filled = [i for i in range(self.n_islands) if isl.members[i]]
        if len(filled) < 2:
            return
        order = sorted(filled, key=lambda i: (isl.mean(tree, i), -i))
        weak, strong = order[:len(order) // 2], order[len(order) // 2:]
        for i in weak:
            donor = strong[int(rng.integers(len(strong)))]
            best = isl.members[i][0]
            migrant = isl.members[donor][0]
            isl.members[i] = [best] if migrant == best else [best, migrant]
            isl.members[i].sort(key=lambda j: (-tree[j].scaled_score, j))

    # -------------------------------------------------------------- decisions

    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        isl = self.islands(tree)
        count = max(1, min(slots, int(obs["budget_left"][0])))
        return [self.decide(tree, isl, len(tree) + i) for i in range(count)]

    def decide(self, tree: SearchTree, isl: Islands, node_id: int) -> Action:
        inits = sum(1 for n in tree.candidates if n.operator == "init")
        filled = [i for i in range(self.n_islands) if isl.members[i]]
        if inits + (node_id - len(tree)) < self.n_islands * self.init_per_island or not filled:
            return make_action("init", ROOT, tree.capacity)
        rng = np.random.default_rng([self.seed, node_id, 3])
        means = np.array([isl.mean(tree, i) for i in filled])
        island = filled[int(rng.choice(len(filled), p=softmax(means, self.temperature)))]
        members = isl.members[island]
        probs = softmax(isl.fitness(tree, island), self.temperature)
        if len(members) >= 2 and rng.random() < self.crossover_prob:
            a, b = rng.choice(len(members), size=2, replace=False, p=probs)
            return make_action("crossover", members[a], tree.capacity, (members[b],))
        return make_action("mutation", members[int(rng.choice(len(members), p=probs))],
                           tree.capacity)

    def _params(self):
        return {"seed": self.seed, "islands": self.n_islands, "island_size": self.island_size,
                "temperature": self.temperature}

"""``GreedyAgent``: Eureka's loop — K samples from the best so far, keep the best, repeat."""

from __future__ import annotations

from agents.base import Action, Agent, make_action
from rf_gym import ROOT, SearchTree, best_of

PAPER_SAMPLES = 16
PAPER_ITERATIONS = 5


class GreedyAgent(Agent):
    """Eureka (Ma et al., 2024) as an agent.

    Iteration 0 samples K ``init`` candidates from the root; every later iteration samples K
    mutations of the best candidate found before the iteration began, whose feedback is the
    reflection the designer reads. The iteration and the slot within it follow from the
    tree's size, so the agent keeps no state.

    Args:
        seed: Unused by the decisions (they are deterministic); kept for the common API.
        samples_per_iteration: K. Eureka's paper uses K=16 with 5 iterations; the default
            (None) takes ``budget // 5`` capped at 16, so any budget gets the paper's 5
            iterations and a budget of 80 gets exactly the paper's setting.
    """

    name = "greedy"

    def __init__(self, seed: int | None = 0, samples_per_iteration: int | None = None) -> None:
        super().__init__(seed)
        if samples_per_iteration is not None and samples_per_iteration < 1:
            raise ValueError(f"samples_per_iteration must be >= 1, got {samples_per_iteration}")
        self.samples_per_iteration = samples_per_iteration

    def k(self, tree: SearchTree) -> int:
        if self.samples_per_iteration is not None:
            return self.samples_per_iteration
        return max(1, min(PAPER_SAMPLES, (tree.capacity - 1) // PAPER_ITERATIONS))


    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        k = self.k(tree)
        done = len(tree) - 1
        iteration, position = divmod(done, k)
        count = min(slots, k - position, int(obs["budget_left"][0]))
        parent = self.iteration_parent(tree, iteration * k)
        op = "init" if parent == ROOT else "mutation"
        return [make_action(op, parent, tree.capacity) for _ in range(max(count, 1))]

    @staticmethod
    def iteration_parent(tree: SearchTree, before: int) -> int:
        """Best ok candidate among the first ``before`` candidates (root if none)."""
        best = best_of(tree.candidates[:before])
        return ROOT if best is None else best.id

    def _params(self):
        return {"seed": self.seed, "samples_per_iteration": self.samples_per_iteration}

"""``GreedyAgent``: Eureka's loop — K samples, reflect on the best, repeat."""

from __future__ import annotations

from agents.base import Action, Agent, make_action
from rf_gym import ROOT, SearchTree, best_of

PAPER_SAMPLES = 16
PAPER_ITERATIONS = 5
REFLECT_ON = ("iteration", "best")


class GreedyAgent(Agent):
    """Eureka (Ma et al., 2024) as an agent, following its official ``eureka/eureka.py``.

    Iteration 0 samples K ``init`` candidates; every later iteration samples K open mutations
    (Eureka's single reflection prompt, the designer deciding what to change from the
    feedback) of one reflection node. With ``reflect_on="iteration"`` (Eureka's rule, the
    default) that node is the best candidate of the *previous iteration*, even when an
    earlier one was better; an iteration whose samples all failed changes nothing, so the
    next one reflects on the same node (or samples inits again); with K = 1 a failed sample
    is itself the reflection, as Eureka does. ``reflect_on="best"`` reflects on the best
    candidate so far instead (REvolve's re-implementation of Eureka). The K samples of an
    iteration are designed against the tree as it was when the iteration began (``context``),
    so either front end takes the same decisions. The iteration and the slot within it follow
    from the tree's size: the agent keeps no state.

    Under its paper profile (``--profile paper``: ``eureka``) a sample gets one reply and no
    retry (a reply without usable code, or a crashed training, is a failed sample, as in
    Eureka), no self-verify and no thought-align run, and the LLM designer holds Eureka's
    conversation: the system prompt, the task, the reflected sample's whole reply and its
    training statistics with Eureka's fixed advice (or its error). A candidate is scored by
    the highest point of its training curve (``peak``, Eureka's ``max(consecutive_successes)``)
    and the final best is re-evaluated for the task's default frames (Eureka's final runs
    drop the search's ``max_iterations`` and train for the task's own length).

    Remaining differences from the official code: a sample whose code cannot be parsed
    still costs a candidate and shows as a failed node (Eureka skips it before training, so
    it costs a sample all the same); the K samples are K requests, not one request for K
    completions; the statistics are rf_gym's training feedback (the total reward, each
    component and the task score of the training episodes at 10 points of training, with
    max, mean and min, and the final evaluation's score), where Eureka lists every logged
    metric per epoch; the run's final best (the best overall, which Eureka re-trains on 5
    seeds) is re-evaluated by the lab, not by the agent.

    Args:
        seed: Unused by the decisions (they are deterministic); kept for the common API.
        samples_per_iteration: K. Eureka's paper uses K=16 with 5 iterations; the default
            (None) takes ``budget // 5`` capped at 16, so any budget gets the paper's 5
            iterations and a budget of 80 gets exactly the paper's setting.
        reflect_on: ``"iteration"`` (Eureka) or ``"best"`` (best so far, as REvolve's
            re-implementation).
    """

    name = "greedy"
    paper_profile = "eureka"

    def __init__(self, seed: int | None = 0, samples_per_iteration: int | None = None,
                 reflect_on: str = "iteration") -> None:
        super().__init__(seed)
        if samples_per_iteration is not None and samples_per_iteration < 1:
            raise ValueError(f"samples_per_iteration must be >= 1, got {samples_per_iteration}")
        if reflect_on not in REFLECT_ON:
            raise ValueError(f"reflect_on must be one of {', '.join(REFLECT_ON)}, "
                             f"got {reflect_on!r}")
        self.samples_per_iteration = samples_per_iteration
        self.reflect_on = reflect_on

    def k(self, tree: SearchTree) -> int:
        if self.samples_per_iteration is not None:
            return self.samples_per_iteration
        return max(1, min(PAPER_SAMPLES, (tree.capacity - 1) // PAPER_ITERATIONS))

    def plan(self, obs, info, slots: int) -> list[Action]:
        tree: SearchTree = info["tree"]
        k = self.k(tree)
        iteration, position = divmod(len(tree) - 1, k)
        count = max(1, min(slots, k - position, int(obs["budget_left"][0])))
        parent = self.reflection(tree, iteration)
        op = "init" if parent == ROOT else "mutation"
        start = 1 + iteration * k
        return [make_action(op, parent, tree.capacity, context=start) for _ in range(count)]

    def reflection(self, tree: SearchTree, iteration: int) -> int:
        """The node iteration ``iteration`` mutates (the root: sample inits)."""
        k = self.k(tree)
        if self.reflect_on == "best":
            best = best_of(tree.candidates[:iteration * k])
            return ROOT if best is None else best.id
        parent = ROOT
        for it in range(iteration):
            samples = tree.candidates[it * k:(it + 1) * k]
            best = best_of(samples)
            if best is not None:
                parent = best.id
            elif k == 1 and samples:
                parent = samples[0].id  # Eureka reflects on a lone failed sample's error
        return parent

    def _params(self):
        return {"seed": self.seed, "samples_per_iteration": self.samples_per_iteration,
                "reflect_on": self.reflect_on}

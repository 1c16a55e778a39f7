"""The offline designer's refinements address the failure a parent's feedback shows.

Each test builds a trained node by hand (its terms, and training curves that show one known
failure: penalties that dominate, a goal that stalls, a term the policy exploits, a score
that plateaus early), asks for a refinement and checks that the change addresses that
failure and leaves the rest alone; with the feedback hidden the same request changes no
more than one term, at random. The nodes are test data, the designer is the real one; the
curves are read as the feedback view shows them, so hiding a part of the feedback hides it
from the designer too.
"""

from __future__ import annotations

import dataclasses

import pytest
from designer_helpers import OPERATIONS, _add, _request, _task, stored, terms_of

import envs
from rf_gym.designers.base import Proposal
from rf_gym.designers.programmatic import ProgrammaticDesigner, Term
from rf_gym.designers.programmatic.codegen import generate_code
from rf_gym.designers.programmatic.prose import component_names
from rf_gym.search.tree import SearchTree
from rf_gym.training import FeedbackOptions

FRAMES = [4096 * (i + 1) for i in range(12)]
HIDDEN = FeedbackOptions(trajectories=False, statistics=False, tips=False)


def trained(task, terms, values, score, scaled=0.3, tree=None, parent=0):
    """A node of ``terms`` whose components followed ``values`` (one list per term) and
    whose task score followed ``score`` over training."""
    tree = tree or SearchTree(task.name, 16)
    curves = {f"component/{name}": [[f, v] for f, v in zip(FRAMES, vals, strict=True)]
              for name, vals in zip(component_names(terms), values, strict=True)}
    curves["score"] = [[f, s] for f, s in zip(FRAMES, score, strict=True)]
    proposal = Proposal("by hand", generate_code(terms, task), designer_data=stored(terms))
    return tree, _add(tree, proposal, parent, "init", scaled, curves)


def flat(value):
    return [value] * len(FRAMES)


def ramp(a, b):
    return [a + (b - a) * i / (len(FRAMES) - 1) for i in range(len(FRAMES))]


def upright(**kw):
    return Term("near", "torso_upright", "goal", 1.0, "value", target=1.0, temperature=0.3,
                **kw)


def refine(tree, node, variant, seed=0, shown=None, designer=None):
    task = envs.make_task(tree.task)
    request = _request("mutation", [node], task, seed, variant, shown)
    return (designer or ProgrammaticDesigner()).propose(request, tree)


@pytest.fixture
def walker():
    return envs.make_task("walker-walk")


@pytest.mark.parametrize("variant", ["parameters", "mechanism"])
def test_penalties_that_dominate_an_unmet_goal_are_scaled_down(walker, variant):
    terms = [upright(), Term("action", role="penalty", weight=1.0),
             Term("minimize", "joint_velocities", "penalty", 0.5, "norm", transform="linear")]
    tree, node = trained(walker, terms, [ramp(0.1, 0.2), flat(-2.0), ramp(-3.0, -1.5)],
                         ramp(50, 80))
    for seed in range(6):
        p = refine(tree, node, variant, seed)
        got = {t.kind: t for t in terms_of(p)}
        assert got["action"].weight < 1.0 and got["minimize"].weight < 0.5
        assert "the penalties made up" in p.thought


def test_a_stalled_goal_gets_a_denser_or_stronger_signal(walker):
    speed = Term("maximize", "forward_velocity", "goal", 1.0, "value", sign=1,
                 transform="tanh", scale=3.0)
    tree, node = trained(walker, [upright(), speed], [ramp(0.1, 0.12), ramp(-0.8, -0.75)],
                         ramp(40, 45))
    p = refine(tree, node, "parameters")
    near, tanh = terms_of(p)
    assert near.temperature > 0.3 and tanh.weight > 1.0
    assert "stayed low and did not rise" in p.thought


def test_a_met_goal_that_outweighs_a_stalled_one_is_scaled_down(walker):
    """A height held (met) that pays more than the speed that never rises is an alive bonus:
    the policy learns to stand; the refinement scales the met goal down to the unmet one's
    weight, and also strengthens the stalled one."""
    height = Term("near", "torso_height", "goal", 2.0, "value", target=1.2, temperature=0.3)
    speed = Term("maximize", "forward_velocity", "goal", 0.5, "value", sign=1,
                 transform="tanh", scale=3.0)
    for seed in range(4):
        tree, node = trained(walker, [height, speed], [ramp(1.6, 1.8), ramp(-0.45, -0.43)],
                             ramp(40, 45))
        p = refine(tree, node, "parameters", seed)
        held, run = terms_of(p)
        assert held.weight < 2.0 * 0.7 and run.weight > 0.5
        assert "already met" in p.thought and "stayed low and did not rise" in p.thought


def test_two_refinements_that_read_one_failure_change_it_by_different_amounts(walker):
    """The same failure read twice (two mutations of one node, as a parallel expansion asks
    for) gives two rewards, each addressing it, not one reward trained twice."""
    lift = Term("maximize", "torso_height", "shaping", 1.0, "value", sign=1, transform="tanh",
                scale=1.0)
    tree, node = trained(walker, [upright(), lift], [ramp(0.7, 0.9), ramp(-0.2, 0.9)],
                         ramp(300, 100))
    children = [refine(tree, node, "parameters", seed) for seed in range(4)]
    assert len({c.code for c in children}) == len(children)
    assert all(terms_of(c)[1].weight < 1.0 for c in children)  # each one damps it


def test_a_term_rising_while_the_score_falls_is_damped_or_removed(walker):
    lift = Term("maximize", "torso_height", "shaping", 1.0, "value", sign=1, transform="tanh",
                scale=1.0)
    values = [ramp(0.7, 0.9), ramp(-0.2, 0.9)]
    tree, node = trained(walker, [upright(), lift], values, ramp(300, 100))
    damped = refine(tree, node, "parameters")
    assert 0.25 < terms_of(damped)[1].weight < 0.95 and terms_of(damped)[0] == upright()
    assert "kept rising while the task score fell" in damped.thought
    removed = refine(tree, node, "mechanism")
    assert all(t.var != "torso_height" or t.kind != "maximize" for t in terms_of(removed))


def test_a_met_goal_under_an_early_plateau_is_sharpened(walker):
    score = [100, 400, 600, 640, 650, 650, 648, 651, 650, 649, 650, 650]
    tree, node = trained(walker, [upright()], [ramp(0.6, 0.8)], score, scaled=0.65)
    p = refine(tree, node, "parameters")
    assert terms_of(p)[0].temperature < 0.3
    assert "stopped rising early" in p.thought


def test_with_nothing_wrong_one_term_changes_and_it_is_the_one_that_tracked_the_score_least(
        walker):
    speed = Term("maximize", "forward_velocity", "goal", 1.0, "value", sign=1,
                 transform="tanh", scale=3.0)
    lean = Term("near", "torso_height", "shaping", 0.5, "value", target=1.3, temperature=0.5)
    score = ramp(100, 700)
    values = [ramp(0.3, 0.9), ramp(-0.5, 0.6), [0.2, 0.4, 0.1, 0.45, 0.3, 0.2, 0.4, 0.15,
                                                0.35, 0.3, 0.2, 0.1]]
    tree, node = trained(walker, [upright(), speed, lean], values, score, scaled=0.7)
    for seed in range(8):
        p = refine(tree, node, "parameters", seed)
        changed = [i for i, (a, b) in enumerate(zip(terms_of(node), terms_of(p), strict=True))
                   if a != b]
        assert changed == [2]


@pytest.mark.parametrize("hide", ["options", "designer"])
def test_with_the_feedback_hidden_a_failure_goes_unaddressed(walker, hide):
    terms = [upright(), Term("action", role="penalty", weight=1.0)]
    tree, node = trained(walker, terms, [ramp(0.1, 0.2), flat(-2.0)], ramp(50, 80))
    designer = ProgrammaticDesigner(use_feedback=hide == "options")
    shown = HIDDEN if hide == "options" else None
    for seed in range(6):
        p = refine(tree, node, "parameters", seed, shown, designer)
        assert "penalties" not in p.thought and "stayed low" not in p.thought
        changed = sum(a != b for a, b in zip(terms_of(node), terms_of(p), strict=True))
        assert changed == 1


def test_crossover_takes_the_partners_term_that_tracked_its_score(walker):
    tree = SearchTree(walker.name, 16)
    speed = Term("maximize", "forward_velocity", "goal", 1.0, "value", sign=1,
                 transform="tanh", scale=3.0)
    _, main = trained(walker, [upright()], [ramp(0.3, 0.8)], ramp(100, 600), 0.6, tree)
    feet = Term("maximize", "feet_height", "shaping", 1.0, "mean", sign=1, transform="tanh",
                scale=0.5)
    noise = [0.4, 0.1, 0.5, 0.2, 0.45, 0.15, 0.4, 0.1, 0.5, 0.2, 0.3, 0.1]
    for order in ([speed, feet], [feet, speed]):
        values = [ramp(-0.5, 0.6), noise] if order[0] is speed else [noise, ramp(-0.5, 0.6)]
        _, partner = trained(walker, order, values, ramp(50, 300), 0.3, tree)
        for seed in range(6):
            request = _request("crossover", [main, partner], walker, seed)
            got = {t.var for t in terms_of(ProgrammaticDesigner().propose(request, tree))}
            assert got == {"torso_upright", "forward_velocity"}


def test_different_thought_lands_away_from_the_nodes_it_is_given(walker):
    tree, node = trained(walker, [upright()], [ramp(0.3, 0.8)], ramp(100, 600), 0.6)
    for seed in range(6):
        request = _request("different_thought", [node], walker, seed)
        got = terms_of(ProgrammaticDesigner().propose(request, tree))
        assert ("torso_upright", "near") not in {(t.var, t.kind) for t in got}


def test_every_operator_works_on_a_task_without_native_reward_or_score_function():
    """The designer reads the variable table and the feedback only: the task here has no
    native reward and its factory (the simulator and its score) raises if called."""

    def no_simulator():
        raise AssertionError("the designer reached the task's simulator or score function")

    task = dataclasses.replace(_task("bare"), factory=no_simulator, has_native_reward=False)
    tree = SearchTree(task.name, 32)
    height = Term("near", "height", "goal", 1.0, "value", target=1.0, temperature=0.3)
    penalty = Term("action", role="penalty", weight=1.0)
    _, a = trained(task, [height, penalty], [ramp(0.1, 0.2), flat(-2.0)], ramp(1, 2), 0.1,
                   tree)
    _, b = trained(task, [height], [ramp(0.2, 0.9)], ramp(1, 8), 0.8, tree, parent=a.id)
    for op, variant in OPERATIONS:
        parents = {"init": [tree[0]], "path_reasoning": [b, a, tree[0]],
                   "crossover": [b, a], "different_thought": [b, a]}.get(op, [a])
        p = ProgrammaticDesigner().propose(_request(op, parents, task, 3, variant), tree)
        assert p.designer_data["terms"] and "def compute_reward" in p.code


def test_a_mechanism_change_adds_no_cost_while_the_goal_is_unmet(walker):
    tree, node = trained(walker, [upright()], [ramp(0.1, 0.3)], ramp(20, 60), 0.06)
    kinds = []
    for seed in range(16):
        got = terms_of(refine(tree, node, "mechanism", seed))
        kinds += [t.kind for t in got[1:] if t.var != "torso_upright"]
    assert kinds and not {"minimize", "action"} & set(kinds)

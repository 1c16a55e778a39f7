"""The offline programmatic designer: valid code on every task and seed, determinism, mutation."""

from __future__ import annotations

import json

import pytest
from designer_helpers import (
    OPERATIONS,
    TASKS,
    _add,
    _compile,
    _parents,
    _request,
    _run,
    _task,
    _tree,
    speed_term,
    stored,
    terms_of,
    upright_term,
)

import envs
from envs import TaskSpec
from rf_gym.designers.base import Proposal
from rf_gym.designers.programmatic import ProgrammaticDesigner, Term
from rf_gym.designers.programmatic.codegen import generate_code
from rf_gym.designers.programmatic.prose import component_names
from rf_gym.designers.programmatic.terms import load_terms, pair, structure
from rf_gym.search.tree import Node, SearchTree
from rf_gym.training import FeedbackOptions


# ----------------------------------------------------------------- every task, every op
@pytest.mark.parametrize("task_name", TASKS)
def test_every_operator_compiles_and_runs(task_name: str) -> None:
    task = envs.make_task(task_name)
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for op, variant in OPERATIONS:
        request = _request(op, _parents(op, tree), task, seed=7, variant=variant)
        proposal = designer.propose(request, tree)
        assert proposal.error is None and proposal.designer_data["terms"], (op, variant)
        assert json.loads(json.dumps(proposal.designer_data)) == proposal.designer_data
        assert proposal.thought and proposal.thought[0].isupper()
        _run(_compile(proposal.code, task), task)


@pytest.mark.parametrize("task_name", ["cartpole-swingup", "walker-walk"])
def test_always_compiles_over_many_seeds(task_name: str) -> None:
    task = envs.make_task(task_name)
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for seed in range(50):
        for op, variant in OPERATIONS:
            proposal = designer.propose(_request(op, _parents(op, tree), task, seed, variant), tree)
            _run(_compile(proposal.code, task, smoke_test=False), task, seed)


def test_hand_built_task_with_matrix_variable() -> None:
    task = _task()
    designer = ProgrammaticDesigner(max_terms=6)
    tree = _tree(task, designer)
    for seed in range(30):
        for op, variant in OPERATIONS:
            proposal = designer.propose(_request(op, _parents(op, tree), task, seed, variant), tree)
            _run(_compile(proposal.code, task, smoke_test=False), task, seed)


def test_generated_code_is_readable() -> None:
    task = envs.make_task("walker-walk")
    terms = [
        upright_term(),
        speed_term(weight=0.5, transform="tanh", scale=2.0),
        Term("action", role="penalty", weight=0.01),
    ]
    code = generate_code(terms, task)
    assert code.startswith("import math\n\nimport torch\n")
    assert "def compute_reward(state, action):" in code
    assert "torso_upright_temperature = 0.3" in code
    assert "forward_velocity_scale = 2.0" in code
    assert component_names(terms) == [
        "torso_upright_near_1",
        "forward_velocity_max",
        "action_penalty",
    ]
    program = _compile(code, task)
    assert set(program.component_names) == set(component_names(terms))


# ------------------------------------------------------------------------ determinism
def test_same_seed_same_code_different_seeds_differ() -> None:
    task = envs.make_task("walker-walk")
    tree = _tree(task, ProgrammaticDesigner())
    for op, variant in OPERATIONS:
        parents = _parents(op, tree)
        a = ProgrammaticDesigner().propose(_request(op, parents, task, 11, variant), tree)
        b = ProgrammaticDesigner().propose(_request(op, parents, task, 11, variant), tree)
        assert (a.code, a.thought) == (b.code, b.thought)
    codes = {
        ProgrammaticDesigner().propose(_request("init", [tree[0]], task, s), tree).code
        for s in range(10)
    }
    assert len(codes) > 5
    offset = ProgrammaticDesigner(seed_offset=1).propose(_request("init", [tree[0]], task, 3), tree)
    assert (
        offset.code
        == ProgrammaticDesigner().propose(_request("init", [tree[0]], task, 4), tree).code
    )


def test_repr_and_name() -> None:
    designer = ProgrammaticDesigner(seed_offset=2, max_terms=3)
    assert designer.name == "programmatic"
    assert repr(designer).startswith("ProgrammaticDesigner(seed_offset=2, max_terms=3")
    with pytest.raises(ValueError):
        ProgrammaticDesigner(max_terms=0)
    task = envs.make_task("walker-walk")
    tree = SearchTree(task.name, 4)
    with pytest.raises(ValueError, match="unknown operator"):
        designer.propose(_request("teleport", [tree[0]], task, 0), tree)


# ---------------------------------------------------------------------------- mutation
def test_parameter_mutation_keeps_structure_and_changes_numbers() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    leaf = tree.nodes[-1]
    for seed in range(20):
        p = designer.propose(_request("mutation", [leaf], task, seed, "parameters"), tree)
        assert [structure(t) for t in terms_of(p)] == [structure(t) for t in terms_of(leaf)]
        assert p.designer_data["terms"] != leaf.designer_data["terms"]
        assert p.thought.startswith(f"Tuned the parameters of node {leaf.id}")


def test_mechanism_mutation_changes_structure() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    leaf = tree.nodes[-1]
    for seed in range(20):
        p = designer.propose(_request("mutation", [leaf], task, seed, "mechanism"), tree)
        assert [structure(t) for t in terms_of(p)] != [structure(t) for t in terms_of(leaf)]
        assert p.thought.startswith(f"Mutated the mechanism of node {leaf.id}")


def _feedback_parent(task: TaskSpec, feedback=None) -> tuple[SearchTree, Node]:
    terms = [
        upright_term(),
        speed_term(),
        Term("action", role="penalty", weight=0.01),
    ]
    frames = [1000 * i for i in range(10)]
    curves = {
        "component/torso_upright_near_1": [[f, 0.2] for f in frames],  # flat, rarely upright
        "component/forward_velocity_max": [[f, 5.0 + i] for i, f in enumerate(frames)],
        "component/action_penalty": [[f, -0.01 - 0.01 * i] for i, f in enumerate(frames)],
    }
    tree = SearchTree(task.name, 8)
    proposal = Proposal("hand-made", generate_code(terms, task), designer_data=stored(terms))
    return tree, _add(tree, proposal, 0, "init", score=0.3, curves=curves, feedback=feedback)


def test_feedback_rescales_flat_and_dominant_components() -> None:
    task = envs.make_task("walker-walk")
    tree, parent = _feedback_parent(task)
    p = ProgrammaticDesigner().propose(_request("mutation", [parent], task, 0, "parameters"), tree)
    upright, forward, action = terms_of(p)
    assert forward.weight == 0.5  # dominant: halved
    assert upright.temperature > 0.3 and upright.weight == 1.0  # a stalled goal: widened
    assert "dominated" in p.thought and "'torso_upright_near_1' stayed low" in p.thought
    off = ProgrammaticDesigner(use_feedback=False).propose(
        _request("mutation", [parent], task, 0, "parameters"), tree
    )
    assert "dominated" not in off.thought


@pytest.mark.parametrize(("shown", "signals"), [
    ({}, True),
    ({"trajectories": False}, True),
    ({"statistics": False}, True),
    ({"tips": False}, True),  # the designer applies the tips' rules to the numbers itself
    ({"trajectories": False, "statistics": False}, True),  # the tips still name them
    ({"trajectories": False, "statistics": False, "tips": False}, False),
])
def test_the_feedback_switches_change_what_the_designer_reads(shown, signals) -> None:
    task = envs.make_task("walker-walk")
    tree, parent = _feedback_parent(task, FeedbackOptions(**shown))
    request = _request("mutation", [parent], task, 0, "parameters", FeedbackOptions(**shown))
    p = ProgrammaticDesigner().propose(request, tree)
    assert ("dominated" in p.thought) is signals
    assert ("stayed flat" in p.thought or "stayed low" in p.thought) is signals


def test_mechanism_mutation_widens_a_stalled_goal_and_drops_or_rescales_a_flat_shaping_term(
) -> None:
    task = envs.make_task("walker-walk")
    tree, parent = _feedback_parent(task)
    lean = Term("minimize", "torso_height", "shaping", 0.3, "value", transform="tanh", scale=1.0)
    frames = [1000 * i for i in range(10)]
    terms = [*terms_of(parent), lean]
    curves = {**parent.curves, "component/torso_height_min": [[f, -0.1] for f in frames]}
    proposal = Proposal("hand-made", generate_code(terms, task), designer_data=stored(terms))
    parent = _add(tree, proposal, 0, "init", score=0.3, curves=curves)
    dropped = 0
    for seed in range(12):
        p = ProgrammaticDesigner().propose(
            _request("mutation", [parent], task, seed, "mechanism"), tree
        )
        assert "'forward_velocity_max' made up" in p.thought
        upright = [t for t in terms_of(p) if pair(t) == ("torso_upright", "near")]
        assert upright and 0.3 < upright[0].temperature < 1.2  # stalled: widened (0.3), kept
        height = [t for t in terms_of(p) if pair(t) == ("torso_height", "minimize")]
        dropped += not height
        if "'torso_height_min' stayed flat during training, so it was dropped" in p.thought:
            assert not height
        else:
            assert "'torso_height_min' stayed flat during training, so I" in p.thought
    assert dropped > 0


def test_failed_parent_falls_back_to_fresh_design() -> None:
    task = envs.make_task("cartpole-swingup")
    tree = SearchTree(task.name, 8)
    failed = tree.add(Node(1, 0, "init", status="failed", error="boom", code="def x(:"))
    for op, variant in OPERATIONS[1:]:
        parents = [failed, tree[0]] if op == "path_reasoning" else [failed]
        p = ProgrammaticDesigner().propose(_request(op, parents, task, 5, variant), tree)
        assert p.designer_data["terms"]
        _run(_compile(p.code, task), task)
        if op != "different_thought":
            assert "fresh design" in p.thought


# ----------------------------------------------------------------------- stored terms
def test_terms_round_trip_through_their_stored_form() -> None:
    task = envs.make_task("walker-walk")
    band = Term(
        "band",
        "torso_height",
        "goal",
        1.0,
        "value",
        lo=1.2,
        margin=0.3,
        gate=Term("near", "torso_upright", reduce="value", target=1.0, temperature=0.3),
    )
    for term in (upright_term(), speed_term(), band, Term("action", role="penalty", weight=0.01)):
        data = term.to_dict()
        assert json.loads(json.dumps(data)) == data and None not in data.values()
        assert Term.from_dict(data) == term
    assert "weight" not in band.to_dict()["gate"]
    # an old stored band with an explicit open bound reads as the same term
    assert Term.from_dict({**band.to_dict(), "hi": None}) == band
    for bad in (
        "near",
        {"var": "torso_upright"},
        {**band.to_dict(), "weight": None},
        {**band.to_dict(), "gate": "torso_upright"},
    ):
        assert Term.from_dict(bad) is None
    nonsense = [
        {"kind": "near", "var": "no_such_variable", "weight": 1.0},
        {**speed_term().to_dict(), "weight": -1},
    ]
    assert load_terms([band.to_dict(), *nonsense], task) == [band]
    assert load_terms("terms", task) == []

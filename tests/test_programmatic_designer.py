"""The offline programmatic designer: valid code on every task, every operator, every seed."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import torch

import envs
from envs import StateVariable, TaskSpec
from rf_gym.designers.base import DesignRequest, Proposal
from rf_gym.designers.codegen import generate_code
from rf_gym.designers.grammar import component_names, pair, structure
from rf_gym.designers.programmatic import ProgrammaticDesigner
from rf_gym.tree import Node, SearchTree

TASKS = envs.list_tasks()
OPERATIONS = [
    ("init", None),
    ("mutation", "mechanism"),
    ("mutation", "parameters"),
    ("crossover", None),
    ("path_reasoning", None),
    ("different_thought", None),
]


def _compile(code: str, task: TaskSpec, smoke_test: bool = True):
    from rf_gym.reward import compile_reward

    return compile_reward(code, task, smoke_test=smoke_test)


def _run(program, task: TaskSpec, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    state = {k: torch.as_tensor(v) for k, v in task.sample_state(8, rng).items()}
    action = torch.as_tensor(rng.uniform(-1, 1, (8, task.action_dim)), dtype=torch.float32)
    reward, components = program(state, action)
    assert reward.shape == (8,) and torch.isfinite(reward).all()
    assert components and all(v.shape == (8,) for v in components.values())
    return reward


def _request(
    op: str, parents: list[Node], task: TaskSpec, seed: int, variant: str | None = None
) -> DesignRequest:
    return DesignRequest(op, parents, task, seed=seed, variant=variant, node_id=seed)


def _add(
    tree: SearchTree,
    proposal: Proposal,
    parent: int,
    op: str,
    score: float,
    curves: dict | None = None,
) -> Node:
    node = Node(
        len(tree),
        parent,
        op,
        thought=proposal.thought,
        code=proposal.code,
        meta=copy.deepcopy(proposal.meta),
        score=score * 1000,
        scaled_score=score,
        curves=curves or {},
    )
    return tree.add(node)


def _tree(task: TaskSpec, designer: ProgrammaticDesigner, n: int = 6) -> SearchTree:
    """A small tree: ``n`` init children of the root, then a chain of mutations under node 1."""
    tree = SearchTree(task.name, 64)
    for i in range(n):
        p = designer.propose(_request("init", [tree[0]], task, seed=100 + i), tree)
        _add(tree, p, 0, "init", score=0.1 + 0.1 * i)
    parent = tree[1]
    for k in range(3):
        p = designer.propose(_request("mutation", [parent], task, 200 + k, "parameters"), tree)
        parent = _add(tree, p, parent.id, "mutation", score=0.2 + 0.2 * k)
    return tree


def _parents(op: str, tree: SearchTree) -> list[Node]:
    leaf = tree.nodes[-1]
    if op == "init":
        return [tree[0]]
    if op in ("crossover", "different_thought"):
        return [leaf, tree[2], tree[3]]
    if op == "path_reasoning":
        return [leaf, *tree.ancestors(leaf.id)[:3]]
    return [leaf]


def _task(name: str = "toy") -> TaskSpec:
    """A hand-built task with scalar and vector variables (its factory is never called)."""
    variables = {
        "height": StateVariable("height", (), "Height of the body; the task wants >= 1.", "m"),
        "upright": StateVariable("upright", (), "Cosine of the tilt: 1 upright.", ""),
        "forward_velocity": StateVariable("forward_velocity", (), "Forward speed.", "m/s"),
        "joint_velocities": StateVariable("joint_velocities", (3,), "Joint speeds.", "rad/s"),
        "hand_to_goal": StateVariable("hand_to_goal", (2,), "Vector to the goal.", "m"),
        "grid": StateVariable("grid", (2, 2), "Some matrix.", ""),
    }
    return TaskSpec(
        name=name,
        description="Move forward fast while staying upright.",
        action_dim=2,
        observation_dim=4,
        state_variables=variables,
        episode_length=10,
        score_reduction="sum",
        score_range=(0.0, 10.0),
        factory=lambda: None,
    )


# ----------------------------------------------------------------- every task, every op
@pytest.mark.parametrize("task_name", TASKS)
def test_every_operator_compiles_and_runs(task_name: str) -> None:
    task = envs.make_task(task_name)
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for op, variant in OPERATIONS:
        request = _request(op, _parents(op, tree), task, seed=7, variant=variant)
        proposal = designer.propose(request, tree)
        assert proposal.error is None and proposal.meta["terms"], (op, variant)
        assert json.loads(json.dumps(proposal.meta)) == proposal.meta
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
        {
            "kind": "near",
            "var": "torso_upright",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "target": 1.0,
            "temperature": 0.3,
        },
        {
            "kind": "maximize",
            "var": "forward_velocity",
            "role": "goal",
            "weight": 0.5,
            "reduce": "value",
            "sign": 1,
            "transform": "tanh",
            "scale": 2.0,
        },
        {"kind": "action", "role": "penalty", "weight": 0.01},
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
        assert [structure(t) for t in p.meta["terms"]] == [structure(t) for t in leaf.meta["terms"]]
        assert p.meta["terms"] != leaf.meta["terms"]
        assert p.thought.startswith(f"Tuned the parameters of node {leaf.id}")


def test_mechanism_mutation_changes_structure() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    leaf = tree.nodes[-1]
    for seed in range(20):
        p = designer.propose(_request("mutation", [leaf], task, seed, "mechanism"), tree)
        assert [structure(t) for t in p.meta["terms"]] != [structure(t) for t in leaf.meta["terms"]]
        assert p.thought.startswith(f"Mutated the mechanism of node {leaf.id}")


def _feedback_parent(task: TaskSpec) -> tuple[SearchTree, Node]:
    terms = [
        {
            "kind": "near",
            "var": "torso_upright",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "target": 1.0,
            "temperature": 0.3,
        },
        {
            "kind": "maximize",
            "var": "forward_velocity",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "sign": 1,
            "transform": "linear",
        },
        {"kind": "action", "role": "penalty", "weight": 0.01},
    ]
    frames = [1000 * i for i in range(10)]
    curves = {
        "component/torso_upright_near_1": [[f, 0.2] for f in frames],  # flat, rarely upright
        "component/forward_velocity_max": [[f, 5.0 + i] for i, f in enumerate(frames)],
        "component/action_penalty": [[f, -0.01 - 0.01 * i] for i, f in enumerate(frames)],
    }
    tree = SearchTree(task.name, 8)
    proposal = Proposal("hand-made", generate_code(terms, task), meta={"terms": terms})
    return tree, _add(tree, proposal, 0, "init", score=0.3, curves=curves)


def test_feedback_rescales_flat_and_dominant_components() -> None:
    task = envs.make_task("walker-walk")
    tree, parent = _feedback_parent(task)
    p = ProgrammaticDesigner().propose(_request("mutation", [parent], task, 0, "parameters"), tree)
    upright, forward, action = p.meta["terms"]
    assert forward["weight"] == 0.5  # dominant: halved
    assert upright["temperature"] > 0.3 and upright["weight"] == 1.0  # flat and low: widened
    assert "dominated" in p.thought and "stayed flat" in p.thought
    off = ProgrammaticDesigner(use_feedback=False).propose(
        _request("mutation", [parent], task, 0, "parameters"), tree
    )
    assert "dominated" not in off.thought


def test_mechanism_mutation_drops_or_rescales_flat_component() -> None:
    task = envs.make_task("walker-walk")
    tree, parent = _feedback_parent(task)
    dropped = 0
    for seed in range(12):
        p = ProgrammaticDesigner().propose(
            _request("mutation", [parent], task, seed, "mechanism"), tree
        )
        assert "'forward_velocity_max' made up" in p.thought
        upright = [t for t in p.meta["terms"] if pair(t) == ("torso_upright", "near")]
        dropped += not upright
        if "'torso_upright_near_1' stayed flat during training, so it was dropped" in p.thought:
            assert not upright
        else:
            assert "raised its temperature" in p.thought
    assert dropped > 0


def test_failed_parent_falls_back_to_fresh_design() -> None:
    task = envs.make_task("cartpole-swingup")
    tree = SearchTree(task.name, 8)
    failed = tree.add(Node(1, 0, "init", status="failed", error="boom", code="def x(:"))
    for op, variant in OPERATIONS[1:]:
        parents = [failed, tree[0]] if op == "path_reasoning" else [failed]
        p = ProgrammaticDesigner().propose(_request(op, parents, task, 5, variant), tree)
        assert p.meta["terms"]
        _run(_compile(p.code, task), task)
        if op != "different_thought":
            assert "fresh design" in p.thought


# ------------------------------------------------------------------ other operators
def test_crossover_takes_terms_from_both_parents() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for seed in range(10):
        main, partner = tree[1], tree[4]
        p = designer.propose(_request("crossover", [main, partner], task, seed), tree)
        got = {structure(t) for t in p.meta["terms"]}
        for parent in (main, partner):
            mine = {structure(t) for t in parent.meta["terms"]}
            pairs = {pair(t) for t in parent.meta["terms"]}
            assert got & mine or {pair(t) for t in p.meta["terms"]} & pairs
        assert f"from node {partner.id}" in p.thought


def test_different_thought_avoids_pairs_of_given_nodes() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for seed in range(10):
        parents = [tree[1], tree[2], tree[3]]
        avoid = {pair(t) for n in parents for t in n.meta["terms"]}
        p = designer.propose(_request("different_thought", parents, task, seed), tree)
        assert not {pair(t) for t in p.meta["terms"]} & avoid
        assert p.thought.startswith("Took a different direction")


def test_path_reasoning_continues_gains_and_reverts_losses() -> None:
    task = envs.make_task("walker-walk")
    base = [
        {
            "kind": "near",
            "var": "torso_upright",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "target": 1.0,
            "temperature": 0.3,
        },
        {
            "kind": "maximize",
            "var": "forward_velocity",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "sign": 1,
            "transform": "tanh",
            "scale": 2.0,
        },
    ]
    better = copy.deepcopy(base)
    better[0]["weight"] = 1.5
    worse = copy.deepcopy(better)
    worse[1]["scale"] = 3.0
    tree = SearchTree(task.name, 8)
    nodes = []
    for terms, score in ((base, 0.2), (better, 0.5), (worse, 0.3)):
        proposal = Proposal("x", generate_code(terms, task), meta={"terms": terms})
        parent = nodes[-1].id if nodes else 0
        nodes.append(_add(tree, proposal, parent, "mutation", score))
    path = [nodes[2], nodes[1], nodes[0], tree[0]]
    p = ProgrammaticDesigner().propose(_request("path_reasoning", path, task, 0), tree)
    upright, forward = p.meta["terms"]
    assert upright["weight"] == 2.25  # 1.0 -> 1.5 helped: pushed on by the same ratio
    assert forward["scale"] == 2.0  # 2 -> 3 hurt: reverted
    assert "#1 0.200 -> #2 0.500 -> #3 0.300" in p.thought


# ------------------------------------------------------------------- verify and align
def test_verify_prefers_candidates_like_high_scoring_nodes() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    empty = SearchTree(task.name, 8)
    proposal = designer.propose(_request("init", [empty[0]], task, 1), empty)
    request = _request("init", [empty[0]], task, 1)
    assert designer.verify(proposal, request, empty)[0] == 0.0
    tree = SearchTree(task.name, 16)
    good_terms = [
        {
            "kind": "near",
            "var": "torso_upright",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "target": 1.0,
            "temperature": 0.3,
        },
        {
            "kind": "maximize",
            "var": "forward_velocity",
            "role": "goal",
            "weight": 1.0,
            "reduce": "value",
            "sign": 1,
            "transform": "linear",
        },
    ]
    bad_terms = [
        {
            "kind": "minimize",
            "var": "joint_velocities",
            "role": "penalty",
            "weight": 0.1,
            "reduce": "norm",
            "transform": "linear",
        },
        {
            "kind": "maximize",
            "var": "feet_height",
            "role": "shaping",
            "weight": 0.3,
            "reduce": "mean",
            "sign": 1,
            "transform": "linear",
        },
    ]
    good, bad = (
        Proposal("", generate_code(t, task), meta={"terms": t}) for t in (good_terms, bad_terms)
    )
    _add(tree, good, 0, "init", score=0.9)
    _add(tree, bad, 0, "init", score=0.1)
    high = designer.verify(Proposal("", "", meta=copy.deepcopy(good.meta)), request, tree)[0]
    low = designer.verify(Proposal("", "", meta=copy.deepcopy(bad.meta)), request, tree)[0]
    assert -1.0 <= low < high <= 1.0
    assert high > 0 > low


def test_align_rewrites_thought_from_terms() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    node = tree.nodes[-1]
    node.thought = "stale"
    thought, usage = designer.align(node, task, tree)
    assert thought != "stale" and usage.total_tokens == 0
    for term in node.meta["terms"]:
        assert term.get("var", "action") in thought
    foreign = Node(99, 0, "init", thought="keep me", meta={})
    assert designer.align(foreign, task, tree)[0] == "keep me"
    assert math.isfinite(
        designer.verify(Proposal("", ""), _request("init", [tree[0]], task, 0), tree)[0]
    )


def test_crossover_without_usable_partner_retunes_main_parent() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    failed = tree.add(Node(len(tree), 0, "init", status="failed", error="boom"))
    p = designer.propose(_request("crossover", [tree[1], failed], task, 0), tree)
    assert [structure(t) for t in p.meta["terms"]] == [structure(t) for t in tree[1].meta["terms"]]
    assert "no partner has terms" in p.thought

"""The programmatic designer's crossover, path reasoning, different thought, verify, align."""

from __future__ import annotations

import copy
import dataclasses
import math

import pytest
from designer_helpers import (
    OPERATIONS,
    TASKS,
    _add,
    _request,
    _tree,
    speed_term,
    stored,
    terms_of,
    upright_term,
)

import envs
from rf_gym.designers.base import Proposal
from rf_gym.designers.programmatic import ProgrammaticDesigner, Term
from rf_gym.designers.programmatic.codegen import generate_code
from rf_gym.designers.programmatic.terms import pair, structure
from rf_gym.search.tree import Node, SearchTree


# ------------------------------------------------------------------ other operators
def test_crossover_takes_terms_from_both_parents() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for seed in range(10):
        main, partner = tree[1], tree[4]
        p = designer.propose(_request("crossover", [main, partner], task, seed), tree)
        got = {structure(t) for t in terms_of(p)}
        for parent in (main, partner):
            mine = {structure(t) for t in terms_of(parent)}
            pairs = {pair(t) for t in terms_of(parent)}
            assert got & mine or {pair(t) for t in terms_of(p)} & pairs
        assert f"from node {partner.id}" in p.thought


@pytest.mark.parametrize("task_name", TASKS)
def test_no_refinement_gives_back_a_parent_unchanged(task_name) -> None:
    """A crossover of a node with itself (RF-Agent's partner draw allows it) and every other
    refinement of it yield a reward other than the node's: a copy would train the same
    reward again and teach the search nothing."""
    task = envs.make_task(task_name)
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    node = tree[1]
    for seed in range(6):
        for op, variant in OPERATIONS[1:]:
            parents = [node, node] if op == "crossover" else [node]
            p = designer.propose(_request(op, parents, task, seed, variant), tree)
            assert p.code != node.code, (op, variant, seed)
    same = designer.propose(_request("crossover", [node, node], task, 0), tree)
    assert f"gave back node {node.id}'s reward unchanged" in same.thought


def test_different_thought_avoids_pairs_of_given_nodes() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    for seed in range(10):
        parents = [tree[1], tree[2], tree[3]]
        avoid = {pair(t) for n in parents for t in terms_of(n)}
        p = designer.propose(_request("different_thought", parents, task, seed), tree)
        assert not {pair(t) for t in terms_of(p)} & avoid
        assert p.thought.startswith("Took a different direction")


def test_path_reasoning_continues_gains_and_reverts_losses() -> None:
    task = envs.make_task("walker-walk")
    base = [upright_term(), speed_term(transform="tanh", scale=2.0)]
    better = copy.deepcopy(base)
    better[0].weight = 1.5
    worse = copy.deepcopy(better)
    worse[1].scale = 3.0
    tree = SearchTree(task.name, 8)
    nodes = []
    for terms, score in ((base, 0.2), (better, 0.5), (worse, 0.3)):
        proposal = Proposal("x", generate_code(terms, task), designer_data=stored(terms))
        parent = nodes[-1].id if nodes else 0
        nodes.append(_add(tree, proposal, parent, "mutation", score))
    path = [nodes[2], nodes[1], nodes[0], tree[0]]
    children = [ProgrammaticDesigner().propose(_request("path_reasoning", path, task, seed),
                                               tree) for seed in range(6)]
    for p in children:
        upright, forward = terms_of(p)
        # 1.0 -> 1.5 helped: pushed on by about the same ratio (drawn around 1.5x)
        assert 1.5 * 1.05 <= upright.weight <= 1.5 * 1.5 * 1.8
        assert forward.scale == 2.0  # 2 -> 3 hurt: reverted exactly
        assert "#1 0.200 -> #2 0.500 -> #3 0.300" in p.thought
    # two path reasonings over one path (a parallel expansion's) write two rewards
    assert len({p.code for p in children}) == len(children)
    assert ProgrammaticDesigner().propose(_request("path_reasoning", path, task, 2),
                                          tree).code == children[2].code  # seeded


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
        upright_term(),
        speed_term(),
    ]
    bad_terms = [
        Term("minimize", "joint_velocities", "penalty", 0.1, "norm", transform="linear"),
        Term("maximize", "feet_height", "shaping", 0.3, "mean", sign=1, transform="linear"),
    ]
    good, bad = (
        Proposal("", generate_code(t, task), designer_data=stored(t))
        for t in (good_terms, bad_terms)
    )
    _add(tree, good, 0, "init", score=0.9)
    _add(tree, bad, 0, "init", score=0.1)
    high = designer.verify(
        Proposal("", "", designer_data=copy.deepcopy(good.designer_data)), request, tree
    )[0]
    low = designer.verify(
        Proposal("", "", designer_data=copy.deepcopy(bad.designer_data)), request, tree
    )[0]
    assert -1.0 <= low < high <= 1.0
    assert high > 0 > low


def test_align_rewrites_thought_from_terms() -> None:
    task = envs.make_task("walker-walk")
    designer = ProgrammaticDesigner()
    tree = _tree(task, designer)
    node = dataclasses.replace(tree.nodes[-1], thought="stale")
    thought, usage = designer.align(node, task, tree)
    assert thought != "stale" and usage.total_tokens == 0
    for term in node.designer_data["terms"]:
        assert term.get("var", "action") in thought
    foreign = Node(99, 0, "init", thought="keep me", designer_data={})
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
    assert [structure(t) for t in terms_of(p)] == [structure(t) for t in terms_of(tree[1])]
    assert "no partner has terms" in p.thought

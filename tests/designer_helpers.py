"""Shared builders for the programmatic designer tests (tasks, trees, requests)."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import torch

import envs
from envs import StateVariable, TaskSpec
from rf_gym.designers.base import DesignRequest, Proposal
from rf_gym.designers.programmatic import ProgrammaticDesigner, Term
from rf_gym.search.tree import Node, SearchTree
from rf_gym.training import FeedbackOptions, TrainingResult, build_feedback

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
    op: str, parents: list[Node], task: TaskSpec, seed: int, variant: str | None = None,
    feedback: FeedbackOptions | None = None,
) -> DesignRequest:
    return DesignRequest(op, parents, task, seed=seed, variant=variant, node_id=seed,
                         feedback=feedback or FeedbackOptions())


def _add(
    tree: SearchTree,
    proposal: Proposal,
    parent: int,
    op: str,
    score: float,
    curves: dict | None = None,
    feedback: FeedbackOptions | None = None,
) -> Node:
    """Adds a trained node; its feedback text is built from ``curves`` as the core builds it
    (the programmatic designer reads the curves, as much of them as a request's ``feedback``
    options show)."""
    result = TrainingResult(task=tree.task, reward="program", ok=True, score=score * 1000,
                            scaled_score=score, eval_scores=[score * 1000],
                            curves={k: [tuple(p) for p in v] for k, v in (curves or {}).items()},
                            frames=10_000, wall_time=0.0, seed=0)
    node = Node(
        len(tree),
        parent,
        op,
        thought=proposal.thought,
        code=proposal.code,
        designer_data=copy.deepcopy(proposal.designer_data),
        score=score * 1000,
        scaled_score=score,
        curves=curves or {},
        feedback=build_feedback(result, feedback),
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


def terms_of(item: Node | Proposal) -> list[Term]:
    """The terms a node or proposal stores in ``designer_data["terms"]``, as Term objects."""
    return [Term.from_dict(t) for t in item.designer_data["terms"]]


def stored(terms: list[Term]) -> dict:
    """The ``designer_data`` that holds ``terms``, as the programmatic designer stores it."""
    return {"terms": [t.to_dict() for t in terms]}


def upright_term(**overrides) -> Term:
    """A walker goal term: keep torso_upright near 1 (temperature 0.3)."""
    term = Term("near", "torso_upright", "goal", 1.0, "value", target=1.0, temperature=0.3)
    return dataclasses.replace(term, **overrides)


def speed_term(**overrides) -> Term:
    """A walker goal term: maximize forward_velocity linearly."""
    term = Term("maximize", "forward_velocity", "goal", 1.0, "value", sign=1, transform="linear")
    return dataclasses.replace(term, **overrides)

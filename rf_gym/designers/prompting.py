"""The LLM designer's prompts: one prompt set per profile, rendered into chat messages.

Each set lives in ``prompts/`` (``controlled``: the top folder; ``rf-agent``, ``eureka``,
``revolve``: a folder each) as ``string.Template`` files. A set follows its paper's
official prompts in structure and content, in its own words:

- ``controlled``: one system prompt, one user prompt per operator with each node as a
  "Candidate #id" block (result, thought, code, feedback), the acted-on node first; a
  rejected reply is answered in the same conversation.
- ``rf-agent``: the user prompt is the task, the operator's block and the answer format
  (an idea in braces, then the code). Nodes are numbered "Reward function No.i" blocks
  (idea, code, training result); crossover and different-thought list the partners first and
  the acted-on node last, path reasoning the path oldest first. A failed attempt is answered
  with a fresh prompt showing only the failed code and its error. Self-verify, after
  training, asks how closely the reward would lead to an imagined expert's behaviour.
- ``eureka``: init is the task alone; a mutation is Eureka's reflection, a conversation of
  four messages: system, the task, the parent's whole reply, and its training statistics
  (or its error) with Eureka's fixed advice.
- ``revolve``: the task sits in the system prompt; a parent is its code, its fitness and
  its components' values; mutation changes one single component, crossover combines two
  parents' strongest components.

A paper set's task section shows the state variables as the environment's code (a class
that builds the ``state`` dict, :mod:`~rf_gym.designers.environment_code`), as the papers'
prompts show the task's observation source; the controlled set lists them as a table.
Operators a paper does not have (Eureka and REvolve know init, mutation and, for REvolve,
crossover) use the ``controlled`` prompts, with the set's own task section. The templates
a paper set takes from the controlled set are declared in :data:`BORROWED`; every other
template it is asked for is its own, and a missing file is an error that names it, never a
quiet fallback.
"""

from __future__ import annotations

import functools
import math
import string
from collections.abc import Sequence
from importlib import resources
from typing import TYPE_CHECKING, Any

from rf_gym.designers.base import OPERATOR_NAMES, Attempt, DesignRequest, Proposal
from rf_gym.designers.environment_code import observation_code
from rf_gym.search.node import ROOT
from rf_gym.training.feedback import sample_points, without_tips

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

    from envs import TaskSpec
    from rf_gym.search.tree import Node, SearchTree

Messages = list[dict[str, str]]
CONTROLLED = "controlled"
VARIANT_INSTRUCTIONS = {
    "mechanism": "Change its mechanism: compute some terms in a different way, add a term the "
                 "task needs, or remove a term that does not help.",
    "parameters": "Keep its structure and tune its numbers: the scales and weights of the "
                  "terms and the temperatures of their exponentials, guided by the component "
                  "statistics in the feedback.",
    "open": "Change what the feedback points at: the form of a term, or its scale, weight or "
            "temperature.",
}
VARIANT_INSTRUCTIONS[None] = VARIANT_INSTRUCTIONS["open"]


# ------------------------------------------------------------------ templates
PROMPTS = resources.files("rf_gym.designers").joinpath("prompts")
"""The prompt sets' folder: the controlled set's templates at its top, a folder per paper set."""
BORROWED: dict[str, tuple[str, ...]] = {
    CONTROLLED: (),
    "rf-agent": (),
    "eureka": ("self_verify", "thought_align"),
    "revolve": ("self_verify", "thought_align"),
}
"""Every prompt set, with the templates it takes from the controlled set: Eureka and REvolve
have no self-verify or thought-align, so those features, switched on, speak the controlled
set's prompts."""


class MissingPromptError(FileNotFoundError):
    """A template's file is not where its prompt set keeps it."""


def uses_controlled(name: str, prompt_set: str) -> bool:
    """Template ``name`` of ``prompt_set`` is the controlled set's: the set is the controlled
    one or borrows it (:data:`BORROWED`)."""
    if prompt_set not in BORROWED:
        raise ValueError(f"unknown prompt set {prompt_set!r}; the sets are "
                         f"{', '.join(BORROWED)}")
    return prompt_set == CONTROLLED or name in BORROWED[prompt_set]


@functools.cache
def load_prompt(name: str, prompt_set: str = CONTROLLED) -> string.Template:
    """Template ``name`` of ``prompt_set``, from the controlled set where it borrows it.

    Raises:
        MissingPromptError: the file is not there (its message names the file and the set).
    """
    controlled = uses_controlled(name, prompt_set)
    path = (PROMPTS if controlled else PROMPTS.joinpath(prompt_set)).joinpath(f"{name}.txt")
    if not path.is_file():
        raise MissingPromptError(_missing(name, prompt_set, controlled, path))
    return string.Template(path.read_text(encoding="utf-8"))


def _missing(name: str, prompt_set: str, controlled: bool, path: Traversable) -> str:
    """Which template is missing, of which set, and where its file should be."""
    if prompt_set == CONTROLLED:
        whose = ""
    elif controlled:
        whose = ", which borrows it from the controlled set"
    else:
        borrowed = ", ".join(BORROWED[prompt_set]) or "nothing"
        whose = f", which borrows only {borrowed} from the controlled set"
    return f"no prompt {name!r} in the {prompt_set!r} prompt set{whose}: {path} is missing"


def fill(name: str, prompt_set: str = CONTROLLED, **fields: Any) -> str:
    """Renders template ``name``; every placeholder must be given (``$contract``, the reward
    function's rules, is filled in for every set)."""
    fields.setdefault("contract", load_prompt("contract").template.strip())
    return load_prompt(name, prompt_set).substitute(**fields).strip() + "\n"


def msg(role: str, content: str) -> dict[str, str]:
    return {"role": role, "content": content}


# ------------------------------------------------------------------ node text
def render_task(task: TaskSpec, prompt_set: str = CONTROLLED) -> str:
    """The task section of every prompt of ``prompt_set``: the controlled set's lists the
    state variables as a table; a paper set's shows them as the environment's code, as the
    papers' prompts show the task's observation source (:mod:`environment_code`)."""
    fields = {"task_name": task.name, "task_description": task.description.strip(),
              "action_dim": task.action_dim, "score_name": task.score_name}
    if uses_controlled("task", prompt_set):
        return fill("task", variable_table=task.variable_table(), **fields).strip()
    return fill("task", prompt_set, observation_code=observation_code(task), **fields).strip()


def result_text(node: Node, task: TaskSpec) -> str:
    """How a node did, in one line."""
    if not node.ok:
        return f"failed: {node.error or node.feedback or 'unknown error'}"
    if math.isnan(node.score):
        return "not scored yet"
    return (f"task score {node.scaled_score:.3f} (scaled to [0, 1]; "
            f"{task.score_name} {node.score:.2f})")


def _clip_feedback(text: str, limit: int) -> str:
    text = text.strip() or "(no feedback)"
    if len(text) > limit:
        text = text[:limit].rstrip() + "\n... (feedback truncated)"
    return text


def describe_node(node: Node, task: TaskSpec, *, feedback: bool = True,
                  max_feedback_chars: int = 4000) -> str:
    """A trained node as a controlled-set block: header with its result, thought, code,
    feedback."""
    origin = {"root": ""}.get(node.operator, f" ({node.operator})" if node.parent == ROOT
                              else f" ({node.operator} of #{node.parent})")
    parts = [f"### Candidate #{node.id}{origin}: {result_text(node, task)}",
             f"Design thought: {node.thought.strip() or '(none given)'}",
             f"```python\n{node.code.strip()}\n```"]
    if feedback:
        parts.append(f"Training feedback:\n{_clip_feedback(node.feedback, max_feedback_chars)}")
    return "\n\n".join(parts)


def _candidates(parents: Sequence[Node]) -> list[Node]:
    nodes = [p for p in parents if p.id != ROOT]
    if not nodes:
        raise ValueError("this operator needs at least one candidate node among its parents")
    return nodes


def reply_of(node: Node) -> str:
    """The model's whole reply a node's code came from (as stored by the LLM designer), or
    its thought and code in reply form for a node written otherwise."""
    stored = node.designer_data.get("llm", {}).get("reply")
    if stored:
        return stored
    return f"Thought: {node.thought.strip()}\n\n```python\n{node.code.strip()}\n```"


# ------------------------------------------------------------------ controlled
def render_prompt(request: DesignRequest, tree: SearchTree | None = None, *,
                  max_feedback_chars: int = 4000) -> str:
    """The controlled set's user prompt for ``request.operator``."""
    op, task = request.operator, request.task
    if op not in OPERATOR_NAMES:
        raise ValueError(f"unknown operator {op!r}; expected one of {OPERATOR_NAMES}")
    fields: dict[str, Any] = {"task": render_task(task, request.profile.prompts)}
    if op == "init":
        return fill("init", **fields)

    def block(node: Node, with_feedback: bool = True) -> str:
        return describe_node(node, task, feedback=with_feedback,
                             max_feedback_chars=max_feedback_chars)

    nodes = _candidates(request.parents)
    if op == "mutation":
        instruction = VARIANT_INSTRUCTIONS[request.variant]
        return fill("mutation", parent=block(nodes[0]), variant_instruction=instruction, **fields)
    if op == "crossover":
        return fill("crossover", parents="\n\n".join(map(block, nodes)), count=len(nodes),
                    **fields)
    if op == "path_reasoning":
        path = [block(n, with_feedback=i == 0) for i, n in enumerate(nodes)]
        trend = " -> ".join(_score_word(n) for n in reversed(nodes))
        return fill("path_reasoning", path="\n\n".join(path), trend=trend, **fields)
    avoid = "\n\n".join(block(n, with_feedback=False) for n in nodes)
    return fill("different_thought", avoid=avoid, **fields)


def _score_word(node: Node) -> str:
    return f"#{node.id} {node.scaled_score:.3f}" if node.ok else f"#{node.id} failed"


# ------------------------------------------------------------------ rf-agent
def _rfagent_nodes(request: DesignRequest) -> list[Node]:
    """The nodes in RF-Agent's order: the path oldest first; partners before the acted-on
    node, which comes last."""
    nodes = _candidates(request.parents)
    if request.operator == "path_reasoning":
        return nodes[::-1]
    return [*nodes[1:], nodes[0]]


def _rfagent_user(request: DesignRequest, limit: int) -> str:
    s, op = "rf-agent", request.operator
    block = ""
    if op != "init":
        nodes = _rfagent_nodes(request)
        blocks = "\n\n".join(
            fill("node", s, number=i, thought=n.thought.strip() or "(none given)",
                 code=n.code.strip(), result=_clip_feedback(
                     without_tips(n.feedback) if n.ok else result_text(n, request.task), limit))
            for i, n in enumerate(nodes, start=1))
        name = op if op != "mutation" else (
            "mutation_parameters" if request.variant == "parameters" else "mutation_mechanism")
        block = fill(name, s, nodes=blocks, count=len(nodes), tracked=fill("tracked", s),
                     analysis_tips=fill("analysis_tips", s))
    return fill("user", s, task=render_task(request.task, s), block=block,
                output=fill("output", s))


# ------------------------------------------------------------------ eureka
def _eureka_messages(request: DesignRequest, limit: int) -> Messages:
    s, tips = "eureka", fill("output_tips", "eureka")
    messages = [msg("system", fill("system", s, output_tips=tips)),
                msg("user", fill("user", s, task=render_task(request.task, s)))]
    if request.operator == "init":
        return messages
    parent = _candidates(request.parents)[0]
    if parent.ok:
        feedback = fill("feedback", s, statistics=_clip_feedback(without_tips(
            parent.feedback), limit), code_feedback=fill("code_feedback", s), output_tips=tips)
    else:
        feedback = fill("error", s, error=parent.error or parent.feedback, output_tips=tips)
    return messages + [msg("assistant", reply_of(parent)), msg("user", feedback)]


# ------------------------------------------------------------------ revolve
def _revolve_parent(node: Node) -> str:
    components = [f"{name.split('/', 1)[1]}: [{', '.join(f'{v:.3g}' for v in values)}]"
                  for name, curve in node.curves.items() if name.startswith("component/")
                  for values in [sample_points([p[1] for p in curve])]]
    fitness = f"{node.score:.3g}" if node.ok else f"none ({node.error})"
    return fill("parent", "revolve", code=node.code.strip(), fitness=fitness,
                components="\n".join(components) or "(no component values)")


def _revolve_user(request: DesignRequest) -> str:
    if request.operator == "init":
        return fill("init", "revolve")
    parents = "\n\n".join(_revolve_parent(n) for n in _candidates(request.parents))
    return fill(request.operator, "revolve", parents=parents, output=fill("output", "revolve"))


# ------------------------------------------------------------------ dispatch
def render_messages(request: DesignRequest, tree: SearchTree | None = None, *,
                    max_feedback_chars: int = 4000) -> Messages:
    """The chat messages of ``request``'s first attempt, in its profile's prompt set."""
    s, op = request.profile.prompts, request.operator
    if op not in OPERATOR_NAMES:
        raise ValueError(f"unknown operator {op!r}; expected one of {OPERATOR_NAMES}")
    if s == "rf-agent":
        return [msg("system", fill("system", s)),
                msg("user", _rfagent_user(request, max_feedback_chars))]
    if s == "eureka" and op in ("init", "mutation"):
        return _eureka_messages(request, max_feedback_chars)
    if s == "revolve" and op in ("init", "mutation", "crossover"):
        return [msg("system", fill("system", s, task=render_task(request.task, s))),
                msg("user", _revolve_user(request))]
    return [msg("system", fill("system")),
            msg("user", render_prompt(request, tree, max_feedback_chars=max_feedback_chars))]


def attempt_messages(request: DesignRequest, first: Messages,
                     failed: Sequence[Attempt]) -> Messages:
    """The messages of attempt ``len(failed)``: the first attempt's, or, after failures,
    what the profile's retry policy says (the failed replies and errors in the conversation,
    a fresh prompt to fix the last failed code, or the first messages again)."""
    retry, attempt = request.profile.retry, len(failed)
    if retry.fresh(attempt):
        return list(first)
    if retry.feedback == "fix":
        last = failed[-1]
        s = request.profile.prompts
        return [first[0], msg("user", fill("fix", s, task=render_task(request.task, s),
                                           code=last.code.strip()
                                           or "(no code)", error=last.error,
                                           output=fill("output", request.profile.prompts)))]
    messages = list(first)
    for attempt_failed in failed[retry.since_fresh(attempt):]:
        messages += [msg("assistant", attempt_failed.reply),
                     msg("user", fill("code_error", error=attempt_failed.error))]
    return messages


def render_verify(proposal: Proposal, request: DesignRequest, *,
                  prompt_set: str = CONTROLLED) -> str:
    """The controlled self-verify prompt (a forecast before training), from ``prompt_set``'s
    ``self_verify`` template: the controlled set's, or the one a paper set borrows."""
    nodes = [p for p in request.parents if p.id != ROOT]
    context = ""
    if nodes:
        lines = [f"- #{n.id}: {result_text(n, request.task)}" for n in nodes]
        context = (f"It was made by {request.operator} from these trained candidates:\n"
                   + "\n".join(lines) + "\n")
    return fill("self_verify", prompt_set, task=render_task(request.task, prompt_set),
                thought=proposal.thought.strip() or "(none given)",
                code=proposal.code.strip(), context=context)


def verify_messages(proposal: Proposal, request: DesignRequest,
                    trained: Node | None = None) -> Messages:
    """The self-verify messages: the set's own (RF-Agent's judgement against an imagined
    expert after training), or the controlled forecast where the set borrows it."""
    s = request.profile.prompts
    if not uses_controlled("self_verify", s):
        node_thought = trained.thought if trained is not None else proposal.thought
        return [msg("system", fill("verify_system", s)),
                msg("user", fill("verify", s, task=render_task(request.task, s),
                                 thought=node_thought.strip() or "(none given)",
                                 code=proposal.code.strip()))]
    return [msg("system", fill("system")),
            msg("user", render_verify(proposal, request, prompt_set=s))]


def render_align(node: Node, task: TaskSpec, *, max_feedback_chars: int = 4000,
                 prompt_set: str = CONTROLLED) -> str:
    """The thought-align prompt for a trained node."""
    feedback = node.feedback.strip()[:max_feedback_chars] or "(no feedback)"
    return fill("thought_align", prompt_set, task=render_task(task, prompt_set),
                thought=node.thought.strip() or "(none given)", code=node.code.strip(),
                result=result_text(node, task), feedback=feedback)


def align_messages(node: Node, task: TaskSpec, prompt_set: str, *,
                   max_feedback_chars: int = 4000) -> Messages:
    """The thought-align messages, in ``prompt_set``'s templates."""
    system = fill("system") if uses_controlled("thought_align", prompt_set) \
        else fill("align_system", prompt_set)
    return [msg("system", system),
            msg("user", render_align(node, task, max_feedback_chars=max_feedback_chars,
                                     prompt_set=prompt_set))]

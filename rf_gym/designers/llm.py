"""``LLMDesigner``: reward candidates written by a language model behind a chat backend.

Each operator has a prompt template in ``prompts/`` (``string.Template`` placeholders such as
``$task``, ``$parent``, ``$parents``, ``$path``). A reply's code is validated by the reward
sandbox; a reply without usable code is answered with the error and asked again.
"""

from __future__ import annotations

import collections
import functools
import math
import os
import string
import threading
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rf_gym.designers.backends import ChatBackend, ChatReply, LLMError, OpenAIBackend
from rf_gym.designers.base import OPERATOR_NAMES, Designer, DesignRequest, Proposal, Usage
from rf_gym.designers.replies import extract_code, extract_thought, parse_rating
from rf_gym.seeding import ALIGN_STREAM, derive_seed

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.tree import Node, SearchTree

MODEL_ENV = "RF_GYM_LLM_MODEL"
ROOT_ID = 0
MAX_REPLY_CHARS = 100_000
"""A reply longer than this is refused unread (reward code is a few thousand characters)."""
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
@functools.cache
def load_prompt(name: str) -> string.Template:
    """The prompt template ``prompts/<name>.txt``."""
    text = resources.files("rf_gym.designers").joinpath("prompts", f"{name}.txt").read_text(
        encoding="utf-8")
    return string.Template(text)


def fill(name: str, **fields: Any) -> str:
    """Renders template ``name``; every placeholder must be given."""
    return load_prompt(name).substitute(**fields).strip() + "\n"


def render_task(task: TaskSpec) -> str:
    """The task section shared by every prompt."""
    return fill("task", task_name=task.name, task_description=task.description.strip(),
                variable_table=task.variable_table(), action_dim=task.action_dim,
                score_name=task.score_name).strip()


def result_text(node: Node, task: TaskSpec) -> str:
    """How a node did, in one line."""
    if not node.ok:
        return f"failed: {node.error or node.feedback or 'unknown error'}"
    if math.isnan(node.score):
        return "not scored yet"
    return (f"task score {node.scaled_score:.3f} (scaled to [0, 1]; "
            f"{task.score_name} {node.score:.2f})")


def describe_node(node: Node, task: TaskSpec, *, feedback: bool = True,
                  max_feedback_chars: int = 4000) -> str:
    """A trained node as a prompt block: header with its result, thought, code, feedback."""
    origin = {"root": ""}.get(node.operator, f" ({node.operator})" if node.parent == ROOT_ID
                              else f" ({node.operator} of #{node.parent})")
    parts = [f"### Candidate #{node.id}{origin}: {result_text(node, task)}",
             f"Design thought: {node.thought.strip() or '(none given)'}",
             f"```python\n{node.code.strip()}\n```"]
    if feedback:
        text = node.feedback.strip() or "(no feedback)"
        if len(text) > max_feedback_chars:
            text = text[:max_feedback_chars].rstrip() + "\n... (feedback truncated)"
        parts.append(f"Training feedback:\n{text}")
    return "\n\n".join(parts)


def _candidates(parents: Sequence[Node]) -> list[Node]:
    nodes = [p for p in parents if p.id != ROOT_ID]
    if not nodes:
        raise ValueError("this operator needs at least one candidate node among its parents")
    return nodes


def render_prompt(request: DesignRequest, tree: SearchTree | None = None, *,
                  max_feedback_chars: int = 4000) -> str:
    """The user prompt for ``request.operator`` (the tree is context and may be None)."""
    op, task = request.operator, request.task
    if op not in OPERATOR_NAMES:
        raise ValueError(f"unknown operator {op!r}; expected one of {OPERATOR_NAMES}")
    fields: dict[str, Any] = {"task": render_task(task)}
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


def render_verify(proposal: Proposal, request: DesignRequest) -> str:
    """The self-verify prompt for a proposal made for ``request``."""
    nodes = [p for p in request.parents if p.id != ROOT_ID]
    context = ""
    if nodes:
        lines = [f"- #{n.id}: {result_text(n, request.task)}" for n in nodes]
        context = (f"It was made by {request.operator} from these trained candidates:\n"
                   + "\n".join(lines) + "\n")
    return fill("self_verify", task=render_task(request.task),
                thought=proposal.thought.strip() or "(none given)",
                code=proposal.code.strip(), context=context)


def render_align(node: Node, task: TaskSpec, *, max_feedback_chars: int = 4000) -> str:
    """The thought-align prompt for a trained node."""
    feedback = node.feedback.strip()[:max_feedback_chars] or "(no feedback)"
    return fill("thought_align", task=render_task(task),
                thought=node.thought.strip() or "(none given)", code=node.code.strip(),
                result=result_text(node, task), feedback=feedback)


# ------------------------------------------------------------------ sandbox
def _sandbox() -> tuple[Any, type[Exception]]:
    from rf_gym.reward import RewardCodeError, compile_reward

    return compile_reward, RewardCodeError


def validate(code: str, task: TaskSpec) -> str | None:
    """The sandbox's complaint about ``code`` (with its line), or None if it compiles."""
    compile_reward, reward_code_error = _sandbox()
    try:
        compile_reward(code, task)
    except reward_code_error as exc:
        return str(exc)
    return None


# ------------------------------------------------------------------ designer
class LLMDesigner(Designer):
    """Reward candidates from a language model on any OpenAI-compatible endpoint.

    Args:
        base_url: Chat endpoint (default ``OPENAI_BASE_URL``, else OpenAI).
        model: Model name (default ``RF_GYM_LLM_MODEL``, else the backend's model).
        api_key: Key (default ``OPENAI_API_KEY``; a local server needs none).
        temperature: Sampling temperature of design calls.
        max_retries: Extra replies asked for when a reply has no usable code (the error is
            sent back each time), so at most ``1 + max_retries`` design calls per proposal.
        cache_dir: Folder of the response cache (exact replays cost nothing), or None.
        prices: Model → (USD per 1M prompt tokens, per 1M completion tokens).
        backend: A ready :class:`ChatBackend`; the endpoint arguments are then ignored.
        request_timeout: Seconds per HTTP request.
        max_tokens: Completion token limit per call, or None for the server's.
        http_attempts: HTTP requests per call, first try included (timeouts, 429, 5xx).
        backoff_base: First wait between HTTP retries, in seconds (doubles each retry).
        aux_temperature: Temperature of self-verify and thought-align calls.
        send_seed: Send ``seed=request.seed`` with each call (it is in the cache key anyway).
        max_feedback_chars: Feedback longer than this is truncated in prompts.

    Raises:
        ValueError: If no model is named, or neither a key nor a base URL is available.
        LLMError: From :meth:`propose` etc. only for configuration errors (HTTP 401, 403, 404);
            other call failures become a failed proposal.
    """

    name = "llm"

    def __init__(self, base_url: str | None = None, model: str | None = None,
                 api_key: str | None = None, *, temperature: float | None = 1.0,
                 max_retries: int = 3, cache_dir: str | Path | None = None,
                 prices: dict[str, tuple[float, float]] | None = None,
                 backend: ChatBackend | None = None, request_timeout: float = 120.0,
                 max_tokens: int | None = None, http_attempts: int = 5,
                 backoff_base: float = 1.0, aux_temperature: float | None = 0.0,
                 send_seed: bool = True, max_feedback_chars: int = 4000) -> None:
        self.model = model or os.environ.get(MODEL_ENV) or getattr(backend, "model", None)
        if not self.model:
            raise ValueError(f"LLM designer: no model; pass model= (--llm-model) or set "
                             f"{MODEL_ENV}")
        self.backend = backend or OpenAIBackend(
            base_url, api_key, model=self.model, timeout=request_timeout,
            max_attempts=http_attempts, backoff_base=backoff_base, cache_dir=cache_dir,
            prices=prices)
        self.temperature, self.aux_temperature = temperature, aux_temperature
        self.max_retries, self.max_tokens = max(0, max_retries), max_tokens
        self.send_seed, self.max_feedback_chars = send_seed, max_feedback_chars
        self.total_usage = Usage()
        self._lock = threading.Lock()
        self._ledger: collections.Counter[str] = collections.Counter()

    # -------------------------------------------------------------- operators
    def propose(self, request: DesignRequest, tree: SearchTree) -> Proposal:
        prompt = render_prompt(request, tree, max_feedback_chars=self.max_feedback_chars)
        messages = [_msg("system", fill("system")), _msg("user", prompt)]
        usage, thought, code, error = Usage(), "", "", "no reply"
        for attempt in range(1, self.max_retries + 2):
            try:
                reply = self._chat(messages, request.seed, self.temperature)
            except LLMError as exc:
                _reraise_fatal(exc)
                return self._failed(thought, code, usage, attempt - 1, str(exc))
            usage = usage + reply.usage
            thought, code, error = self._read(reply.text, request.task)
            if error is None:
                return Proposal(thought, code, usage, designer_data=self._meta(attempt))
            if not self._oversized(reply.text):
                self._ledger["empty_reply" if not reply.text.strip() else "unusable_reply"] += 1
            messages += [_msg("assistant", _clip(reply.text)),
                         _msg("user", fill("code_error", error=error))]
        return self._failed(thought, code, usage, self.max_retries + 1,
                            f"no usable reward code after {self.max_retries + 1} replies; "
                            f"last problem: {error}")

    def verify(self, proposal: Proposal, request: DesignRequest,
               tree: SearchTree) -> tuple[float, Usage]:
        if proposal.error is not None or not proposal.code:
            return -1.0, Usage()
        try:
            reply = self._ask(render_verify(proposal, request), request.seed)
        except LLMError as exc:
            _reraise_fatal(exc)
            return 0.0, Usage()
        if self._oversized(reply.text):
            return 0.0, reply.usage
        return parse_rating(reply.text), reply.usage

    def align(self, node: Node, task: TaskSpec, tree: SearchTree) -> tuple[str, Usage]:
        if not node.ok or not node.code:
            return node.thought, Usage()
        prompt = render_align(node, task, max_feedback_chars=self.max_feedback_chars)
        try:
            reply = self._ask(prompt, derive_seed(node.seed, node.id, ALIGN_STREAM))
        except LLMError as exc:
            _reraise_fatal(exc)
            return node.thought, Usage()
        if self._oversized(reply.text):
            return node.thought, reply.usage
        return extract_thought(reply.text) or node.thought, reply.usage

    def _oversized(self, text: str) -> bool:
        """Counts and refuses a reply longer than :data:`MAX_REPLY_CHARS`."""
        if len(text) <= MAX_REPLY_CHARS:
            return False
        self._ledger["oversized_reply"] += 1
        return True

    # -------------------------------------------------------------- helpers
    @property
    def ledger(self) -> collections.Counter[str]:
        """Every failure of this designer's calls, by kind: the backend's transport
        failures (``timeout``, ``http_429``, ...) and replies without usable code
        (``empty_reply``, ``oversized_reply``, ``unusable_reply``), and calls that failed
        for good (``failed_call``)."""
        return self._ledger + getattr(self.backend, "ledger", collections.Counter())

    def _read(self, text: str, task: TaskSpec) -> tuple[str, str, str | None]:
        if len(text) > MAX_REPLY_CHARS:
            return "", "", (f"the reply was {len(text):,} characters long (limit "
                            f"{MAX_REPLY_CHARS:,}); answer with one short thought and one code "
                            "block")
        code = extract_code(text)
        thought = extract_thought(text)
        if code is None:
            return thought, "", ("the reply has no Python code block defining "
                                 "compute_reward(state, action)")
        return thought, code, validate(code, task)

    def _ask(self, prompt: str, seed: int) -> ChatReply:
        messages = [_msg("system", fill("system")), _msg("user", prompt)]
        return self._chat(messages, seed, self.aux_temperature)

    def _chat(self, messages: Sequence[dict[str, str]], seed: int,
              temperature: float | None) -> ChatReply:
        try:
            reply = self.backend.complete(
                messages, model=self.model, temperature=temperature,
                max_tokens=self.max_tokens, seed=seed if self.send_seed else None)
        except LLMError:
            self._ledger["failed_call"] += 1  # for good: the backend's retries ran out
            raise
        with self._lock:
            self.total_usage = self.total_usage + reply.usage
        return reply

    def _meta(self, replies: int) -> dict[str, Any]:
        return {"llm": {"model": self.model, "replies": replies}}

    def _failed(self, thought: str, code: str, usage: Usage, replies: int,
                error: str) -> Proposal:
        return Proposal(thought, code, usage, designer_data=self._meta(replies), error=error)

    def __repr__(self) -> str:
        return f"LLMDesigner(model={self.model!r}, backend={self.backend!r})"


def _clip(text: str, keep: int = 2000) -> str:
    """A reply as it is sent back with the error: an oversized one cut to its start."""
    if len(text) <= MAX_REPLY_CHARS:
        return text
    return text[:keep] + f"\n[... {len(text) - keep:,} more characters cut]"


def _msg(role: str, content: str) -> dict[str, str]:
    return {"role": role, "content": content}


def _reraise_fatal(exc: LLMError) -> None:
    if exc.fatal:
        raise exc

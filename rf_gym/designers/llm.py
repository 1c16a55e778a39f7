"""``LLMDesigner``: reward candidates written by a language model behind a chat backend.

The prompts are the search profile's prompt set (:mod:`rf_gym.designers.prompting`). A
reply's code is validated by the reward sandbox; a reply without usable code is a failed
attempt, and the profile's retry policy says whether and how the model is asked again.
"""

from __future__ import annotations

import collections
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rf_gym.designers import prompting
from rf_gym.designers.backends import ChatBackend, ChatReply, LLMError, OpenAIBackend
from rf_gym.designers.base import Attempt, Designer, DesignRequest, Proposal, Usage
from rf_gym.designers.replies import extract_code, extract_thought, parse_rating
from rf_gym.search.seeding import ALIGN_STREAM, RETRY_STREAM, derive_seed

if TYPE_CHECKING:
    from envs import TaskSpec
    from rf_gym.search.tree import Node, SearchTree

MODEL_ENV = "RF_GYM_LLM_MODEL"
MAX_REPLY_CHARS = 100_000
"""A reply longer than this is refused unread (reward code is a few thousand characters)."""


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
                 cache_dir: str | Path | None = None,
                 prices: dict[str, tuple[float, float]] | None = None,
                 backend: ChatBackend | None = None, request_timeout: float = 120.0,
                 max_tokens: int | None = None, http_attempts: int = 5,
                 backoff_base: float = 1.0, aux_temperature: float | None = 0.0,
                 send_seed: bool = True, max_feedback_chars: int = 4000) -> None:
        self.model = model or os.environ.get(MODEL_ENV) or getattr(backend, "model", None)
        if not self.model:
            raise ValueError(f"LLM designer: no model; pass model= (--llm.model) or set "
                             f"{MODEL_ENV}")
        self.backend = backend or OpenAIBackend(
            base_url, api_key, model=self.model, timeout=request_timeout,
            max_attempts=http_attempts, backoff_base=backoff_base, cache_dir=cache_dir,
            prices=prices)
        self.temperature, self.aux_temperature = temperature, aux_temperature
        self.max_tokens = max_tokens
        self.send_seed, self.max_feedback_chars = send_seed, max_feedback_chars
        self.total_usage = Usage()
        self._lock = threading.Lock()
        self._ledger: collections.Counter[str] = collections.Counter()

    # -------------------------------------------------------------- operators
    def propose(self, request: DesignRequest, tree: SearchTree) -> Proposal:
        """A reply with usable code, asking again after each unusable one while the
        profile's retry policy allows (the messages of each attempt are the policy's)."""
        first = prompting.render_messages(request, tree,
                                          max_feedback_chars=self.max_feedback_chars)
        failed = list(request.failed)
        usage, thought, code, error = Usage(), "", "", "no reply"
        retry = request.profile.retry
        for attempt in range(request.attempt, max(retry.attempts, request.attempt + 1)):
            messages = prompting.attempt_messages(request, first, failed)
            try:
                reply = self._chat(messages, self._seed(request, attempt), self.temperature)
            except LLMError as exc:
                _reraise_fatal(exc)
                return self._failed(request, thought, code, usage, failed, str(exc))
            usage = usage + reply.usage
            thought, code, error = self._read(reply.text, request.task)
            if error is None:
                return Proposal(thought, code, usage, designer_data=self._meta(
                    attempt + 1 - request.attempt, reply.text), reply=reply.text,
                    attempts=attempt + 1 - request.attempt,
                    failed=tuple(failed[request.attempt:]))
            if not self._oversized(reply.text):
                self._ledger["empty_reply" if not reply.text.strip() else "unusable_reply"] += 1
            failed.append(Attempt(_clip(reply.text), code, error))
        replies = len(failed) - request.attempt
        return self._failed(request, thought, code, usage, failed,
                            f"no usable reward code after {len(failed)} "
                            f"{'attempt' if len(failed) == 1 else 'attempts'}; last problem: "
                            f"{error}", replies)

    def verify(self, proposal: Proposal, request: DesignRequest, tree: SearchTree,
               trained: Node | None = None) -> tuple[float, Usage]:
        if proposal.error is not None or not proposal.code:
            return -1.0, Usage()
        try:
            reply = self._chat(prompting.verify_messages(proposal, request, trained),
                               request.seed, self.aux_temperature)
        except LLMError as exc:
            _reraise_fatal(exc)
            return 0.0, Usage()
        if self._oversized(reply.text):
            return 0.0, reply.usage
        return parse_rating(reply.text), reply.usage

    def align(self, node: Node, task: TaskSpec, tree: SearchTree,
              request: DesignRequest | None = None) -> tuple[str, Usage]:
        if not node.ok or not node.code:
            return node.thought, Usage()
        prompt_set = request.profile.prompts if request is not None else prompting.CONTROLLED
        messages = prompting.align_messages(node, task, prompt_set,
                                            max_feedback_chars=self.max_feedback_chars)
        try:
            reply = self._chat(messages, derive_seed(node.seed, node.id, ALIGN_STREAM),
                               self.aux_temperature)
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
        failures and malformed responses (``timeout``, ``http_429``, ``malformed``, ...),
        replies without usable code (``empty_reply``, ``oversized_reply``,
        ``unusable_reply``), and calls that failed for good (``failed_call``)."""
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

    @staticmethod
    def _seed(request: DesignRequest, attempt: int) -> int:
        """The sampling seed of an attempt: the request's, or for an attempt that sends the
        first messages again (a blind retry, a restart) one of its own."""
        if attempt == 0 or not request.profile.retry.fresh(attempt):
            return request.seed
        return derive_seed(request.seed, attempt, RETRY_STREAM)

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

    def _meta(self, replies: int, reply: str = "") -> dict[str, Any]:
        return {"llm": {"model": self.model, "replies": replies, "reply": reply}}

    def _failed(self, request: DesignRequest, thought: str, code: str, usage: Usage,
                failed: list[Attempt], error: str, replies: int | None = None) -> Proposal:
        replies = len(failed) - request.attempt if replies is None else replies
        return Proposal(thought, code, usage, designer_data=self._meta(replies), error=error,
                        attempts=max(replies, 1), failed=tuple(failed[request.attempt:]))

    def __repr__(self) -> str:
        return f"LLMDesigner(model={self.model!r}, backend={self.backend!r})"


def _clip(text: str, keep: int = 2000) -> str:
    """A reply as it is sent back with the error: an oversized one cut to its start."""
    if len(text) <= MAX_REPLY_CHARS:
        return text
    return text[:keep] + f"\n[... {len(text) - keep:,} more characters cut]"


def _reraise_fatal(exc: LLMError) -> None:
    if exc.fatal:
        raise exc

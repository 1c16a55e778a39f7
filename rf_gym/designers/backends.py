"""Chat backends: the one door to HTTP/LLM client code (the OpenAI SDK lives only here).

:class:`ChatBackend` is the small interface designers talk to: ``complete(messages,
**params) -> ChatReply``. :class:`OpenAIBackend` speaks to any OpenAI-compatible
chat-completions endpoint (OpenAI, vLLM, Ollama, llama.cpp, ...) with its own retry loop, a
response cache for exact replays, and token and cost accounting. The ``openai`` package is
imported when a backend is built, not when this module is. A response body is read as plain
JSON by :func:`~rf_gym.designers.replies.read_completion`, so a server's wrongly typed field
is a counted failure rather than whatever the SDK's models would make of it.
"""

from __future__ import annotations

import abc
import collections
import dataclasses
import email.utils
import hashlib
import json
import os
import random
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import urlparse

from rf_gym.designers.base import Usage
from rf_gym.designers.replies import MalformedReply, is_token_count, read_completion

Message = Mapping[str, str]
"""One chat message: ``{"role": "system" | "user" | "assistant", "content": "..."}``."""

DEFAULT_PRICES: dict[str, tuple[float, float]] = {
    "gpt-4o": (2.50, 10.00),
    "gpt-4o-mini": (0.15, 0.60),
    "gpt-4.1": (2.00, 8.00),
    "gpt-4.1-mini": (0.40, 1.60),
    "gpt-4.1-nano": (0.10, 0.40),
    "gpt-4-turbo": (10.00, 30.00),
    "gpt-4": (30.00, 60.00),
    "gpt-3.5-turbo": (0.50, 1.50),
    "o3-mini": (1.10, 4.40),
    "o4-mini": (1.10, 4.40),
}
"""USD per 1M (prompt, completion) tokens. Models not listed (local ones) cost 0."""

CACHE_FILE = "chat_cache.jsonl"
NO_KEY = "not-needed"
OPENAI_HOST = "api.openai.com"
RETRY_STATUS = frozenset({408, 409, 429})
FATAL_STATUS = frozenset({401, 403, 404})


@dataclasses.dataclass(frozen=True)
class ChatReply:
    """One chat completion.

    Attributes:
        text: The first choice's message content ("" if the server sent none).
        usage: Tokens and cost of this call (cost 0 when served from the cache).
        cached: True when the reply came from the response cache.
        texts: Every choice's content, for requests with ``n > 1``.
    """

    text: str
    usage: Usage
    cached: bool = False
    texts: tuple[str, ...] = ()


class LLMError(RuntimeError):
    """A chat request failed for good (after the retries, or at once when not retryable).

    Attributes:
        status: HTTP status of the last failure, or None (timeout, connection error).
        attempts: Requests made.
        kind: The last failure's entry in the backend's ledger (``http_500``, ``malformed``,
            ...), or None.
    """

    def __init__(self, message: str, status: int | None = None, attempts: int = 1,
                 kind: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.attempts = attempts
        self.kind = kind

    @property
    def fatal(self) -> bool:
        """True for configuration errors (bad key, no permission, unknown model or URL)."""
        return self.status in FATAL_STATUS


class ChatBackend(abc.ABC):
    """Answers chat requests. Subclasses implement :meth:`complete`.

    Attributes:
        model: Model used when a request names none (may be None).
    """

    model: str | None = None

    @abc.abstractmethod
    def complete(self, messages: Sequence[Message], **params: Any) -> ChatReply:
        """Returns the reply to ``messages``.

        Args:
            messages: The conversation so far.
            **params: Chat-completions parameters (``model``, ``temperature``,
                ``max_tokens``, ``seed``, ``n``, ...); None values are left out.
        """

    def __repr__(self) -> str:
        return f"{type(self).__name__}(model={self.model!r})"


# ------------------------------------------------------------------ prices and keys
def price_of(model: str, prices: Mapping[str, tuple[float, float]]) -> tuple[float, float]:
    """The (prompt, completion) USD per 1M tokens of ``model``: exact name, else the longest
    listed name it extends with a ``-suffix`` (``gpt-4o-2024-08-06`` → ``gpt-4o``), else 0."""
    if model in prices:
        return prices[model]
    stems = [name for name in prices if model.startswith(name + "-")]
    return prices[max(stems, key=len)] if stems else (0.0, 0.0)


def cost_of(model: str, prompt_tokens: int, completion_tokens: int,
            prices: Mapping[str, tuple[float, float]]) -> float:
    """USD cost of one call."""
    per_prompt, per_completion = price_of(model, prices)
    return (prompt_tokens * per_prompt + completion_tokens * per_completion) / 1e6


def resolve_endpoint(base_url: str | None, api_key: str | None) -> tuple[str | None, str]:
    """Base URL and key from the arguments or ``OPENAI_BASE_URL`` / ``OPENAI_API_KEY``.

    A non-OpenAI host (a local server) needs no key and gets a placeholder.

    Raises:
        ValueError: If there is neither a key nor a base URL, or OpenAI's host has no key.
    """
    base_url = base_url or os.environ.get("OPENAI_BASE_URL") or None
    api_key = api_key or os.environ.get("OPENAI_API_KEY") or None
    if api_key:
        return base_url, api_key
    if base_url is None:
        raise ValueError("LLM designer: no API key and no base URL; set OPENAI_API_KEY for "
                         "OpenAI, or point --llm.base-url (OPENAI_BASE_URL) at a local server")
    if (urlparse(base_url).hostname or "").endswith(OPENAI_HOST):
        raise ValueError(f"LLM designer: {base_url} needs an API key; set OPENAI_API_KEY")
    return base_url, NO_KEY


# ------------------------------------------------------------------ response cache
def cache_key(request: Mapping[str, Any]) -> str:
    """SHA-256 of the request as canonical JSON (sorted keys, no whitespace)."""
    text = json.dumps(request, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


class ResponseCache:
    """Replies by request, in a JSON-lines file (one record a line, appended as it goes).

    Each record holds ``key``, the ``request``, the reply ``texts`` and the recorded
    ``prompt_tokens`` / ``completion_tokens``. A torn last line (a killed run) is skipped.

    Args:
        cache_dir: Folder of the cache file (created if missing).
    """

    def __init__(self, cache_dir: str | Path) -> None:
        self.path = Path(cache_dir) / CACHE_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._records: dict[str, dict[str, Any]] = {}
        if self.path.is_file():
            self._load()

    def _load(self) -> None:
        with self.path.open(encoding="utf-8") as lines:
            for line in lines:
                try:
                    record = json.loads(line)
                except (ValueError, RecursionError):
                    continue
                if _replayable(record):
                    self._records[record["key"]] = record

    def get(self, key: str) -> dict[str, Any] | None:
        with self._lock:
            return self._records.get(key)

    def put(self, key: str, request: Mapping[str, Any], texts: Sequence[str],
            prompt_tokens: int, completion_tokens: int) -> None:
        record = {"key": key, "request": request, "texts": list(texts),
                  "prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens}
        line = json.dumps(record, sort_keys=True, ensure_ascii=False) + "\n"
        with self._lock:
            self._records[key] = record
            with self.path.open("a", encoding="utf-8") as out:
                out.write(line)

    def __len__(self) -> int:
        return len(self._records)


def _replayable(record: Any) -> bool:
    """True for a cache record that :meth:`OpenAIBackend._replay` can read."""
    if not isinstance(record, dict) or not isinstance(record.get("key"), str):
        return False
    texts = record.get("texts")
    return (isinstance(texts, list) and all(isinstance(text, str) for text in texts)
            and is_token_count(record.get("prompt_tokens"))
            and is_token_count(record.get("completion_tokens")))


# ------------------------------------------------------------------ OpenAI backend
class OpenAIBackend(ChatBackend):
    """An OpenAI-compatible chat-completions endpoint, with retries, a cache and accounting.

    Timeouts, connection errors, 408, 409, 429, 5xx and malformed replies (a 200 whose body
    :func:`~rf_gym.designers.replies.read_completion` refuses: not JSON, no choice, a wrongly
    typed field) are retried up to ``max_attempts`` requests in all, waiting ``backoff_base *
    2**i`` seconds (capped at ``backoff_max``, plus up to ``jitter`` of it at random), or the
    server's ``Retry-After`` when it sends one (capped at ``retry_after_max``). Other errors
    raise at once. Whatever the server sends, :meth:`complete` fails only with
    :class:`LLMError`.

    Args:
        base_url: Endpoint, e.g. ``http://localhost:8000/v1`` (default ``OPENAI_BASE_URL``,
            else OpenAI's).
        api_key: Key (default ``OPENAI_API_KEY``; not needed for a non-OpenAI host).
        model: Model for requests that name none.
        timeout: Seconds per HTTP request.
        max_attempts: Requests per call, first try included.
        backoff_base: First retry wait in seconds (doubles each retry).
        backoff_max: Longest computed wait.
        retry_after_max: Longest wait a server's ``Retry-After`` may ask for.
        jitter: Random extra wait, as a fraction of the computed wait.
        cache_dir: Folder for the response cache, or None for no cache.
        prices: Model → (USD per 1M prompt tokens, per 1M completion tokens); default
            :data:`DEFAULT_PRICES`.

    Attributes:
        ledger: Every failure seen, by kind: ``timeout``, ``connection`` (refused, reset, a
            body cut short), ``http_<status>``, ``empty_choices`` (a 200 without a choice)
            and ``malformed`` (any other 200 that is not a chat completion), retried or not.

    Raises:
        ValueError: If neither a key nor a base URL is given (see :func:`resolve_endpoint`).
    """

    def __init__(self, base_url: str | None = None, api_key: str | None = None, *,
                 model: str | None = None, timeout: float = 120.0, max_attempts: int = 5,
                 backoff_base: float = 1.0, backoff_max: float = 30.0,
                 retry_after_max: float = 60.0, jitter: float = 0.1,
                 cache_dir: str | Path | None = None,
                 prices: Mapping[str, tuple[float, float]] | None = None) -> None:
        import openai  # the one place the SDK is imported

        self.base_url, key = resolve_endpoint(base_url, api_key)
        self.model = model
        self.max_attempts = max(1, max_attempts)
        self.backoff_base, self.backoff_max = backoff_base, backoff_max
        self.retry_after_max, self.jitter = retry_after_max, jitter
        self.prices = dict(DEFAULT_PRICES if prices is None else prices)
        self.cache = None if cache_dir is None else ResponseCache(cache_dir)
        self._openai = openai
        self._client = openai.OpenAI(base_url=self.base_url, api_key=key, timeout=timeout,
                                     max_retries=0)
        self._rng = random.Random()
        self.ledger: collections.Counter[str] = collections.Counter()

    def complete(self, messages: Sequence[Message], **params: Any) -> ChatReply:
        request = self._request(messages, params)
        key = cache_key(request)
        record = None if self.cache is None else self.cache.get(key)
        if record is not None:
            return self._replay(record)
        texts, prompt, completion = self._send(request)
        usage = Usage(prompt, completion,
                      cost_of(request["model"], prompt, completion, self.prices), calls=1)
        if self.cache is not None:
            self.cache.put(key, request, texts, prompt, completion)
        return ChatReply(texts[0], usage, cached=False, texts=texts)

    def _request(self, messages: Sequence[Message], params: Mapping[str, Any]) -> dict[str, Any]:
        request = {k: v for k, v in params.items() if v is not None}
        request.setdefault("model", self.model)
        if not request["model"]:
            raise ValueError("chat request names no model and the backend has none")
        request["messages"] = [{"role": m["role"], "content": m["content"]} for m in messages]
        return request

    def _replay(self, record: Mapping[str, Any]) -> ChatReply:
        texts = tuple(record["texts"]) or ("",)
        usage = Usage(int(record["prompt_tokens"]), int(record["completion_tokens"]), 0.0,
                      calls=1, cached_calls=1)
        return ChatReply(texts[0], usage, cached=True, texts=texts)

    # -------------------------------------------------------------- retry loop
    def _send(self, request: Mapping[str, Any]) -> tuple[tuple[str, ...], int, int]:
        """The texts and token counts of the first well-formed reply."""
        for attempt in range(self.max_attempts):
            try:
                return read_completion(self._post(request))
            except (self._openai.OpenAIError, MalformedReply) as exc:
                fault = self._fault(exc)
                self.ledger[fault.kind] += 1
                if not fault.retryable or attempt + 1 == self.max_attempts:
                    raise self._failure(exc, fault, attempt + 1) from exc
                time.sleep(self._wait(attempt, fault.retry_after))
        raise AssertionError("unreachable")  # pragma: no cover

    def _post(self, request: Mapping[str, Any]) -> Any:
        """The decoded JSON body of one request's 200 response."""
        raw = self._client.chat.completions.with_raw_response.create(**request)
        try:
            return json.loads(raw.http_response.content)
        except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
            raise MalformedReply(f"the body is not JSON ({exc})") from exc

    def _fault(self, exc: Exception) -> _Fault:
        if isinstance(exc, MalformedReply):
            return _Fault(exc.kind, 200, True, None)
        status = _status(exc)
        return _Fault(_failure_kind(exc, status, self._openai), status,
                      _retryable(exc, status, self._openai), _retry_after(exc))

    def _wait(self, attempt: int, retry_after: float | None) -> float:
        if retry_after is not None:
            return min(max(retry_after, 0.0), self.retry_after_max)
        wait = min(self.backoff_base * 2**attempt, self.backoff_max)
        return wait * (1.0 + self.jitter * self._rng.random())

    def _failure(self, exc: Exception, fault: _Fault, attempts: int) -> LLMError:
        if isinstance(exc, MalformedReply):
            what = "malformed reply"
        else:
            what = f"HTTP {fault.status}" if fault.status is not None else type(exc).__name__
        tail = f" after {attempts} attempts" if fault.retryable else ""
        return LLMError(f"chat request to {self.base_url or 'OpenAI'} failed{tail}: {what}: "
                        f"{exc}", status=fault.status, attempts=attempts, kind=fault.kind)

    def __repr__(self) -> str:
        return f"OpenAIBackend(base_url={self.base_url!r}, model={self.model!r})"


class _Fault(NamedTuple):
    """How one failed request counts: its ledger kind, its HTTP status, whether it is
    retried, and the wait the server asked for."""

    kind: str
    status: int | None
    retryable: bool
    retry_after: float | None


def _status(exc: Exception) -> int | None:
    status = getattr(exc, "status_code", None)
    return status if isinstance(status, int) else None


def _failure_kind(exc: Exception, status: int | None, openai: Any) -> str:
    if status is not None:
        return f"http_{status}"
    if isinstance(exc, openai.APITimeoutError):
        return "timeout"
    if isinstance(exc, openai.APIConnectionError):
        return "connection"
    return type(exc).__name__


def _retryable(exc: Exception, status: int | None, openai: Any) -> bool:
    if isinstance(exc, openai.APIConnectionError):  # timeouts included
        return True
    return status is not None and (status in RETRY_STATUS or status >= 500)


def _retry_after(exc: Exception) -> float | None:
    """Seconds from ``retry-after-ms`` or ``Retry-After`` (seconds or an HTTP date)."""
    headers = getattr(getattr(exc, "response", None), "headers", None)
    if headers is None:
        return None
    try:
        if headers.get("retry-after-ms") is not None:
            return float(headers["retry-after-ms"]) / 1000.0
        value = headers.get("retry-after")
        if value is None:
            return None
        try:
            return float(value)
        except ValueError:
            when = email.utils.parsedate_to_datetime(value)
            return when.timestamp() - time.time()
    except (TypeError, ValueError, OverflowError):
        return None

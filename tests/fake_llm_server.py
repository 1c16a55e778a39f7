"""A real loopback HTTP server that speaks OpenAI chat completions, with scripted replies.

Tests queue behaviours (:class:`Reply`, :class:`Status`, :class:`Slow`, :class:`Broken`,
:class:`Raw`); each request takes the next one, or the default responder's reply when the
queue is empty. Every request body is recorded, so tests can count what reached the server::

    with FakeLLMServer() as server:
        server.push(Status(429, {"Retry-After": "0"}), Reply(GOOD_REPLY))
        designer = LLMDesigner(base_url=server.base_url, model="fake-model")
        ...
        assert server.request_count == 2
"""

from __future__ import annotations

import collections
import dataclasses
import json
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

GOOD_CODE = '''import torch


def compute_reward(state, action):
    upright_temperature = 0.5
    upright = torch.exp((state["pole_angle_cos"] - 1.0) / upright_temperature)
    centered = torch.exp(-state["cart_position"].abs())
    effort = 0.01 * (action ** 2).sum(dim=-1)
    reward = upright * centered - effort
    return reward, {"upright": upright, "centered": centered, "effort": effort}
'''

GOOD_THOUGHT = ("Reward keeping the pole upright with a soft exponential, scaled by how "
                "centred the cart is, and charge a little for effort.")

GOOD_REPLY = f"Thought: {GOOD_THOUGHT}\n\n```python\n{GOOD_CODE}```\n"

NO_CODE_REPLY = "Thought: I would reward the pole being upright, but I forgot the code."

SYNTAX_ERROR_REPLY = ("Thought: broken.\n\n```python\ndef compute_reward(state, action):\n"
                      "    reward = (state['cart_position']\n    return reward, {}\n```\n")

FORBIDDEN_REPLY = ("Thought: sneaky.\n\n```python\nimport os\n\ndef compute_reward(state, "
                   "action):\n    os.system('true')\n    r = state['cart_position']\n"
                   "    return r, {'r': r}\n```\n")


@dataclasses.dataclass
class Reply:
    """A 200 response whose message content is ``text``.

    Token counts default to about a quarter of the characters sent and received.
    """

    text: str
    prompt_tokens: int | None = None
    completion_tokens: int | None = None


@dataclasses.dataclass
class Status:
    """An error response: ``status`` with JSON error body and extra headers."""

    status: int
    headers: dict[str, str] = dataclasses.field(default_factory=dict)
    message: str = "scripted error"


@dataclasses.dataclass
class Slow:
    """Waits ``seconds`` (longer than the client's timeout), then sends ``then``."""

    seconds: float
    then: Reply = dataclasses.field(default_factory=lambda: Reply(GOOD_REPLY))


@dataclasses.dataclass
class Broken:
    """A 200 response that is not a usable completion.

    ``kind``: ``"truncated"`` (the JSON body cut in half), ``"empty_choices"`` (valid JSON,
    ``choices: []``), ``"huge"`` (a reply of ``size`` characters with no code in it) or
    ``"stall"`` (headers and half the body, then silence for ``seconds``).
    """

    kind: str
    size: int = 1_000_000
    seconds: float = 30.0

    def __post_init__(self) -> None:
        if self.kind not in ("truncated", "empty_choices", "huge", "stall"):
            raise ValueError(f"unknown Broken kind {self.kind!r}")


@dataclasses.dataclass
class Raw:
    """A 200 response with ``body`` as it stands: ``bytes`` are sent unchanged, anything else
    as JSON. :func:`completion_body` gives a well-formed body to spoil field by field."""

    body: Any


Behaviour = Reply | Status | Slow | Broken | Raw
Responder = Callable[[dict[str, Any]], Behaviour]


def default_responder(body: dict[str, Any]) -> Behaviour:
    """A good reward reply, or a rating / a thought for verify and align prompts."""
    last = body["messages"][-1]["content"]
    if "Rating:" in last:
        return Reply("Looks sensible.\nRating: 0.5")
    if "e.g. [0.4]" in last:  # RF-Agent's self-verify
        return Reply("An expert swings the pole up, then balances it; this reward fits.\n[0.3]")
    if "Rewrite the design thought" in last or "Describe the reward function anew" in last:
        return Reply("Thought: Aligned thought: upright times centred, minus effort.")
    return Reply(GOOD_REPLY)


class FakeLLMServer:
    """OpenAI-compatible ``POST /v1/chat/completions`` on ``127.0.0.1`` (an ephemeral port).

    Args:
        responder: Picks the behaviour for a request when the queue is empty.

    Attributes:
        requests: Every request body received, in order (slow ones included).
        responses: ``(text, prompt_tokens, completion_tokens)`` of every 200 sent.
    """

    def __init__(self, responder: Responder = default_responder) -> None:
        self.responder = responder
        self.requests: list[dict[str, Any]] = []
        self.responses: list[tuple[str, int, int]] = []
        self._queue: collections.deque[Behaviour] = collections.deque()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler_for(self))
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(0.02,),
                                        daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"

    @property
    def request_count(self) -> int:
        with self._lock:
            return len(self.requests)

    def push(self, *behaviours: Behaviour) -> None:
        """Queues behaviours for the next requests."""
        with self._lock:
            self._queue.extend(behaviours)

    def last_user_message(self, index: int = -1) -> str:
        """The last message of request ``index``."""
        return self.requests[index]["messages"][-1]["content"]

    def start(self) -> FakeLLMServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)

    def __enter__(self) -> FakeLLMServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _next(self, body: dict[str, Any]) -> Behaviour:
        with self._lock:
            self.requests.append(body)
            if self._queue:
                return self._queue.popleft()
        return self.responder(body)


def _handler_for(server: FakeLLMServer) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
            if self.path.rstrip("/") != "/v1/chat/completions":
                self._send(404, {"error": {"message": f"no route {self.path}"}})
                return
            length = int(self.headers.get("Content-Length", 0))
            body = json.loads(self.rfile.read(length) or b"{}")
            behaviour = server._next(body)
            if isinstance(behaviour, Slow):
                if server._stop.wait(behaviour.seconds):
                    return
                behaviour = behaviour.then
            if isinstance(behaviour, Status):
                error = {"error": {"message": behaviour.message, "type": "scripted"}}
                self._send(behaviour.status, error, behaviour.headers)
                return
            if isinstance(behaviour, Broken):
                self._send_broken(body, behaviour)
                return
            if isinstance(behaviour, Raw):
                self._send(200, behaviour.body)
                return
            self._send(200, _completion(server, body, behaviour))

        def _send_broken(self, body: dict[str, Any], broken: Broken) -> None:
            if broken.kind == "huge":
                self._send(200, _completion(server, body, Reply("x" * broken.size)))
                return
            payload = _completion(server, body, Reply(GOOD_REPLY))
            if broken.kind == "empty_choices":
                self._send(200, {**payload, "choices": []})
                return
            data = json.dumps(payload).encode()
            try:
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data[: len(data) // 2])
                self.wfile.flush()
                if broken.kind == "stall":
                    server._stop.wait(broken.seconds)
                self.close_connection = True
            except (BrokenPipeError, ConnectionResetError):
                pass

        def _send(self, status: int, payload: Any,
                  headers: dict[str, str] | None = None) -> None:
            data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
            try:
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                for name, value in (headers or {}).items():
                    self.send_header(name, value)
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the client gave up (a timeout test)

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
            pass

    return Handler


def _completion(server: FakeLLMServer, body: dict[str, Any], reply: Reply) -> dict[str, Any]:
    sent = sum(len(m.get("content", "")) for m in body.get("messages", []))
    prompt = reply.prompt_tokens if reply.prompt_tokens is not None else sent // 4 + 1
    completion = (reply.completion_tokens if reply.completion_tokens is not None
                  else len(reply.text) // 4 + 1)
    with server._lock:
        server.responses.append((reply.text, prompt, completion))
        number = len(server.responses)
    return completion_body(reply.text, prompt, completion, body.get("model", "fake-model"),
                           number)


def completion_body(text: Any, prompt_tokens: Any = 10, completion_tokens: Any = 10,
                    model: str = "fake-model", number: int = 0) -> dict[str, Any]:
    """A chat-completions response body with one choice whose message content is ``text``."""
    counts = (prompt_tokens, completion_tokens)
    total = sum(counts) if all(isinstance(n, int) for n in counts) else 0
    return {
        "id": f"chatcmpl-fake-{number}",
        "object": "chat.completion",
        "created": 0,
        "model": model,
        "choices": [{"index": 0, "finish_reason": "stop",
                     "message": {"role": "assistant", "content": text}}],
        "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens,
                  "total_tokens": total},
    }

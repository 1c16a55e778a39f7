"""Tries to break the LLM path's two rules: replies are read in linear time, and every
malformed reply is an ``LLMError`` counted by kind (against a real loopback server)."""

from __future__ import annotations

import json
import math
import random
import threading
import time
from collections.abc import Callable

import gymnasium as gym
import pytest
from llm_fixtures import TASK, request, toy_tree

import agents
import rf_gym
from rf_gym.designers import LLMDesigner, LLMError, OpenAIBackend, Proposal
from rf_gym.designers.backends import CACHE_FILE, cache_key
from rf_gym.designers.llm import MAX_REPLY_CHARS
from rf_gym.designers.replies import (
    MAX_TOKEN_COUNT,
    MalformedReply,
    extract_code,
    extract_thought,
    parse_rating,
    read_completion,
)

try:  # tests/ as a package, or on sys.path (pytest's default rootdir-less import mode)
    from tests import fake_llm_server as fake
except ImportError:
    import fake_llm_server as fake

PARSERS = (extract_code, extract_thought, parse_rating)
MESSAGES = [{"role": "user", "content": "Write a reward."}]


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    for name in ("OPENAI_API_KEY", "OPENAI_BASE_URL"):
        monkeypatch.delenv(name, raising=False)


@pytest.fixture
def server():
    with fake.FakeLLMServer() as running:
        yield running


# ------------------------------------------------------------------ linear time
def _repeat(unit: str, head: str = "") -> Callable[[int], str]:
    """A reply of ``n`` characters: ``head`` and then ``unit`` again and again."""
    return lambda n: (head + unit * (n // len(unit) + 1))[:n]


PATHOLOGICAL = {
    "blank_lines": _repeat("\n"),
    "hash_lines": _repeat("#\n"),
    "hash_spaces": _repeat("# "),
    "rating_spaces": _repeat(" ", "rating"),
    "rating_stars": _repeat("*", "Rating"),
    "rating_blank_lines": _repeat("\n", "Rating:"),
    "rating_runs": _repeat("rating "),
    "thought_spaces": _repeat(" ", "thought"),
    "thought_blank_lines": _repeat("\n", "Thought"),
    "thought_lines": _repeat("thought\n"),
    "star_run": _repeat("*"),
    "star_lines": _repeat("*\n"),
    "underscore_run": _repeat("_"),
    "open_braces": _repeat("{"),
    "brace_then_text": _repeat("a", "{"),
    "unclosed_fence": _repeat("x = 1\n", "```python\n"),
    "fence_lines": _repeat("```\n"),
    "tagged_fence_lines": _repeat("```python\n"),
    "digit_run": _repeat("1"),
    "bracket_spaces": _repeat(" ", "["),
    "bracket_digits": _repeat("1", "["),
    "open_brackets": _repeat("[ "),
    "code_header_spaces": _repeat(" ", "Thought: a\nCode"),
    "reward_blank_lines": _repeat("\n", "Thought: a\nreward"),
    "markers_above_header": _repeat("*_#\n", "Thought: a\n"),
    "def_lines": _repeat(" def \n"),
    "mixed_markers": _repeat("#*_ >\n\t"),
}
"""Replies built from each pattern an expression over them could backtrack on."""


def _best_time(parse, text: str, rounds: int = 3) -> float:
    best = math.inf
    for _ in range(rounds):
        start = time.perf_counter()
        parse(text)
        best = min(best, time.perf_counter() - start)
    return best


def _assert_fast(parse, text: str, limit_s: float = 0.5) -> None:
    elapsed = _best_time(parse, text)
    assert elapsed < limit_s, f"{parse.__name__} took {elapsed:.2f} s on {len(text):,} chars"


@pytest.mark.parametrize("make", PATHOLOGICAL.values(), ids=PATHOLOGICAL)
@pytest.mark.parametrize("parse", PARSERS, ids=lambda f: f.__name__)
def test_a_pathological_reply_at_the_cap_is_read_in_linear_time(parse, make):
    """At the reply cap each parse takes under half a second (an expression that backtracks
    quadratically takes minutes here), and ten times the text at most about twenty times
    the time."""
    small = _best_time(parse, make(MAX_REPLY_CHARS // 10))
    big = _best_time(parse, make(MAX_REPLY_CHARS))
    assert big < 0.5, f"{parse.__name__}: {big:.2f} s at {MAX_REPLY_CHARS:,} chars"
    assert big <= 20 * small + 0.05, f"{parse.__name__}: {small:.4f} s -> {big:.4f} s"


ALPHABET = ("\n", " ", "\t", "#", ">", "*", "_", "{", "}", "[", "]", ":", "=", "-", ".", "1",
            "9", "```", "```python\n", "thought", "Thoughts", "rating", "Rating", "code",
            "Code", "reward ", "function", "implementation", "def compute_reward(s, a):\n",
            "import torch\n", "x", "word ", "\u00a0")


@pytest.mark.parametrize("seed", range(12))
def test_random_mixtures_at_the_cap_are_read_fast_and_sanely(seed):
    rng = random.Random(seed)
    tokens = rng.sample(ALPHABET, rng.randint(2, 8))
    pieces, size = [], 0
    while size < MAX_REPLY_CHARS:
        piece = rng.choice(tokens) * rng.choice((1, 1, 1, 50, 2000))
        pieces.append(piece)
        size += len(piece)
    text = "".join(pieces)[:MAX_REPLY_CHARS]
    for parse in PARSERS:
        _assert_fast(parse, text)
    assert -1.0 <= parse_rating(text) <= 1.0
    code = extract_code(text)
    assert code is None or code.endswith("\n")
    assert isinstance(extract_thought(text), str)


@pytest.mark.parametrize(("text", "thought"), [
    ("Thought: Keep it **upright**\n\n***\n\nCode:\n```python\nx = 1\n```", "Keep it **upright**"),
    ("## Thought\n: Upright.\n## Reward function\n```python\nx = 1\n```", "Upright."),
    ("> **Thoughts:**\n**Swing up first.**\n```python\nx = 1\n```", "Swing up first.**"),
    ("Thought:\u00a0Centre the cart.\n\u00a0Code:\n```py\nx = 1\n```", "Centre the cart."),
])
def test_headings_are_read_as_before(text, thought):
    assert extract_thought(text) == thought


@pytest.mark.parametrize(("text", "rating"), [
    ("**Rating:**\n\n0.5", 0.5), ("Rating = _-0.25_", -0.25), ("rating rating: 0.75", 0.75),
    ("I'd say [ 0.4 ] overall", 0.4), ("rating" + "1" * 5000, 1.0),
])
def test_ratings_are_read_as_before(text, rating):
    assert parse_rating(text) == pytest.approx(rating)


# ------------------------------------------------------------------ malformed replies
_MISSING = object()


def _body(**changes) -> dict:
    """A good completion body with fields replaced: ``content`` and ``message`` of the first
    choice, ``usage__<name>`` of the usage, any other of the body (``_MISSING`` drops it)."""
    body = fake.completion_body("Thought: x\n```python\ndef compute_reward(s, a):\n    pass\n```")
    for path, value in changes.items():
        if path in ("content", "message"):
            target = body["choices"][0] if path == "message" else body["choices"][0]["message"]
            target[path] = value
        elif path.startswith("usage__"):
            body["usage"][path[len("usage__"):]] = value
        elif value is _MISSING:
            del body[path]
        else:
            body[path] = value
    return body


def _raw(**replacements: str) -> bytes:
    """A good body as JSON text with ``"name": 10`` replaced by ``"name": <text>``."""
    data = json.dumps(fake.completion_body("hi"))
    for name, text in replacements.items():
        data = data.replace(f'"{name}": 10', f'"{name}": {text}')
    return data.encode()


MALFORMED = {
    "content_number": (_body(content=5), "malformed", "choices[0].message.content is int 5"),
    "content_object": (_body(content={"a": 1}), "malformed", "message.content is dict"),
    "content_image_part": (_body(content=[{"type": "text", "text": "a"},
                                          {"type": "image_url", "image_url": "x"}]),
                           "malformed", "not a string or a list of text parts"),
    "content_part_number": (_body(content=[{"type": "text", "text": 5}]), "malformed",
                            "message.content is list"),
    "content_lone_surrogate": (json.dumps(fake.completion_body("a\ud800b")).encode(),
                               "malformed", "lone surrogate at character 1"),
    "prompt_tokens_string": (_body(usage__prompt_tokens="12"), "malformed",
                             "usage.prompt_tokens is str '12'"),
    "prompt_tokens_word": (_body(usage__prompt_tokens="many"), "malformed", "prompt_tokens"),
    "prompt_tokens_float": (_body(usage__prompt_tokens=1.5), "malformed", "float 1.5"),
    "prompt_tokens_1e400": (_raw(prompt_tokens="1e400"), "malformed", "float inf"),
    "prompt_tokens_nan": (_raw(prompt_tokens="NaN"), "malformed", "float nan"),
    "prompt_tokens_negative": (_body(usage__prompt_tokens=-3), "malformed", "int -3"),
    "prompt_tokens_bool": (_body(usage__prompt_tokens=True), "malformed", "bool True"),
    "prompt_tokens_huge": (_body(usage__prompt_tokens=10**30), "malformed",
                           f"[0, {MAX_TOKEN_COUNT:,}]"),
    "completion_tokens_list": (_body(usage__completion_tokens=[1]), "malformed",
                               "usage.completion_tokens is list"),
    "completion_tokens_5000_digits": (_raw(completion_tokens="9" * 5000), "malformed",
                                      "not JSON"),
    "usage_list": (_body(usage=[1, 2]), "malformed", "usage is list"),
    "usage_string": (_body(usage="lots"), "malformed", "usage is str"),
    "choices_missing": (_body(choices=_MISSING), "malformed", "choices is null"),
    "choices_null": (_body(choices=None), "malformed", "choices is null"),
    "choices_object": (_body(choices={"0": {}}), "malformed", "choices is dict"),
    "choices_string": (_body(choices="abc"), "malformed", "choices is str"),
    "choices_empty": (_body(choices=[]), "empty_choices", "choices is []"),
    "choice_number": (_body(choices=[5]), "malformed", "choices[0] is int 5"),
    "message_null": (_body(message=None), "malformed", "choices[0].message is null"),
    "message_string": (_body(message="hello"), "malformed", "choices[0].message is str"),
    "body_list": ([1, 2], "malformed", "the body is list"),
    "body_number": (5, "malformed", "the body is int"),
    "body_null": (None, "malformed", "the body is null"),
    "body_string": ("hi", "malformed", "the body is str"),
    "body_not_json": (b"hello", "malformed", "the body is not JSON"),
    "body_empty": (b"", "malformed", "the body is not JSON"),
    "body_not_utf8": (b"\xff\xfe\xfa", "malformed", "the body is not JSON"),
    "body_deeply_nested": (b"[" * 100_000 + b"]" * 100_000, "malformed", "not JSON"),
}
"""A 200 response that is no chat completion: (body, ledger kind, words of the error)."""


def _backend(server: fake.FakeLLMServer, attempts: int = 2) -> OpenAIBackend:
    return OpenAIBackend(server.base_url, model="fake-model", max_attempts=attempts,
                         backoff_base=0.001, timeout=5.0)


@pytest.mark.parametrize(("body", "kind", "words"), MALFORMED.values(), ids=MALFORMED)
def test_a_malformed_reply_is_an_llm_error_counted_by_kind(server, body, kind, words):
    """Retried like a 5xx; when the attempts run out, an ``LLMError`` naming the field."""
    server.push(fake.Raw(body), fake.Raw(body))
    backend = _backend(server)
    with pytest.raises(LLMError, match="after 2 attempts: malformed reply") as info:
        backend.complete(MESSAGES)
    assert words in str(info.value)
    assert (info.value.kind, info.value.status, info.value.attempts) == (kind, 200, 2)
    assert not info.value.fatal
    assert dict(backend.ledger) == {kind: 2} and server.request_count == 2


def test_a_malformed_reply_is_retried_and_not_cached(server, tmp_path):
    server.push(fake.Raw(_body(content=5)), fake.Reply("fine"))
    backend = OpenAIBackend(server.base_url, model="fake-model", backoff_base=0.001,
                            cache_dir=tmp_path)
    reply = backend.complete(MESSAGES)
    assert reply.text == "fine" and dict(backend.ledger) == {"malformed": 1}
    assert len(backend.cache) == 1 and server.request_count == 2


@pytest.mark.parametrize(("body", "text", "tokens"), [
    (_body(content=None), "", (10, 10)),
    (_body(content=[{"type": "text", "text": "Rating: "}, {"type": "text", "text": "0.5",
                                                             "annotations": []}]),
     "Rating: 0.5", (10, 10)),
    (_body(content=[]), "", (10, 10)),
    (_body(usage=_MISSING), None, (0, 0)),
    (_body(usage=None), None, (0, 0)),
    (_body(usage={"total_tokens": 3}), None, (0, 0)),
    (_body(usage__prompt_tokens=None), None, (0, 10)),
    (_body(choices=[{"message": {"content": "hi"}, "finish_reason": 7, "index": "x"}]), "hi",
     (10, 10)),
    (_body(id=None, model=[], created="never", extra={"x": 1}), None, (10, 10)),
])
def test_what_the_api_allows_is_read_not_refused(server, body, text, tokens):
    """Null content, text parts, a missing usage and fields that are not read."""
    server.push(fake.Raw(body))
    backend = _backend(server)
    reply = backend.complete(MESSAGES)
    assert text is None or reply.text == text
    assert (reply.usage.prompt_tokens, reply.usage.completion_tokens) == tokens
    assert not backend.ledger


POISON = (None, True, False, 0, -1, 1.5, math.inf, math.nan, 10**30, "", "x", "\ud800", [],
          {}, [5], [{"type": "text"}], [{"type": "text", "text": "ok"}], {"content": 5},
          {"message": None})


def _spoil(value, rng: random.Random):
    """``value`` with one node somewhere in it replaced by a poison value."""
    if isinstance(value, dict) and value and rng.random() < 0.8:
        key = rng.choice(sorted(value))
        return {**value, key: _spoil(value[key], rng)}
    if isinstance(value, list) and value and rng.random() < 0.8:
        i = rng.randrange(len(value))
        return value[:i] + [_spoil(value[i], rng)] + value[i + 1:]
    return rng.choice(POISON)


def test_any_spoiled_body_reads_or_is_malformed_and_nothing_else():
    rng = random.Random(0)
    good = fake.completion_body("hi")
    for _ in range(5000):
        body = _spoil(good, rng)
        try:
            texts, prompt, completion = read_completion(body)
        except MalformedReply as exc:
            assert exc.kind in ("malformed", "empty_choices") and str(exc)
            continue
        assert texts and all(isinstance(t, str) for t in texts)
        assert all(type(n) is int and 0 <= n <= MAX_TOKEN_COUNT for n in (prompt, completion))


def test_spoiled_bodies_from_the_server_end_only_in_replies_or_llm_errors(server):
    rng = random.Random(1)
    backend = _backend(server, attempts=1)
    good = fake.completion_body("hi")
    outcomes = {"reply": 0, "error": 0}
    for _ in range(40):
        server.push(fake.Raw(json.dumps(_spoil(good, rng)).encode()))
        try:
            backend.complete(MESSAGES)
            outcomes["reply"] += 1
        except LLMError:
            outcomes["error"] += 1
    assert outcomes["error"] == sum(backend.ledger.values()) > 0


def test_a_cache_record_of_the_wrong_shape_is_skipped(server, tmp_path):
    """A record the backend could not replay (a hand-edited or foreign cache file) is a miss."""
    chat = {"model": "fake-model", "messages": MESSAGES}
    bad = {"key": cache_key(chat), "texts": [5], "prompt_tokens": "x", "completion_tokens": 1}
    (tmp_path / CACHE_FILE).write_text(json.dumps(bad) + "\n" + "[" * 100_000 + "\n")
    backend = OpenAIBackend(server.base_url, model="fake-model", cache_dir=tmp_path)
    assert len(backend.cache) == 0
    assert backend.complete(MESSAGES).text and server.request_count == 1


# ------------------------------------------------------------------ the designer and a search
def test_the_designer_turns_malformed_calls_into_failures_not_crashes(server):
    tree = toy_tree()
    designer = LLMDesigner(base_url=server.base_url, model="fake-model", http_attempts=2,
                           backoff_base=0.001, request_timeout=5.0)
    server.push(*[fake.Raw(_body(content=5))] * 2)
    proposal = designer.propose(request(tree), tree)
    assert proposal.error is not None and "malformed reply" in proposal.error
    server.push(*[fake.Raw(b"not json")] * 2)
    rating, _ = designer.verify(Proposal(fake.GOOD_THOUGHT, fake.GOOD_CODE), request(tree),
                                tree)
    server.push(*[fake.Raw(_body(choices=None))] * 2)
    thought, _ = designer.align(tree[2], TASK, tree)
    assert (rating, thought) == (0.0, tree[2].thought)
    assert designer.ledger["malformed"] == 6 and designer.ledger["failed_call"] == 3


class MalformedSchedule:
    """A responder that spoils two requests in every five (one call's both attempts, or one
    attempt and its retry's successor) with the malformed bodies in turn."""

    def __init__(self) -> None:
        self.bodies = [body for body, kind, _ in MALFORMED.values() if kind == "malformed"]
        self.injected = 0
        self._count = 0
        self._lock = threading.Lock()

    def __call__(self, body: dict):
        with self._lock:
            self._count += 1
            if self._count % 5 < 3:
                return fake.default_responder(body)
            self.injected += 1
            return fake.Raw(self.bodies[self.injected % len(self.bodies)])


def test_a_search_against_a_server_that_sends_malformed_replies_finishes(fake_executor):
    """The search spends its whole budget: a call whose attempts all came back malformed
    makes a failed node (or keeps a rating or thought), a retried one a good node."""
    schedule = MalformedSchedule()
    with fake.FakeLLMServer(schedule) as running:
        designer = LLMDesigner(base_url=running.base_url, model="fake-model", http_attempts=2,
                               backoff_base=0.001, request_timeout=5.0)
        env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=designer, budget=6,
                       executor=fake_executor)
        agent = agents.make("greedy", samples_per_iteration=2)
        obs, info = env.reset(seed=0)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(agent.act(obs, info))
            done = term or trunc
        tree = env.unwrapped.tree
    assert len(tree.candidates) == 6 and schedule.injected >= 5
    assert designer.ledger["malformed"] == schedule.injected
    assert designer.ledger["failed_call"] > 0  # some calls ran out of attempts, others retried
    assert any(node.ok for node in tree.candidates)
    for node in tree.candidates:
        assert node.ok or "malformed reply" in (node.error or ""), node.error

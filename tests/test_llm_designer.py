"""LLMDesigner and its OpenAI backend against a real loopback server (no key, no internet)."""

from __future__ import annotations

import json

import pytest
from llm_fixtures import TASK, request, toy_tree

from rf_gym import MUTATION_VARIANTS, OPERATOR_NAMES
from rf_gym.designers import (
    ChatBackend,
    ChatReply,
    LLMDesigner,
    LLMError,
    OpenAIBackend,
    Proposal,
    Usage,
    backends,
    llm,
)
from rf_gym.reward import compile_reward
from rf_gym.search.seeding import ALIGN_STREAM, derive_seed
from rf_gym.search.tree import SearchTree

try:  # tests/ as a package, or on sys.path (pytest's default rootdir-less import mode)
    from tests import fake_llm_server as fake
except ImportError:
    import fake_llm_server as fake

PRICES = {"fake-model": (1.0, 2.0)}


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    for name in ("OPENAI_API_KEY", "OPENAI_BASE_URL", llm.MODEL_ENV):
        monkeypatch.delenv(name, raising=False)


@pytest.fixture
def server():
    with fake.FakeLLMServer() as running:
        yield running


def make_designer(server: fake.FakeLLMServer, **kwargs) -> LLMDesigner:
    options = dict(model="fake-model", prices=PRICES, backoff_base=0.001, request_timeout=5.0)
    options.update(kwargs)
    return LLMDesigner(base_url=server.base_url, **options)


@pytest.fixture
def tree() -> SearchTree:
    return toy_tree()


# ------------------------------------------------------------------ propose
def test_good_reply_gives_compiling_code_thought_tokens_and_cost(server, tree):
    designer = make_designer(server)
    proposal = designer.propose(request(tree), tree)
    assert proposal.error is None
    assert proposal.code.strip() == fake.GOOD_CODE.strip()
    compile_reward(proposal.code, TASK)
    assert proposal.thought == fake.GOOD_THOUGHT
    (_, prompt, completion), = server.responses
    assert (proposal.usage.prompt_tokens, proposal.usage.completion_tokens) == (prompt,
                                                                               completion)
    assert proposal.usage.cost == pytest.approx((prompt * 1.0 + completion * 2.0) / 1e6)
    assert (proposal.usage.calls, proposal.usage.cached_calls) == (1, 0)
    assert designer.total_usage == proposal.usage
    body = server.requests[0]
    assert (body["model"], body["seed"], body["temperature"]) == ("fake-model", 7, 1.0)
    assert [m["role"] for m in body["messages"]] == ["system", "user"]
    assert "state['pole_angle_cos']" in body["messages"][1]["content"]


def test_no_code_reply_is_retried_with_the_error(server, tree):
    server.push(fake.Reply(fake.NO_CODE_REPLY), fake.Reply(fake.GOOD_REPLY))
    proposal = make_designer(server).propose(request(tree), tree)
    assert proposal.error is None and server.request_count == 2
    retry = server.requests[1]["messages"]
    assert [m["role"] for m in retry] == ["system", "user", "assistant", "user"]
    assert retry[2]["content"] == fake.NO_CODE_REPLY
    assert "no Python code block" in retry[3]["content"]
    assert proposal.usage.calls == 2
    assert proposal.usage.prompt_tokens == sum(p for _, p, _ in server.responses)
    assert proposal.usage.completion_tokens == sum(c for _, _, c in server.responses)


def test_broken_code_fails_after_bounded_retries(server, tree):
    """The controlled profile: 4 attempts, each error answered in the conversation."""
    server.push(fake.Reply(fake.FORBIDDEN_REPLY), fake.Reply(fake.SYNTAX_ERROR_REPLY),
                fake.Reply(fake.FORBIDDEN_REPLY), fake.Reply(fake.SYNTAX_ERROR_REPLY))
    proposal = make_designer(server).propose(request(tree), tree)
    assert server.request_count == 4
    assert proposal.error is not None and "after 4 attempts" in proposal.error
    assert "never closed" in proposal.error
    assert "'os'" in server.last_user_message(1)
    assert "never closed" in server.last_user_message(2)
    assert proposal.usage.calls == 4 and proposal.code and proposal.attempts == 4
    assert [a.error for a in proposal.failed][0].startswith("line")


@pytest.mark.parametrize("failure", [fake.Status(429, {"Retry-After": "0"}), fake.Status(500),
                                     fake.Status(503, {"retry-after-ms": "1"})])
def test_rate_limit_and_server_errors_are_retried(server, tree, failure):
    server.push(failure, fake.Reply(fake.GOOD_REPLY))
    proposal = make_designer(server).propose(request(tree), tree)
    assert proposal.error is None and server.request_count == 2
    assert proposal.usage.calls == 1


def test_slow_reply_times_out_and_is_retried(server, tree):
    server.push(fake.Slow(30.0), fake.Reply(fake.GOOD_REPLY))
    proposal = make_designer(server, request_timeout=0.5).propose(request(tree), tree)
    assert proposal.error is None and server.request_count == 2


def test_exhausted_http_retries_give_a_failed_proposal(server, tree):
    server.push(*[fake.Status(500)] * 3)
    proposal = make_designer(server, http_attempts=3).propose(request(tree), tree)
    assert server.request_count == 3
    assert proposal.error is not None and "HTTP 500" in proposal.error


def test_configuration_errors_raise(server, tree):
    server.push(fake.Status(401, message="bad key"))
    with pytest.raises(LLMError, match="HTTP 401") as info:
        make_designer(server).propose(request(tree), tree)
    assert info.value.fatal and server.request_count == 1


def test_cache_replays_without_the_server(server, tree, tmp_path):
    first = make_designer(server, cache_dir=tmp_path).propose(request(tree), tree)
    assert server.request_count == 1
    replay_designer = make_designer(server, cache_dir=tmp_path)
    replay = replay_designer.propose(request(tree), tree)
    assert server.request_count == 1
    assert (replay.code, replay.thought) == (first.code, first.thought)
    assert replay.usage.cached_calls == 1 and replay.usage.cost == 0.0
    assert replay.usage.prompt_tokens == first.usage.prompt_tokens > 0
    make_designer(server, cache_dir=tmp_path).propose(request(tree, seed=8), tree)
    assert server.request_count == 2  # the seed is part of the key
    records = [json.loads(line) for line in (tmp_path / backends.CACHE_FILE).open()]
    assert len(records) == 2 and records[0]["request"]["seed"] == 7
    assert records[0]["key"] == backends.cache_key(records[0]["request"])


def test_cache_skips_a_torn_line(server, tree, tmp_path):
    make_designer(server, cache_dir=tmp_path).propose(request(tree), tree)
    with (tmp_path / backends.CACHE_FILE).open("a") as out:
        out.write('{"key": "abc", "texts": [')
    make_designer(server, cache_dir=tmp_path).propose(request(tree), tree)
    assert server.request_count == 1


@pytest.mark.parametrize("operator", OPERATOR_NAMES[1:])
def test_every_operator_proposes(server, tree, operator):
    variant = MUTATION_VARIANTS[0] if operator == "mutation" else None
    proposal = make_designer(server).propose(request(tree, operator, variant), tree)
    assert proposal.error is None


# ------------------------------------------------------------------ verify and align
@pytest.mark.parametrize(("text", "rating"), [
    ("Looks fine.\nRating: 0.25", 0.25), ("Rating: **-0.6**", -0.6), ("Rating: 3", 1.0),
    ("rating = -7.5", -1.0), ("I think\n0.4", 0.4), ("no idea", 0.0), ("", 0.0),
])
def test_verify_parses_and_clamps_the_rating(server, tree, text, rating):
    server.push(fake.Reply(text))
    designer = make_designer(server)
    proposal = Proposal(fake.GOOD_THOUGHT, fake.GOOD_CODE)
    value, usage = designer.verify(proposal, request(tree, "mutation", "parameters"), tree)
    assert value == pytest.approx(rating) and usage.calls == 1
    assert server.requests[0]["temperature"] == 0.0
    assert "#2: task score 0.550" in server.last_user_message()


def test_verify_skips_a_failed_proposal(server, tree):
    value, usage = make_designer(server).verify(Proposal("", "", error="no code"),
                                                request(tree), tree)
    assert (value, usage, server.request_count) == (-1.0, Usage(), 0)


def test_align_returns_the_new_thought(server, tree):
    server.push(fake.Reply("Thought: It multiplies uprightness by centring and charges effort."))
    thought, usage = make_designer(server).align(tree[2], TASK, tree)
    assert thought == "It multiplies uprightness by centring and charges effort."
    assert usage.calls == 1
    prompt = server.last_user_message()
    assert "barely moves" in prompt and tree[2].code.strip() in prompt
    # the sampling seed is the node's own (every candidate shares its training seed)
    assert server.requests[0]["seed"] == derive_seed(tree[2].seed, 2, ALIGN_STREAM)


def test_align_keeps_the_thought_of_a_failed_node(server, tree):
    assert make_designer(server).align(tree[3], TASK, tree) == (tree[3].thought, Usage())


# ------------------------------------------------------------------ construction
def test_construction_needs_a_model_and_an_endpoint(monkeypatch):
    with pytest.raises(ValueError, match=llm.MODEL_ENV):
        LLMDesigner(base_url="http://127.0.0.1:1/v1")
    with pytest.raises(ValueError, match="OPENAI_API_KEY.*--llm.base-url"):
        LLMDesigner(model="m")
    with pytest.raises(ValueError, match="OPENAI_API_KEY"):
        LLMDesigner("https://api.openai.com/v1", model="m")
    monkeypatch.setenv(llm.MODEL_ENV, "env-model")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://localhost:8000/v1")
    designer = LLMDesigner()
    assert designer.model == "env-model"
    assert designer.backend.base_url == "http://localhost:8000/v1"


def test_prices_match_dated_names_and_unknown_models_are_free():
    assert backends.price_of("gpt-4o-2024-08-06", backends.DEFAULT_PRICES) == \
        backends.DEFAULT_PRICES["gpt-4o"]
    assert backends.price_of("gpt-4o-mini-2024-07-18", backends.DEFAULT_PRICES) == \
        backends.DEFAULT_PRICES["gpt-4o-mini"]
    assert backends.cost_of("llama3:8b", 10**6, 10**6, backends.DEFAULT_PRICES) == 0.0
    assert backends.cost_of("fake-model", 10**6, 10**6, PRICES) == 3.0


def test_a_plugged_in_backend(tree):
    class Scripted(ChatBackend):
        model = "scripted"

        def __init__(self):
            self.seen = []

        def complete(self, messages, **params):
            self.seen.append(params)
            return ChatReply(fake.GOOD_REPLY, Usage(3, 4, calls=1))

    backend = Scripted()
    proposal = LLMDesigner(backend=backend).propose(request(tree), tree)
    assert proposal.error is None and proposal.usage == Usage(3, 4, calls=1)
    assert backend.seen[0]["model"] == "scripted"
    assert isinstance(LLMDesigner(backend=backend, model="x").backend, Scripted)
    assert not isinstance(backend, OpenAIBackend)


# ------------------------------------------------------------------ extraction
def test_extract_picks_the_last_block_that_defines_compute_reward():
    text = ("Thought: two tries.\n```python\ndef compute_reward(state, action):\n    a = 1\n```\n"
            "Better:\n```python\ndef compute_reward(state, action):\n    b = 2\n```\n"
            "Usage:\n```python\nr, parts = compute_reward(s, a)\n```")
    assert "b = 2" in llm.extract_code(text)


def test_extract_accepts_py_tags_bare_code_and_unclosed_fences():
    assert llm.extract_code("```py\ndef compute_reward(s, a):\n    pass\n```").startswith("def")
    bare = "import torch\n\ndef compute_reward(state, action):\n    pass\n"
    assert llm.extract_code(bare) == bare
    assert llm.extract_thought(bare) == ""
    cut = "Thought: x\n```python\ndef compute_reward(state, action):\n    r = state"
    assert llm.extract_code(cut).endswith("r = state\n")


def test_extract_falls_back_to_the_largest_python_block():
    text = "```python\nx = 1\n```\n```python\ndef helper():\n    return 2\n```\n```text\nhi\n```"
    assert llm.extract_code(text).startswith("def helper")


def test_prose_only_has_no_code():
    assert llm.extract_code("I would reward uprightness.") is None
    assert llm.extract_code("```text\njust words\n```") is None
    assert llm.extract_thought("I would reward uprightness.") == "I would reward uprightness."


def test_thought_section_and_plain_prose():
    text = ("Some preamble.\n\n**Thought:** Keep it upright.\nAnd centred.\n\nCode:\n"
            "```python\ndef compute_reward(state, action):\n    pass\n```\nDone.")
    assert llm.extract_thought(text) == "Keep it upright.\nAnd centred."
    plain = "Reward uprightness.\n```python\ndef compute_reward(s, a):\n    pass\n```\nThat's it."
    assert llm.extract_thought(plain) == "Reward uprightness.\n\nThat's it."



"""Text a candidate sizes: every string that reward code or a model controls is clipped at
a stated bound (:mod:`rf_gym.reward.text_limits`) before it is stored, shown or sent.

Reward code builds an attribute name, a format field, a state key or an exception message
of millions of characters at run time; a model writes a design thought of a hundred
thousand. The sandbox's error, the smoke-test cache, a training's result, the node, the tree
file and the next prompts each stay within their bound, in direct calls and in a whole LLM
search against a real loopback server with real (tiny) trainings.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re

import gymnasium as gym
import pytest

import agents
import envs
import rf_gym
from rf_gym import InlineExecutor, TrainJob
from rf_gym.designers import Attempt, DesignRequest, LLMDesigner, Proposal, prompting
from rf_gym.designers.llm import MAX_REPLY_CHARS
from rf_gym.reward import RewardCodeError, compile_reward, sandbox
from rf_gym.reward.text_limits import (
    MAX_DETAIL_CHARS,
    MAX_ERROR_CHARS,
    MAX_FEEDBACK_CHARS,
    MAX_LINE_CHARS,
    MAX_THOUGHT_CHARS,
    clip,
)
from rf_gym.search.node import Node
from rf_gym.search.tree_store import read_tree, tree_file
from rf_gym.training import PPOConfig, TrainingPlan, TrainingResult, train

try:  # tests/ as a package, or on sys.path (pytest's default rootdir-less import mode)
    from tests import fake_llm_server as fake
except ImportError:
    import fake_llm_server as fake

MAX_MESSAGE_CHARS = MAX_DETAIL_CHARS + MAX_LINE_CHARS + 30
"""A RewardCodeError's message: ``line N: <line>  -> <detail>``."""
MAX_PROMPT_BYTES = 50_000
"""The next prompt of a hostile candidate's child, as JSON."""
TASK = "cartpole-swingup"
SMALL = PPOConfig(num_envs=8, frames_per_batch=256, minibatch_size=128, epochs=1,
                  eval_episodes=2)


def reward(*body: str, prelude: str = "") -> str:
    lines = "\n".join(f"    {line}" for line in body)
    return f"import torch\n{prelude}\ndef compute_reward(state, action):\n{lines}\n"


UPRIGHT = 'upright = state["pole_angle_cos"]'
RETURN = "return upright, {'upright': upright}"
LONG_LINE = "x = [" + "1, " * 400 + "]; y = x[10**6]"  # a 1,200-character line

SIZED = {
    "getattr_name": reward("name = 'a' * 10**6", UPRIGHT, "x = getattr(upright, name)", RETURN),
    "getattr_private": reward("name = '_' * 10**6", UPRIGHT, "x = getattr(upright, name)",
                              RETURN),
    "getattr_not_a_string": reward(UPRIGHT, "x = getattr(upright, [7] * 10**6)", RETURN),
    "format_attribute_field": reward("f = '{' + 'x' * 10**6 + '.y}'", "s = f.format(x=1)",
                                     UPRIGHT, RETURN),
    "format_missing_field": reward("f = '{' + 'x' * 10**6 + '}'", "s = f.format(y=1)",
                                   UPRIGHT, RETURN),
    "state_key": reward("v = state['k' * 10**6]", UPRIGHT, RETURN),
    "exception_message": reward("raise ValueError('x' * 10**7)"),
    "component_name": reward(UPRIGHT, "return upright, {'c' * 10**6: upright}"),
    "long_line": reward(LONG_LINE, UPRIGHT, RETURN),
}
"""Reward code that fails its smoke test with text it built at run time."""

LATE_REPR = reward("calls[0] += 1", UPRIGHT, "if calls[0] > 50:",
                   "    raise ValueError(['v' * 1000] * 10000)", RETURN, prelude="calls = [0]\n")
"""Passes the smoke test (one call), then raises an exception whose repr is 10 MB."""


def smoke_outcome(code: str) -> object:
    digest = hashlib.sha256(code.encode()).digest()
    found = [v for k, v in sandbox._smoke_outcomes.items() if k[0] == digest]
    assert found, "the smoke test kept no outcome"
    return found[-1]


def child_prompt_bytes(node: Node, tree=None) -> int:
    """The JSON size of the messages the LLM designer renders for a mutation of ``node``."""
    request = DesignRequest("mutation", [node], envs.make_task(TASK), seed=0,
                            variant="mechanism", node_id=node.id + 1)
    return len(json.dumps(prompting.render_messages(request, tree)))


# ------------------------------------------------------------------ clip
def test_clip_keeps_the_start_and_the_end_within_the_limit():
    text = "head " + "x" * 10**6 + " tail"
    for limit in (60, 100, MAX_DETAIL_CHARS, 5000):
        clipped = clip(text, limit)
        assert len(clipped) <= limit
        assert clipped.startswith("head ") and clipped.endswith(" tail")
    assert clip("short", 10) == "short"
    assert clip("abcdefghij", 4) == "abcd"  # no room for the mark: the start only


def test_clip_of_clipped_text_counts_every_character_cut():
    text, suffix = "x" * 10**6 + "END", " (in training, after 808 frames)"
    twice = clip(clip(text, MAX_DETAIL_CHARS) + suffix, MAX_DETAIL_CHARS)
    assert len(twice) <= MAX_DETAIL_CHARS and twice.endswith("END" + suffix)
    [cut] = re.findall(r" \.\.\. \[([\d,]+) characters cut\] \.\.\. ", twice)
    mark = f" ... [{cut} characters cut] ... "
    assert len(twice) - len(mark) + int(cut.replace(",", "")) == len(text) + len(suffix)


# ------------------------------------------------------------------ the sandbox's error
def test_reward_code_error_clips_its_detail_and_line_whatever_builds_it():
    error = RewardCodeError("runtime", "d" * 10**6, 3, "l" * 10**6)
    assert len(error.detail) <= MAX_DETAIL_CHARS and len(error.line) <= MAX_LINE_CHARS
    assert len(str(error)) <= MAX_MESSAGE_CHARS
    again = pickle.loads(pickle.dumps(error))
    assert again.to_tuple() == error.to_tuple() and str(again) == str(error)
    assert RewardCodeError(*error.to_tuple()).to_tuple() == error.to_tuple()


@pytest.mark.parametrize("name", sorted(SIZED))
def test_text_built_at_run_time_is_clipped_in_the_error_and_the_smoke_cache(name):
    code = SIZED[name]
    with pytest.raises(RewardCodeError) as caught:
        compile_reward(code, envs.make_task(TASK))
    error = caught.value
    assert len(str(error)) <= MAX_MESSAGE_CHARS, str(error)[:300]
    assert "characters cut" in str(error) or name == "component_name"  # shown as 40 already
    kept = smoke_outcome(code)
    assert isinstance(kept, RewardCodeError) and len(str(kept)) <= MAX_MESSAGE_CHARS
    failed = Node(1, 0, "init", code=code, status="failed", error=f"reward code rejected: "
                  f"{error}", feedback=str(error))
    assert child_prompt_bytes(failed) < MAX_PROMPT_BYTES


def test_a_state_key_error_keeps_the_names_available():
    with pytest.raises(RewardCodeError) as caught:
        compile_reward(SIZED["state_key"], envs.make_task(TASK))
    assert str(caught.value).endswith("available: " + ", ".join(
        envs.make_task(TASK).state_variables))


# ------------------------------------------------------------------ training
def test_a_huge_exception_raised_only_in_training_is_clipped_in_the_result():
    program = compile_reward(LATE_REPR, envs.make_task(TASK))  # the smoke test passes
    result = train(TASK, program, TrainingPlan(frames=1024, seeds=(0,), ppo=SMALL))
    assert not result.ok and result.failure == "reward_runtime"
    assert len(result.error) <= MAX_ERROR_CHARS and len(result.feedback) <= MAX_ERROR_CHARS + 200
    assert "characters cut" in result.error
    assert re.search(r" \(in training, after [\d,]+ frames\)$", result.error)
    assert "line 8: raise ValueError" in result.error


def test_a_training_crash_with_a_huge_repr_is_clipped_in_the_result():
    def crash(job):
        raise RuntimeError("z" * 10**7)

    job = TrainJob(TASK, None, TrainingPlan(1024), reward_source="native")
    [(_, result)] = InlineExecutor(train_fn=crash).run_iter([job])
    assert result.error.startswith("training crashed: RuntimeError('zzz")
    assert len(result.error) <= MAX_ERROR_CHARS and len(result.feedback) <= MAX_ERROR_CHARS + 200
    stored = TrainingResult.from_dict({**result.to_dict(), "error": "e" * 10**6})
    assert len(stored.error) <= MAX_ERROR_CHARS


# ------------------------------------------------------------------ model text
def test_a_model_s_thought_and_errors_are_clipped_in_the_proposal_and_the_node():
    proposal = Proposal("t" * 10**6, "code", error="e" * 10**6)
    assert len(proposal.thought) <= MAX_THOUGHT_CHARS
    assert len(proposal.error) <= MAX_ERROR_CHARS
    assert len(Attempt("reply", "code", "e" * 10**6).error) <= MAX_ERROR_CHARS
    node = Node(1, 0, "init", thought="t" * 10**6, error="e" * 10**6, feedback="f" * 10**6,
                status="failed")
    assert len(node.thought) <= MAX_THOUGHT_CHARS and len(node.error) <= MAX_ERROR_CHARS
    assert len(node.feedback) <= MAX_FEEDBACK_CHARS
    assert Node.from_json(node.to_json()) == node
    assert child_prompt_bytes(node) < MAX_PROMPT_BYTES


# ------------------------------------------------------------------ a whole search
HUGE_THOUGHT = "Thought: " + "T" * 90_000
"""Within the reply cap (:data:`MAX_REPLY_CHARS`), far over the thought's bound."""


def _reply(code: str, thought: str = "Thought: hostile.") -> str:
    return f"{thought}\n\n```python\n{code}```\n"


HOSTILE_REPLIES = [_reply(SIZED[name]) for name in ("getattr_name", "format_attribute_field",
                                                    "state_key", "exception_message")]
HOSTILE_REPLIES += [_reply(LATE_REPR), _reply(fake.GOOD_CODE, HUGE_THOUGHT)]


class HostileModel:
    """A responder: each new design request gets the next hostile reply, a retry the same
    reply again; self-verify gets a rating, thought-align a huge thought."""

    def __init__(self) -> None:
        self.designs = 0

    def __call__(self, body: dict) -> fake.Behaviour:
        messages, last = body["messages"], body["messages"][-1]["content"]
        if "Rating:" in last:
            return fake.Reply("Rating: 0.5")
        if "Rewrite the design thought" in last:
            return fake.Reply(HUGE_THOUGHT)
        if len(messages) > 2:  # a retry in the conversation: the model insists
            return fake.Reply(messages[-2]["content"])
        self.designs += 1
        return fake.Reply(HOSTILE_REPLIES[(self.designs - 1) % len(HOSTILE_REPLIES)])


def run_hostile_search(server, run_dir) -> rf_gym.SearchTree:
    designer = LLMDesigner(base_url=server.base_url, model="fake-model", backoff_base=0.001,
                           request_timeout=10.0)
    env = gym.make(rf_gym.ENV_ID, task=TASK, designer=designer, budget=len(HOSTILE_REPLIES),
                   executor=InlineExecutor(), frames_per_candidate=1024, ppo=SMALL,
                   run_dir=run_dir, cache=False)
    agent = agents.make("random")
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(agent.act(obs, info))
        done = term or trunc
    tree = env.unwrapped.tree
    env.close()
    return tree


def test_a_whole_llm_search_stores_and_sends_only_bounded_text(tmp_path, monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with fake.FakeLLMServer(HostileModel()) as server:
        tree = run_hostile_search(server, tmp_path / "run")
        bodies = [len(json.dumps(body)) for body in server.requests]
    candidates = tree.candidates
    assert len(candidates) == len(HOSTILE_REPLIES)
    failed = [n for n in candidates if not n.ok]
    assert len(failed) == 5, [(n.id, n.error) for n in candidates]
    assert any("in training, after" in n.error for n in failed)
    assert all("characters cut" in n.error for n in failed)
    assert max(bodies) < MAX_PROMPT_BYTES, max(bodies)
    _, _, _, rows = read_tree(tree_file(tmp_path / "run"))  # the file as written, unparsed
    for record in map(json.loads, rows):
        assert len(record["thought"]) <= MAX_THOUGHT_CHARS
        assert len(record["error"] or "") <= MAX_ERROR_CHARS
        assert len(record["feedback"]) <= MAX_FEEDBACK_CHARS
        assert len(record["designer_data"].get("llm", {}).get("reply", "")) <= MAX_REPLY_CHARS
    assert any("characters cut" in n.thought for n in candidates)  # the huge thought
    assert all(len(str(v)) <= MAX_MESSAGE_CHARS for v in sandbox._smoke_outcomes.values())
    for node in candidates:
        assert child_prompt_bytes(node, tree) < MAX_PROMPT_BYTES

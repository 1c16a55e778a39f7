"""A whole search with the LLM designer against a real loopback chat-completions server."""

from __future__ import annotations

import fake_llm_server as fake
import gymnasium as gym
import pytest

import agents
import rf_gym
from rf_gym.designers import LLMDesigner

PRICES = {"fake-model": (2.0, 8.0)}


def search(server, cache_dir, executor, budget=4):
    designer = LLMDesigner(base_url=server.base_url, model="fake-model", prices=PRICES,
                           cache_dir=cache_dir, backoff_base=0.001, request_timeout=5.0)
    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=designer, budget=budget,
                   executor=executor)
    agent = agents.make("greedy", samples_per_iteration=2)
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(agent.act(obs, info))
        done = term or trunc
    return env.unwrapped.tree


def test_llm_search_records_usage_and_replays_from_cache(tmp_path, fake_executor, monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with fake.FakeLLMServer() as server:
        first = search(server, tmp_path / "cache", fake_executor)
        calls = server.request_count
        # propose + self-verify + thought-align per candidate
        assert calls == 3 * 4
        for node in first.candidates:
            assert node.ok and "compute_reward" in node.code
            assert node.prompt_tokens > 0 and node.completion_tokens > 0
            expected = (node.prompt_tokens * 2.0 + node.completion_tokens * 8.0) / 1e6
            assert node.cost == pytest.approx(expected)
            assert node.thought.startswith("Aligned thought")
            assert node.self_verify == pytest.approx(0.5)
        second = search(server, tmp_path / "cache", fake_executor)
        assert server.request_count == calls  # served entirely from the cache
    assert [n.code for n in second.nodes] == [n.code for n in first.nodes]
    assert all(n.cost == 0.0 for n in second.candidates)
    assert [n.prompt_tokens for n in second.nodes] == [n.prompt_tokens for n in first.nodes]


def test_llm_without_usable_code_becomes_a_failed_node(tmp_path, fake_executor, monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with fake.FakeLLMServer() as server:
        server.push(*[fake.Reply(fake.NO_CODE_REPLY)] * 4)
        designer = LLMDesigner(base_url=server.base_url, model="fake-model",
                               backoff_base=0.001, request_timeout=5.0)
        env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=designer, budget=2,
                       executor=fake_executor)
        obs, info = env.reset(seed=0)
        obs, reward, *_, info = env.step(agents.make("random").act(obs, info))
    assert info["node"]["status"] == "failed" and reward == 0.0
    assert "no usable reward code after 4 attempts" in info["node"]["error"]


PAPER_RUNS = {"mcts": 14, "greedy": 10, "evolutionary": 17, "random": 6, "learned": 4,
              "best-first": 6, "worst-first": 6, "init-only": 2}
"""Budgets that reach each searcher's every operator: MCTS's 6 inits and one 8-child
expansion, Eureka's second iteration, REvolve's second generation, a climber's 2 inits and
its 4 refinements."""


@pytest.mark.parametrize("agent", sorted(PAPER_RUNS))
def test_every_searcher_runs_its_paper_profile_with_the_llm(agent, tmp_path, monkeypatch):
    """Each searcher as its paper ran it, end to end through the lab: every request is a
    well-formed conversation with no template field left, in the profile's prompt set."""
    import re

    from doubles import fake_train

    from rf_gym import InlineExecutor
    from rf_gym.lab.runs import RunConfig, run_search

    builtin = {name for name in agents.list_agents()  # other tests register agents of theirs
               if agents.agent_class(name).__module__.startswith("agents.")}
    assert set(PAPER_RUNS) == builtin
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with fake.FakeLLMServer() as server:
        designer = LLMDesigner(base_url=server.base_url, model="fake-model",
                               backoff_base=0.001, request_timeout=5.0)
        cfg = RunConfig.of(task="cartpole-swingup", agent=agent, budget=PAPER_RUNS[agent],
                           reeval_seeds=0, report=False, run_dir=tmp_path / agent)
        summary = run_search(cfg, progress=False, designer=designer,
                             executor=InlineExecutor(fake_train))
        requests = list(server.requests)
    assert summary["failed"] == 0 and summary["profile"] == agents.paper_profile(agent)
    for body in requests:
        roles = [m["role"] for m in body["messages"]]
        assert roles[0] == "system" and roles[-1] == "user"
        assert all(a != b for a, b in zip(roles[1:], roles[2:], strict=False))
        for m in body["messages"]:
            assert not re.search(r"\$[a-z_]+\b", m["content"]), m["content"][:400]
    texts = "\n".join(body["messages"][-1]["content"] for body in requests)
    if agent == "mcts":
        assert "Reward function No.1" in texts and "e.g. [0.4]" in texts
        assert "evolved one from another" in texts and "entirely different" in texts
        from rf_gym.search.tree import SearchTree

        tree = SearchTree.load(tmp_path / agent)  # rated after training, RF-Agent's way
        assert {n.self_verify for n in tree.candidates} == {0.3}
        assert all(n.thought.startswith("Aligned thought") for n in tree.candidates)
    if agent == "greedy":
        assert any(len(b["messages"]) == 4 for b in requests)  # Eureka's reflection
    if agent == "evolutionary":
        assert "fitness score:" in texts

"""Search profiles against the official codes: retries and what is fed back, which LLM
features run and when, the score definitions, and the lab's choice of profile.

The expected behaviour is what the official codes do (RF-Agent ``rfagent_algo.py``
``simulation_parallel``: 9 tries, the original prompt at tries 1, 4 and 7, the others a
fresh prompt with the last failed code and its error, a crashed training retried too;
Eureka ``eureka.py``: one sample, no retry; REvolve ``main.py`` ``generate_valid_reward``:
10 regenerations from the same prompt, no error fed back). The LLM runs behind a real
loopback HTTP server; trainings are the search-logic test double (``doubles.fake_train``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from doubles import fake_train

import agents
import rf_gym
from rf_gym import InlineExecutor
from rf_gym.designers import LLMDesigner, ProgrammaticDesigner
from rf_gym.lab.runs import RunConfig
from rf_gym.meta.config import ConfigError, SearchConfig
from rf_gym.search.profiles import PROFILES, RetryPolicy, profile
from rf_gym.training import TrainingPlan, TrainingResult, combine_seeds, rescore

try:
    from tests import fake_llm_server as fake
except ImportError:
    import fake_llm_server as fake

PAPER = {"mcts": "rf-agent", "greedy": "eureka", "evolutionary": "revolve",
         "random": "controlled", "learned": "controlled", "best-first": "controlled",
         "worst-first": "controlled", "init-only": "controlled"}


@pytest.fixture(autouse=True)
def _no_key(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)


def llm_env(server, profile_name, budget=2, executor=None):
    designer = LLMDesigner(base_url=server.base_url, model="fake-model", backoff_base=0.001,
                           request_timeout=5.0)
    return gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=designer, budget=budget,
                    executor=executor or InlineExecutor(fake_train), profile=profile_name)


def init_step(env):
    obs, info = env.reset(seed=0)
    action = agents.make_action("init", 0, env.unwrapped.core.capacity)
    return env.step(action)[-1]["node"]


def user_texts(server):
    return [r["messages"][-1]["content"] for r in server.requests]


# ------------------------------------------------------------------ the lab's choice
@pytest.mark.parametrize("agent", agents.list_agents())
def test_every_searcher_runs_its_papers_profile_unless_controlled(agent):
    assert agent in PAPER, f"say which profile {agent} runs under --profile paper"
    assert RunConfig.of(agent=agent).search_config().profile == PAPER[agent]
    assert RunConfig.of(agent=agent, profile="controlled").search_config().profile == "controlled"
    assert agents.paper_profile(agent) == PAPER[agent]


def test_paper_is_the_one_default_and_resolves_where_the_searcher_is_known():
    """``profile`` is declared once, with one default: ``paper``. The lab resolves it to the
    searcher's own; a meta-environment made without naming its searcher runs ``controlled``."""
    assert SearchConfig().profile == RunConfig().search.profile == "paper"
    assert SearchConfig().search_profile.name == "controlled"
    env = gym.make(rf_gym.ENV_ID, budget=1, executor="inline")
    try:
        assert env.unwrapped.core.profile.name == "controlled"
    finally:
        env.close()
    resolved = SearchConfig().for_searcher(lambda name: agents.resolve_profile("mcts", name))
    assert resolved.profile == "rf-agent"


def test_profile_errors_name_the_choices():
    for bad in (lambda: SearchConfig(profile="rfagent"), lambda: RunConfig.of(profile="rfagent")):
        with pytest.raises(ConfigError, match="paper, controlled, rf-agent, eureka, revolve"):
            bad()
    with pytest.raises(ValueError, match="Did you mean 'rf-agent'"):
        profile("rfagent")


def test_features_follow_the_profile_and_can_be_switched():
    assert [PROFILES[n].self_verify for n in PROFILES] == ["before", "after", "off", "off"]
    assert [PROFILES[n].thought_align for n in PROFILES] == [True, True, False, False]
    on = SearchConfig(profile="eureka", self_verify=True, thought_align=True).search_profile
    assert (on.self_verify, on.thought_align) == ("before", True)
    off = SearchConfig(profile="rf-agent", self_verify=False).search_profile
    assert (off.self_verify, off.thought_align) == ("off", True)


def test_rf_agents_retry_schedule():
    retry = PROFILES["rf-agent"].retry
    fresh = [a + 1 for a in range(retry.attempts) if retry.fresh(a)]
    assert fresh == [1, 4, 7]  # RF-Agent: same_try_cnt resets the prompt after 3 failures
    assert [retry.since_fresh(a) for a in range(9)] == [0, 0, 0, 3, 3, 3, 6, 6, 6]
    with pytest.raises(ValueError, match="feedback must be one of"):
        RetryPolicy(2, "silent")


# ------------------------------------------------------------------ retries, by profile
def test_rf_agent_nine_tries_original_prompt_at_1_4_7_fixes_in_between():
    with fake.FakeLLMServer() as server:
        server.push(*[fake.Reply(fake.SYNTAX_ERROR_REPLY)] * 9)
        node = init_step(llm_env(server, "rf-agent"))
        requests = server.requests[:9]
    assert node["status"] == "failed" and "after 9 attempts" in node["error"]
    texts = [r["messages"][-1]["content"] for r in requests]
    for i in (0, 3, 6):
        assert texts[i] == texts[0] and "failed" not in texts[i]
        assert len(requests[i]["messages"]) == 2
    for i in (1, 2, 4, 5, 7, 8):
        assert "This reward function failed" in texts[i] and "never closed" in texts[i]
        assert "def compute_reward(state, action)" in texts[i]  # the failed code itself
        assert len(requests[i]["messages"]) == 2  # a fresh conversation, not the old one
    seeds = [r["seed"] for r in requests]
    assert len({seeds[0], seeds[3], seeds[6]}) == 3  # a restart is a new sample


def test_eureka_one_sample_no_retry():
    with fake.FakeLLMServer() as server:
        server.push(fake.Reply(fake.NO_CODE_REPLY))
        node = init_step(llm_env(server, "eureka"))
        assert server.request_count == 1  # no self-verify, no thought-align either
    assert node["status"] == "failed" and "after 1 attempt;" in node["error"]


def test_revolve_ten_blind_regenerations():
    with fake.FakeLLMServer() as server:
        server.push(*[fake.Reply(fake.FORBIDDEN_REPLY)] * 10)
        node = init_step(llm_env(server, "revolve"))
        requests = list(server.requests)
    assert len(requests) == 10 and node["status"] == "failed"
    assert all(r["messages"] == requests[0]["messages"] for r in requests)  # no error fed
    assert len({r["seed"] for r in requests}) == 10


def test_controlled_answers_each_error_in_the_conversation():
    with fake.FakeLLMServer() as server:
        server.push(*[fake.Reply(fake.FORBIDDEN_REPLY)] * 3, fake.Reply(fake.GOOD_REPLY))
        node = init_step(llm_env(server, "controlled"))
        fourth = server.requests[3]["messages"]
    assert node["status"] == "ok"
    assert [m["role"] for m in fourth] == ["system", "user"] + ["assistant", "user"] * 3
    assert all("'os'" in m["content"] for m in fourth[3::2])


@pytest.mark.parametrize(("name", "calls"), [("controlled", ["design", "verify", "align"]),
                                            ("rf-agent", ["design", "align", "verify"]),
                                            ("eureka", ["design"]), ("revolve", ["design"])])
def test_which_features_run_and_when(name, calls):
    """Controlled forecasts before training; RF-Agent aligns, then judges against an
    imagined expert, after training; Eureka and REvolve do neither."""
    with fake.FakeLLMServer() as server:
        assert init_step(llm_env(server, name))["status"] == "ok"
        kinds = []
        for text in user_texts(server):
            kinds.append("verify" if "Rating" in text or "expert" in text else
                         "align" if "design thought" in text or "too short" in text else
                         "design")
    assert kinds == calls


class FailsFirstTraining(ProgrammaticDesigner):
    """A designer whose first attempt at each candidate crashes its training."""

    def propose(self, request, tree):
        proposal = super().propose(request, tree)
        if request.attempt == 0:
            proposal.code += "\n# FAIL_TRAINING\n"
        return proposal


@pytest.mark.parametrize(("name", "status", "attempts"), [("rf-agent", "ok", 2),
                                                         ("controlled", "failed", 1),
                                                         ("eureka", "failed", 1)])
def test_a_crashed_training_is_designed_again_only_where_the_paper_did(name, status,
                                                                       attempts):
    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", designer=FailsFirstTraining(),
                   budget=2, executor=InlineExecutor(fake_train), profile=name)
    node = init_step(env)
    stored = env.unwrapped.tree[node["id"]]
    assert (node["status"], stored.designer_data["attempts"]) == (status, attempts)
    if status == "ok":
        assert "FAIL_TRAINING" not in stored.code


def test_resume_refuses_another_profile(tmp_path):
    kw = dict(task="cartpole-swingup", budget=2, executor=InlineExecutor(fake_train),
              run_dir=tmp_path)
    env = gym.make(rf_gym.ENV_ID, profile="rf-agent", **kw)
    env.reset(seed=0)
    env.close()
    again = gym.make(rf_gym.ENV_ID, profile="eureka", resume=True, **kw)
    with pytest.raises(ValueError, match="profile rf-agent, this run asks for eureka"):
        again.reset(seed=0)


# ------------------------------------------------------------------ score definitions
def result(seed, curve, final):
    return TrainingResult("cartpole-swingup", "program", True, final, final / 1000,
                          [final], {"score": curve}, 1000, 0.0, seed)


def test_peak_is_the_highest_point_of_each_seeds_training_curve():
    scale = lambda s: s / 1000  # noqa: E731
    one = rescore(result(0, [(500, 300.0), (1000, 250.0)], 200.0), "peak", scale)
    assert (one.score, one.scaled_score) == (300.0, 0.3)
    two = combine_seeds([result(0, [(500, 300.0)], 200.0), result(1, [(500, 100.0)], 50.0)],
                        scale)
    peak = rescore(two, "peak", scale)
    assert peak.seed_scores == [300.0, 100.0] and peak.score == 200.0
    assert rescore(two, "final", scale) is two
    empty = rescore(result(0, [], 120.0), "peak", scale)  # no episode finished: final
    assert empty.score == 120.0


def test_a_search_records_its_score_definition_per_node(fake_executor):
    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=2, executor=fake_executor,
                   score="peak")
    node = init_step(env)
    stored = env.unwrapped.tree[node["id"]]
    assert stored.score_kind == node["score_kind"] == "peak"
    assert stored.score == max(v for _, v in stored.curves["score"])
    assert env.unwrapped.tree.settings["score"] == "peak"


# ------------------------------------------------------------------ REvolve's mutation
@pytest.mark.parametrize("seed", range(6))
def test_revolve_mutation_changes_one_single_component(fake_executor, seed):
    env = gym.make(rf_gym.ENV_ID, task="cheetah-run", budget=3, executor=fake_executor,
                   profile="revolve")
    env.reset(seed=seed)
    cap = env.unwrapped.core.capacity
    env.step(agents.make_action("init", 0, cap))
    child = env.step(agents.make_action("mutation", 1, cap))[-1]["node"]
    tree = env.unwrapped.tree
    before = tree[1].designer_data["terms"]
    after = tree[child["id"]].designer_data["terms"]
    changed = sum(a != b for a, b in zip(before, after, strict=False))
    assert (len(after) == len(before) and changed == 1) or \
        (len(after) == len(before) - 1 and all(t in before for t in after))
    assert "one component" in tree[child["id"]].thought


def test_controlled_mutation_is_not_restricted_to_one_component(fake_executor):
    """Under the controlled profile a mutation may change several terms (the profiles
    differ where they should)."""
    counts = []
    for seed in range(8):
        env = gym.make(rf_gym.ENV_ID, task="cheetah-run", budget=3, executor=fake_executor)
        env.reset(seed=seed)
        cap = env.unwrapped.core.capacity
        env.step(agents.make_action("init", 0, cap))
        child = env.step(agents.make_action("mutation", 1, cap))[-1]["node"]
        tree = env.unwrapped.tree
        before, after = tree[1].designer_data["terms"], tree[child["id"]].designer_data["terms"]
        counts.append(sum(a != b for a, b in zip(before, after, strict=False))
                      + abs(len(before) - len(after)))
    assert max(counts) > 1


def test_every_profile_keeps_the_search_deterministic(fake_executor):
    for name in PROFILES:
        trees = []
        for _ in range(2):
            env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=8,
                           executor=InlineExecutor(fake_train), profile=name)
            obs, info = env.reset(seed=3)
            agent = agents.make("mcts", seed=3)
            done = False
            while not done:
                obs, _, done, _, info = env.step(agent.act(obs, info))
            trees.append([(n.code, n.score) for n in env.unwrapped.tree.nodes])
        assert trees[0] == trees[1], name
        assert np.isfinite([s for _, s in trees[0][1:]]).all()


def test_eurekas_reflection_is_the_parents_whole_reply_then_its_feedback():
    """Eureka's conversation: system, task, the reflected sample's full reply, and its
    training statistics with Eureka's fixed advice (four messages, never more)."""
    reply = f"Some reasoning first.\n\n{fake.GOOD_REPLY}\nA closing remark."
    with fake.FakeLLMServer() as server:
        server.push(fake.Reply(reply))
        env = llm_env(server, "eureka", budget=3)
        init_step(env)
        cap = env.unwrapped.core.capacity
        env.step(agents.make_action("mutation", 1, cap))
        messages = server.requests[1]["messages"]
    assert [m["role"] for m in messages] == ["system", "user", "assistant", "user"]
    assert messages[2]["content"] == reply
    assert "Values at 2 evenly spaced points" in messages[3]["content"]  # the double's two
    assert "If the task score stays near zero" in messages[3]["content"]
    assert "Analysis tips:" not in messages[3]["content"]  # rf_gym's own tips are not Eureka's


class FirstTrainingCrashes:
    """A training double whose first training of each node crashes in the reward."""

    def __init__(self):
        self.seen = set()

    def __call__(self, job):
        if job.job_id not in self.seen:
            self.seen.add(job.job_id)
            return TrainingResult.failed(job.task, "program", "ZeroDivisionError in the "
                                         "reward", job.seed, failure="reward_runtime")
        return fake_train(job)


def test_rf_agents_tries_are_shared_by_replies_and_trainings():
    """A rejected reply (try 1), a good one whose training crashes (try 2), then a fix
    prompt that shows the crash (try 3): three of the node's nine tries."""
    with fake.FakeLLMServer() as server:
        server.push(fake.Reply(fake.SYNTAX_ERROR_REPLY), fake.Reply(fake.GOOD_REPLY),
                    fake.Reply(fake.GOOD_REPLY))
        env = llm_env(server, "rf-agent", executor=InlineExecutor(FirstTrainingCrashes()))
        node = init_step(env)
        third = user_texts(server)[2]
    assert node["status"] == "ok"
    assert env.unwrapped.tree[node["id"]].designer_data["attempts"] == 3
    assert "the training failed: ZeroDivisionError in the reward" in third
    assert "This reward function failed" in third


def peaky_train(job):
    """``fake_train`` whose training curve peaks 100 above its final score, seed by seed."""
    parts = []
    for seed in job.training_seeds:
        one = fake_train(job.with_seeds([seed]))
        one.curves = {**one.curves, "score": [(500, one.score + 100.0), (1000, one.score)]}
        parts.append(one)
    return parts[0] if len(parts) == 1 else combine_seeds(parts, lambda s: s / 1000)


def test_racing_seeds_are_scored_by_the_runs_definition_too():
    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=10, score="peak",
                   intensify=True, executor=InlineExecutor(peaky_train))
    obs, info = env.reset(seed=0)
    agent = agents.make("greedy", samples_per_iteration=2)
    done = False
    while not done:
        obs, _, done, _, info = env.step(agent.act(obs, info))
    tree = env.unwrapped.tree
    raced = [n for n in tree.candidates if n.ok and len(n.seeds) > 1]
    assert raced, "no race happened: the test needs one"
    for node in raced:
        finals = [fake_train(one_seed_job(node.code, s)).score for s in node.seeds]
        assert node.seed_scores == pytest.approx([f + 100.0 for f in finals])


def one_seed_job(code, seed):
    """A job of ``code`` on one seed (what the double scores it by)."""
    from rf_gym import TrainJob

    return TrainJob("cartpole-swingup", code, TrainingPlan(1000, seeds=(seed,)))


def test_the_run_score_of_a_peak_search_is_the_peak_on_fresh_seeds_too(tmp_path):
    from rf_gym.lab.runs import RunConfig, run_search

    cfg = RunConfig.of(task="cartpole-swingup", agent="random", budget=3, score="peak",
                       reeval_seeds=2, report=False, run_dir=tmp_path / "run")
    summary = run_search(cfg, progress=False, executor=InlineExecutor(peaky_train))
    reeval, best = summary["reevaluation"], summary["best"]
    code = (tmp_path / "run" / "candidates" / f"{best['id']:04d}" / "reward.py").read_text()
    finals = [fake_train(one_seed_job(code, s)).score for s in reeval["seeds"]]
    assert reeval["scores"] == pytest.approx([f + 100.0 for f in finals])

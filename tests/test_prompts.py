"""The LLM designer's prompt sets: golden messages per profile, and the node order each
official code uses."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from llm_fixtures import TASK, fake, request, toy_tree

from rf_gym import MUTATION_VARIANTS, OPERATOR_NAMES
from rf_gym.designers import Attempt, DesignRequest, Proposal, prompting
from rf_gym.search.profiles import PROFILES
from rf_gym.search.tree import Node, SearchTree

GOLDEN = Path(__file__).parent / "golden" / "prompts"


@pytest.fixture
def tree() -> SearchTree:
    return toy_tree()


PROMPT_SETS = {"controlled": "controlled", "rf-agent": "rf-agent", "eureka": "eureka",
               "revolve": "revolve"}
"""Each prompt set, by the profile that uses it."""


def as_text(messages: list[dict]) -> str:
    return "\n".join(f"=== {m['role']}\n{m['content']}" for m in messages)


def rendered_prompts(tree: SearchTree, profile_name: str = "controlled") -> dict[str, str]:
    """Every message list a profile's designer sends: each operator (each mutation variant),
    the second attempt after a rejected reply, self-verify (before and after training) and
    thought-align."""
    prof = PROFILES[profile_name]
    out = {}
    for op in OPERATOR_NAMES:
        for variant in (MUTATION_VARIANTS if op == "mutation" else (None,)):
            name = f"{op}_{variant}" if variant else op
            out[name] = as_text(prompting.render_messages(request(tree, op, variant,
                                                                  profile=prof), tree))
    req = request(tree, "mutation", "mechanism", profile=prof)
    failed = [Attempt(fake.SYNTAX_ERROR_REPLY, "def compute_reward(", "line 3: x = (  -> "
                      "SyntaxError")]
    first = prompting.render_messages(req, tree)
    out["retry"] = as_text(prompting.attempt_messages(req, first, failed))
    proposal = Proposal(fake.GOOD_THOUGHT, fake.GOOD_CODE)
    out["self_verify"] = as_text(prompting.verify_messages(proposal, request(
        tree, "crossover", profile=prof)))
    out["self_verify_after"] = as_text(prompting.verify_messages(proposal, request(
        tree, "crossover", profile=prof), trained=tree[2]))
    out["thought_align"] = as_text(prompting.align_messages(tree[2], TASK, prof.prompts))
    return out


@pytest.mark.parametrize("profile_name", PROMPT_SETS)
def test_prompts_match_golden_files(tree, profile_name):
    """Golden prompts per profile: a change of any profile's prompts fails here."""
    update = os.environ.get("RF_GYM_UPDATE_GOLDEN") == "1"
    for name, text in rendered_prompts(tree, profile_name).items():
        path = GOLDEN / PROMPT_SETS[profile_name] / f"{name}.txt"
        if update:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        assert path.is_file(), f"missing {path}; run with RF_GYM_UPDATE_GOLDEN=1 to write it"
        assert text == path.read_text(encoding="utf-8"), f"{profile_name} {name} prompt " \
            "changed; rerun with RF_GYM_UPDATE_GOLDEN=1 if intended"


def test_prompts_carry_what_each_operator_needs(tree):
    prompts = rendered_prompts(tree)
    assert "Candidate" not in prompts["init"] and "toy-cartpole" in prompts["init"]
    assert "barely moves" in prompts["mutation_mechanism"]
    assert "mechanism" in prompts["mutation_mechanism"]
    assert "temperatures" in prompts["mutation_parameters"]
    assert "#2" in prompts["crossover"] and "#1" in prompts["crossover"]
    assert "#1 0.400 -> #2 0.550" in prompts["path_reasoning"]
    assert "failed: line 1" in prompts["different_thought"]
    assert "$" not in "".join(prompts.values())


def test_rf_agent_prompts_order_their_nodes_as_the_official_code():
    """RF-Agent ``rfagent_algo.py``: crossover and different-thought list the partners
    first and the acted-on node last; path reasoning walks from the oldest ancestor to the
    acted-on node; every node shows idea, code and training result, numbered from 1."""
    t = SearchTree("toy-cartpole", capacity=8)
    t.add(Node(1, 0, "init", thought="first idea", code=fake.GOOD_CODE, score=10.0,
               scaled_score=0.1, feedback="task score: 10"))
    t.add(Node(2, 1, "mutation", thought="second idea", code=fake.GOOD_CODE, score=20.0,
               scaled_score=0.2, feedback="task score: 20"))
    t.add(Node(3, 2, "mutation", thought="third idea", code=fake.GOOD_CODE, score=30.0,
               scaled_score=0.3, feedback="task score: 30"))
    rf = PROFILES["rf-agent"]

    def user(op, parents):
        req = DesignRequest(op, [t[i] for i in parents], TASK, 7, profile=rf)
        return prompting.render_messages(req, t)[-1]["content"]

    def order(text):
        return [text.index(w) for w in ("first idea", "second idea", "third idea") if w in text]

    crossover = user("crossover", [3, 1, 2])  # acted on 3, partners 1 and 2
    assert order(crossover) == sorted(order(crossover))  # 1, 2, then 3 last
    assert crossover.index("second idea") < crossover.index("Reward function No.3") < \
        crossover.index("third idea")
    path = user("path_reasoning", [3, 2, 1])  # the operator gives it nearest first
    assert order(path) == sorted(order(path))  # shown oldest first
    different = user("different_thought", [3, 1])
    assert different.index("first idea") < different.index("third idea")
    assert "staged" in different or "hierarchy" in different
    for text in (crossover, path, different):
        assert "Design idea:" in text and "Training result:" in text
        assert "task score: 30" in text and text.rstrip().endswith("Nothing else.")


# ------------------------------------------------------------------ missing templates
@pytest.fixture
def prompt_copy(tmp_path, monkeypatch) -> Path:
    """The prompt sets copied to a temporary folder that the loader reads instead."""
    copy = tmp_path / "prompts"
    shutil.copytree(Path(prompting.__file__).parent / "prompts", copy)
    monkeypatch.setattr(prompting, "PROMPTS", copy)
    prompting.load_prompt.cache_clear()
    yield copy
    prompting.load_prompt.cache_clear()


def every_profiles_prompts(tree: SearchTree) -> dict[tuple[str, str], str]:
    return {(p, name): text for p in PROMPT_SETS
            for name, text in rendered_prompts(tree, p).items()}


def test_borrowed_templates_are_the_controlled_sets_own(prompt_copy):
    """Every profile's set is declared, and a set borrows only what the controlled set has
    and it has not (a file of its own would never be read)."""
    assert {p.prompts for p in PROFILES.values()} == set(prompting.BORROWED)
    for prompt_set, names in prompting.BORROWED.items():
        for name in names:
            assert (prompt_copy / f"{name}.txt").is_file(), name
            assert not (prompt_copy / prompt_set / f"{name}.txt").exists(), (prompt_set, name)


def test_a_missing_template_is_an_error_naming_its_file_never_a_fallback(tree, prompt_copy):
    """Take away any one template: every profile's prompts either fail with an error naming
    the file and its set, or do not change (the file was not read); none quietly reads
    another set's template instead."""
    before = every_profiles_prompts(tree)
    read = 0
    for path in sorted(prompt_copy.rglob("*.txt")):
        text = path.read_text(encoding="utf-8")
        path.unlink()
        prompting.load_prompt.cache_clear()
        try:
            assert every_profiles_prompts(tree) == before, path
        except prompting.MissingPromptError as exc:
            read += 1
            assert str(path) in str(exc) and f"{path.stem!r}" in str(exc), str(exc)
        finally:
            path.write_text(text, encoding="utf-8")
    assert read >= len(list(prompt_copy.rglob("*/*.txt")))  # not vacuous


def test_missing_templates_name_their_set_and_what_it_borrows(prompt_copy):
    (prompt_copy / "thought_align.txt").unlink()
    with pytest.raises(prompting.MissingPromptError, match="'eureka' prompt set, which "
                       "borrows it from the controlled set"):
        prompting.load_prompt("thought_align", "eureka")
    with pytest.raises(prompting.MissingPromptError,
                       match="which borrows only self_verify, thought_align"):
        prompting.load_prompt("crossover", "eureka")  # neither its own nor borrowed
    with pytest.raises(ValueError, match="unknown prompt set 'eurkea'"):
        prompting.load_prompt("system", "eurkea")

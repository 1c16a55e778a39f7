"""What each paper's runs did, where it changes a comparison: how a candidate is scored, how
long the final re-evaluation trains, and how the environment is shown to the model.

Each expectation follows the official code named in its docstring; the numbers are worked
out by hand from that code's formulas. Trainings are the search-logic test double
(``doubles.fake_train`` and variants of it): these tests are about what is asked of a
training and how its curve is read, not about PPO.
"""

from __future__ import annotations

import ast
import re

import gymnasium as gym
import pytest
from doubles import fake_train
from llm_fixtures import TASK, request, toy_tree

import agents
import envs
import rf_gym
from envs.spec import StateVariable, TaskSpec
from rf_gym import InlineExecutor
from rf_gym.designers import prompting
from rf_gym.designers.environment_code import observation_code
from rf_gym.lab.compare import CompareConfig, compare
from rf_gym.lab.runs import RunConfig, run_search
from rf_gym.meta.config import ConfigError, SearchConfig
from rf_gym.search.profiles import PROFILES
from rf_gym.search.schema import LEGACY_PROFILE, stored_profile
from rf_gym.search.scoring import rescore, window_mean
from rf_gym.training import TrainingPlan, TrainingResult, combine_seeds


def result(seed, points, final):
    return TrainingResult("cartpole-swingup", "program", True, final, final / 1000, [final],
                          {"score": list(points)}, 1000, 0.0, seed)


# ------------------------------------------------------------------ scores
def test_each_paper_profile_scores_a_candidate_as_its_paper_did():
    """RF-Agent (``rfagent_algo.py``, ``simulation_parallel``) keeps the maximum of the
    ``consecutive_successes`` curve as a node's task score, and Eureka (``eureka.py``) the
    maximum of the same curve as a sample's success; REvolve (``modules.py``,
    ``RewardFunctionEvaluation.evaluate_behavior``) takes ``return_score`` of
    ``rl_agent/evaluate.py``, the mean of its log around its maximum. The controlled profile
    keeps the final evaluation."""
    assert {n: p.score for n, p in PROFILES.items()} == {
        "controlled": "final", "rf-agent": "peak", "eureka": "peak", "revolve": "window"}
    for name, kind in (("rf-agent", "peak"), ("revolve", "window"), ("controlled", "final")):
        assert SearchConfig(profile=name).score_kind == kind
        assert SearchConfig(profile=name, score="final").score_kind == "final"  # an override
    with pytest.raises(ConfigError, match="one of final, peak, window, or None"):
        SearchConfig(score="best")


def test_the_window_is_the_mean_around_the_first_maximum():
    """REvolve ``rl_agent/evaluate.py``, ``calculate_average_around_max``: the index of the
    first maximum (``values.index(max(values))``), then the mean of the slice from the index
    minus the window to the index plus the window, both ends clipped to the curve."""
    assert window_mean([1.0, 5.0, 3.0, 5.0, 0.0]) == pytest.approx(3.0)  # (1 + 5 + 3) / 3
    assert window_mean([9.0, 1.0, 2.0]) == pytest.approx(5.0)  # clipped at the start
    assert window_mean([2.0, 4.0, 9.0]) == pytest.approx(6.5)  # and at the end
    assert window_mean([7.0]) == 7.0
    assert window_mean([1.0, 2.0, 8.0, 4.0, 6.0], half=2) == pytest.approx(4.2)


def test_window_scores_each_seed_on_its_own_curve_then_averages():
    scale = lambda s: s / 1000  # noqa: E731
    one = rescore(result(0, [(1, 100.0), (2, 400.0), (3, 100.0)], 50.0), "window", scale)
    assert one.score == pytest.approx(200.0) and one.scaled_score == pytest.approx(0.2)
    two = combine_seeds([result(0, [(1, 300.0), (2, 0.0)], 10.0),
                         result(1, [(1, 0.0), (2, 100.0)], 20.0)], scale)
    windowed = rescore(two, "window", scale)
    assert windowed.seed_scores == pytest.approx([150.0, 50.0]) and windowed.score == 100.0
    assert rescore(result(0, [], 120.0), "window", scale).score == 120.0  # no episode ended
    failed = TrainingResult.failed("cartpole-swingup", "program", "boom", 0)
    assert rescore(failed, "window", scale) is failed


def test_a_revolve_search_scores_and_records_the_window():
    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=2, profile="revolve",
                   executor=InlineExecutor(fake_train))
    env.reset(seed=0)
    node = env.step(agents.make_action("init", 0, env.unwrapped.core.capacity))[-1]["node"]
    stored = env.unwrapped.tree[node["id"]]
    curve = [v for _, v in stored.curves["score"]]  # the double's: half the score, then all
    assert stored.score_kind == "window" == env.unwrapped.tree.settings["score"]
    assert stored.score == pytest.approx((curve[0] + curve[1]) / 2)


# ------------------------------------------------------------------ final frames
class FramesSeen:
    """``fake_train`` that notes the frames each job asked for."""

    def __init__(self):
        self.frames = []

    def __call__(self, job):
        self.frames.append(job.frames)
        return fake_train(job)


@pytest.mark.parametrize("agent, profile, final", [
    ("greedy", "paper", "task"), ("mcts", "paper", "task"), ("evolutionary", "paper", "task"),
    ("greedy", "controlled", "search"), ("random", "paper", "search")])
def test_the_final_reevaluation_trains_as_long_as_the_papers_did(tmp_path, agent, profile,
                                                                  final):
    """RF-Agent (``rfagent.py``) retrains its best with ``max_iterations`` set to
    ``test_max_iterations``, the benchmark's own length, the search's being often half of
    it; Eureka (``eureka.py``) launches its final runs without the search's
    ``max_iterations``, so they train for the task's default. The search here is 2,048
    frames a candidate; the re-evaluation of a paper profile trains for the task's default
    frames, a controlled run's for the search's."""
    seen = FramesSeen()
    cfg = RunConfig.of(task="cartpole-swingup", agent=agent, profile=profile, budget=2,
                       frames_per_candidate=2048, reeval_seeds=2, slots=2, report=False,
                       run_dir=tmp_path / "run")
    summary = run_search(cfg, progress=False, executor=InlineExecutor(seen))
    want = envs.make_task("cartpole-swingup").frames() if final == "task" else 2048
    assert seen.frames[:2] == [2048, 2048]  # the search's candidates
    assert set(seen.frames[2:]) == {trained(want)} and summary["reevaluation"]["frames"] == want


def trained(frames: int) -> int:
    """The frames a cartpole-swingup training asked for ``frames`` runs: whole batches."""
    return TrainingPlan(frames).for_task("cartpole-swingup").frames


def test_a_run_stored_before_profiles_held_scores_resumes_as_it_ran():
    """A stored profile without these settings scored by the run's ``score`` option and
    re-evaluated at the search's frames: the controlled profile reads back as today's, a
    paper profile as what it was, which differs from today's (a resume says so)."""
    old = {k: v for k, v in PROFILES["controlled"].to_dict().items() if k not in LEGACY_PROFILE}
    assert stored_profile(old) == PROFILES["controlled"].to_dict()
    assert stored_profile(None) == PROFILES["controlled"].to_dict()
    old_rf = {k: v for k, v in PROFILES["rf-agent"].to_dict().items() if k not in LEGACY_PROFILE}
    assert stored_profile(old_rf) != PROFILES["rf-agent"].to_dict()
    assert stored_profile(old_rf)["reeval_frames"] == "search"


# ------------------------------------------------------------------ the environment as code
@pytest.mark.parametrize("profile_name", ["rf-agent", "eureka", "revolve"])
def test_paper_prompts_show_the_environment_as_code(profile_name):
    """Eureka (``utils/prompts/initial_user.txt``) and RF-Agent
    (``utils/prompts_rfagent/initial_user.txt``) put the task's observation source
    (``envs/*/<task>_obs.py``: the class cut down to ``compute_observations``) into the
    first user prompt; REvolve (``prompts/env_input``) appends the environment class with
    its ``_get_obs`` to the system prompt. Each paper set shows the state as such a class
    in a Python block, every variable assigned in it; the controlled set keeps its table."""
    tree = toy_tree()
    text = "\n".join(m["content"] for m in prompting.render_messages(
        request(tree, "init", profile=PROFILES[profile_name]), tree))
    block = re.search(r"```python\n(class ToyCartpole:.*?)\n```", text, re.S)
    assert block, text
    ast.parse(block.group(1))  # valid Python
    for name in TASK.state_variables:
        assert f'state["{name}"] = self.{name}' in block.group(1)
    assert "- state['cart_position']" not in text  # the code, not the table
    controlled = "\n".join(m["content"] for m in prompting.render_messages(
        request(tree, "init"), tree))
    assert "- state['cart_position'] (scalar [m])" in controlled and "class " not in controlled


def test_the_environment_code_of_a_task_a_user_registers():
    """Made from the declared state variables alone: any task gets one, with each shape,
    unit and meaning, and nothing of a simulator or a native reward."""
    task = TaskSpec(name="3d-arm.reach", description="Reach the target.", action_dim=3,
                    observation_dim=4, episode_length=10, score_reduction="sum",
                    score_range=(0.0, 1.0), factory=lambda: None,
                    state_variables={
                        "tip_to_target": StateVariable("tip_to_target", (3,),
                                                       "Vector from the fingertip to the "
                                                       "target. " * 8, "m"),
                        "joint-angles": StateVariable("joint-angles", (2, 2), "Angles.")})
    code = observation_code(task)
    ast.parse(code)
    assert code.startswith("class Task3dArmReach:") and "[B, 3] with entries" in code
    assert 'state["tip_to_target"] = self.tip_to_target  # shape [B, 3]' in code
    assert "state[\"joint-angles\"] = self.read('joint-angles')  # shape [B, 2, 2]" in code
    assert "[m]" in code and max(map(len, code.splitlines())) <= 96


@pytest.mark.parametrize("profile, final", [("paper", "task"), ("controlled", "search")])
def test_a_comparison_reevaluates_every_arm_and_its_references_at_one_length(tmp_path,
                                                                             profile, final):
    """Under ``--profile paper`` mcts re-evaluates at the task's default frames and random
    (no paper) at the search's; a comparison of the two trains every re-evaluation and the
    native and sparse references for the same frames, the longer, and its table says so."""
    seen = FramesSeen()
    cfg = CompareConfig.of(tasks=("cartpole-swingup",), agents=("mcts", "random"), seeds=(0,),
                           budget=2, slots=2, frames_per_candidate=2048, reeval_seeds=2,
                           profile=profile, run_dir=tmp_path)
    result = compare(cfg, progress=False, executor=InlineExecutor(seen))
    want = envs.make_task("cartpole-swingup").frames() if final == "task" else 2048
    assert [run["reevaluation"]["frames"] for run in result["runs"]] == [want, want]
    assert result["references"]["cartpole-swingup"]["frames"] == want
    assert result["reeval_frames"] == {"cartpole-swingup": want}
    assert set(seen.frames) == {2048, trained(want)}  # the searches' candidates and the rest
    assert f"cartpole-swingup {want:,}" in (tmp_path / "per_task.md").read_text()


@pytest.mark.parametrize("arms, want, searched", [
    (("mcts", "greedy"), "peak", {"peak"}),
    (("mcts", "evolutionary"), "final", {"peak", "window"})])
def test_a_comparison_scores_every_arm_and_its_references_by_one_definition(
        tmp_path, arms, want, searched):
    """RF-Agent and Eureka both score the best point of a training curve, REvolve a window
    around it: arms that share a definition are re-evaluated by it, arms that do not by the
    final evaluation, and the references with them, so that one table compares like with
    like. Each run's search still scores as its paper did."""
    cfg = CompareConfig.of(tasks=("cartpole-swingup",), agents=arms, seeds=(0,), budget=2,
                           slots=2, frames_per_candidate=2048, reeval_seeds=2, profile="paper",
                           run_dir=tmp_path)
    result = compare(cfg, progress=False, executor=InlineExecutor(FramesSeen()))
    assert [run["reevaluation"]["score"] for run in result["runs"]] == [want, want]
    assert {run["score_kind"] for run in result["runs"]} == searched
    assert result["reeval_score"] == {"cartpole-swingup": want}
    assert f"scored {want}" in (tmp_path / "per_task.md").read_text()


# ------------------------------------------------------------------ curve length
def test_the_score_curve_has_the_points_that_curve_points_counts():
    """A real training: the copies start together, so their 1,000-step episodes end in the
    same batch and each time limit adds one point to the ``score`` curve."""
    from rf_gym.search.scoring import curve_points
    from rf_gym.training import PPOConfig, train

    ppo = PPOConfig(num_envs=4, frames_per_batch=512, minibatch_size=256, epochs=1,
                    eval_episodes=1)
    spec = envs.make_task("cartpole-balance")
    for frames in (3584, 8192):
        got = train(spec, "native", TrainingPlan(frames, ppo=ppo)).curves.get("score", [])
        assert len(got) == curve_points(frames, 4, spec.episode_length) == frames // 4000


@pytest.mark.parametrize("agent", agents.list_agents())
def test_a_run_whose_score_curve_is_too_short_for_its_score_is_warned_of(agent):
    """At 100,000 frames a pendulum-swingup training's curve has one point: a search scored
    from the curve (a paper profile's ``peak`` or ``window``) is warned of, with the frames
    that give it three points; a search scored ``final`` is not."""
    from rf_gym.lab.run_config import RunConfig
    from rf_gym.search.scoring import CURVE_SCORES

    short = RunConfig.of(agent=agent, task="pendulum-swingup", frames_per_candidate=100_000)
    warning = short.score_warning()
    if short.search_config().score_kind in CURVE_SCORES:
        assert warning.startswith(f"pendulum-swingup, agent {agent}: candidates are scored")
        assert "the curve has 1 point" in warning and "--frames-per-candidate 192,000" in warning
    else:
        assert warning is None
    assert short.replace(search=short.search.replace(score="final")).score_warning() is None
    assert RunConfig.of(agent=agent, task="pendulum-swingup",
                        frames_per_candidate=192_000).score_warning() is None


@pytest.mark.parametrize("task", envs.list_tasks())
def test_a_paper_run_at_a_tasks_default_frames_is_warned_of_only_when_its_curve_is_short(task):
    from rf_gym.lab.run_config import RunConfig
    from rf_gym.search.scoring import MIN_CURVE_POINTS, curve_points

    spec = envs.make_task(task)
    points = curve_points(spec.frames(), 64, spec.episode_length)
    warning = RunConfig.of(agent="mcts", task=task).score_warning()
    assert (warning is not None) == (points < MIN_CURVE_POINTS), (task, points, warning)


def test_a_comparison_warns_once_of_each_arm_whose_score_curve_is_too_short(tmp_path):
    cfg = CompareConfig.of(tasks=("cartpole-swingup",), agents=("mcts", "random", "greedy"),
                           seeds=(0, 1), budget=3, slots=2, frames_per_candidate=2048,
                           reeval_seeds=0, run_dir=tmp_path)
    told = []
    compare(cfg, progress=False, executor=InlineExecutor(FramesSeen()), on_warning=told.append)
    assert [w.split(":")[0] for w in told] == ["cartpole-swingup, agent mcts",
                                               "cartpole-swingup, agent greedy"]
    assert all("the curve has 0 points" in w and "scored 'final', not as asked" in w
               for w in told)

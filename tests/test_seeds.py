"""k seeds per candidate: trained together, each seed exactly its own training; scored as a
mean with its spread; stored per seed; raced against the incumbent.

The trainings here are real (short) PPO runs; the search tests use the seed-aware test double
``seeded_train`` (search logic only, never a reported number).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from doubles import seeded_train

import envs
from rf_gym import InlineExecutor, RewardDesignEnv, TrainJob
from rf_gym.executors.cache import CachedExecutor, TrainingCache
from rf_gym.meta.core import training_seeds
from rf_gym.meta.intensify import paired_scores, race
from rf_gym.reward import compile_reward
from rf_gym.search.tree import Node
from rf_gym.training import PPOConfig, TrainingPlan, TrainingResult, train

TINY = PPOConfig(num_envs=4, frames_per_batch=128, minibatch_size=64, epochs=1,
                 eval_episodes=2)
FRAMES = 256

STATEFUL = """
calls = [0]

def compute_reward(state, action):
    calls[0] += 1  # module state: a seed must never see another seed's calls
    upright = (state["pole_angle_cos"] + 1.0) / 2.0
    jitter = 0.01 * torch.rand_like(upright)  # the program's own random stream
    bonus = upright * (1.0 + 0.001 * calls[0])
    return bonus + jitter, {"upright": upright, "jitter": jitter}
"""


def _same(a: TrainingResult, b: TrainingResult) -> None:
    assert a.ok and b.ok, (a.error, b.error)
    assert a.seed == b.seed
    assert a.eval_scores == b.eval_scores
    assert a.curves == b.curves
    assert a.score == b.score


@pytest.mark.parametrize("task", envs.list_tasks())
def test_seed_i_of_a_k_seed_job_is_the_one_seed_training_with_that_seed(task):
    """Every seed of a k-seed job trains exactly (bit for bit) what a training on that seed
    alone trains: same curves, same evaluation episodes, same score."""
    reward = "native" if envs.make_task(task).has_native_reward else "sparse"
    together = train(task, reward, TrainingPlan(frames=FRAMES, seeds=(11, 5), ppo=TINY))
    assert together.ok, together.error
    assert together.seeds == [11, 5] and len(together.seed_results) == 2
    for part in together.seed_results:
        _same(part, train(task, reward, TrainingPlan(frames=FRAMES, seeds=(part.seed,), ppo=TINY)))
    assert together.seed_scores == [r.score for r in together.seed_results]
    assert together.score == pytest.approx(np.mean(together.seed_scores))
    assert together.score_se == pytest.approx(np.std(together.seed_scores, ddof=1) / 2**0.5)


def test_a_reward_program_gets_its_own_instance_and_random_stream_per_seed():
    """A program with module state and random draws: each seed's instance counts only its
    own calls and draws from its own stream, so each seed of the job is still its one-seed
    training."""
    spec = envs.make_task("cartpole-swingup")

    def program():
        compiled = compile_reward(STATEFUL, spec, smoke_test=False)
        compiled.component_names = ("upright", "jitter")  # as a worker sets them
        return compiled

    together = train(spec, program(), TrainingPlan(frames=FRAMES, seeds=(3, 4, 9), ppo=TINY))
    assert together.ok, together.error
    for part in together.seed_results:
        _same(part, train(spec, program(), TrainingPlan(FRAMES, (part.seed,), ppo=TINY)))
    assert "component/upright" in together.curves


def test_a_reward_failing_on_one_seed_fails_the_job_and_names_that_seed():
    """A reward that raises on a draw of its own random stream: the k-seed job fails (its
    seeds share one simulator, so they stop together), its error names the seed whose data
    it failed on, and that seed's own training fails too."""
    spec = envs.make_task("cartpole-swingup")
    code = ("def compute_reward(state, action):\n"
            "    if float(torch.rand(())) < 0.01:\n"
            "        raise ValueError('unlucky draw')\n"
            "    return state['pole_angle_cos'], {}\n")
    result = train(spec, compile_reward(code, spec, smoke_test=False),
                   TrainingPlan(frames=FRAMES * 4, seeds=(1, 2), ppo=TINY))
    assert not result.ok and result.failure == "reward_runtime"
    assert result.seeds == [1, 2]
    named = [s for s in (1, 2) if f"seed {s}," in result.error]
    assert len(named) == 1, result.error
    alone = train(spec, compile_reward(code, spec, smoke_test=False),
                  TrainingPlan(frames=FRAMES * 4, seeds=(named[0],), ppo=TINY))
    assert not alone.ok and "unlucky draw" in alone.error


def test_a_nan_in_one_seeds_batch_never_reaches_another_seeds_parameters():
    """Each seed has its own loss, optimizer, gradient clipping and advantage normalization:
    a NaN in one seed's batch leaves every other seed's update exactly as without it."""
    from rf_gym.training.ppo import build_learner
    from rf_gym.training.trainer import training_rollout

    spec = envs.make_task("cartpole-swingup")
    cfg = TINY.for_task(spec.ppo_defaults)

    def updated(poison: bool) -> list[list[torch.Tensor]]:
        rollout = training_rollout(spec, "native", cfg, [0, 1])
        members = []
        for slot, seed in enumerate((0, 1)):
            torch.manual_seed(seed)
            members.append(build_learner(spec.observation_dim, spec.action_dim, cfg,
                                         torch.device("cpu"), seed, slot))
        from rf_gym.training.sampler import GaussianSampler
        sampler = GaussianSampler([m[0] for m in members],
                                  generators=[torch.Generator().manual_seed(s) for s in (0, 1)])
        blocks, _ = rollout.collect_blocks(sampler, cfg.frames_per_batch // cfg.num_envs)
        rollout.close()
        if poison:
            blocks[1]["next", "reward"][0, 0] = math.nan
        for (_, _, updater), block in zip(members, blocks, strict=True):
            updater.update(block)
        return [[p.detach().clone() for p in m[0].parameters()] for m in members]

    clean, poisoned = updated(False), updated(True)
    assert all(torch.equal(a, b) for a, b in zip(clean[0], poisoned[0], strict=True))
    assert any(torch.isnan(p).any() for p in poisoned[1])


def test_bad_seed_arguments_are_refused_with_what_is_allowed():
    """A plan's seeds are one tuple: a count, no seed, or a repeated seed is refused."""
    for seeds, words in ((2, "sequence of seeds"), ((), "at least one"), ((3, 3), "differ")):
        with pytest.raises(ValueError, match=words):
            TrainingPlan(frames=FRAMES, seeds=seeds, ppo=TINY)
    with pytest.raises(ValueError, match="resolved for 'cartpole-swingup'"):
        train("pendulum-swingup", "native", TrainingPlan(FRAMES).for_task("cartpole-swingup"))


class _Counting(InlineExecutor):
    def __init__(self) -> None:
        super().__init__(train_fn=seeded_train)
        self.jobs: list[TrainJob] = []

    def run_iter(self, jobs):
        self.jobs += list(jobs)
        return super().run_iter(jobs)


def test_the_cache_stores_seeds_one_by_one_and_a_k_seed_job_trains_only_the_new_ones(tmp_path):
    inner = _Counting()
    executor = CachedExecutor(inner, TrainingCache(tmp_path))
    code = "def compute_reward(state, action):\n    return state['pole_angle_cos'], {}\n"
    one = TrainJob("cartpole-swingup", code, TrainingPlan(FRAMES, seeds=(7,)))
    (alone,) = executor.run([one])
    pair = TrainJob("cartpole-swingup", code, TrainingPlan(FRAMES, seeds=(7, 8)))
    (both,) = executor.run([pair])
    assert [j.training_seeds for j in inner.jobs] == [(7,), (8,)]  # seed 7 came from the cache
    assert both.seed_scores[0] == alone.score
    assert both.seed_scores == seeded_train(pair).seed_scores
    (again,) = executor.run([TrainJob("cartpole-swingup", code, TrainingPlan(FRAMES, seeds=(8,)))])
    assert len(inner.jobs) == 2 and again.score == both.seed_scores[1]
    executor.close()


def _env(tmp_path=None, **options) -> RewardDesignEnv:
    return RewardDesignEnv(task="cartpole-swingup", budget=6,
                           executor=InlineExecutor(train_fn=seeded_train),
                           run_dir=tmp_path, **options)


def test_a_k_seed_node_keeps_every_seed_in_the_tree_and_the_observation(tmp_path):
    """Node score = mean of its seeds' scores (on the run's common seeds), with the
    standard error; stored in SQLite and reloaded; the observation carries the scaled
    standard error and the seeds trained."""
    from rf_gym.search.tree import SearchTree

    env = _env(tmp_path, seeds_per_candidate=3)
    obs, _ = env.reset(seed=5)
    obs, *_ = env.step({"operator": 0, "node": 0})
    node = env.unwrapped.core.tree[1]
    assert node.seeds == training_seeds(5, 3) and len(node.seed_scores) == 3
    assert node.score == pytest.approx(np.mean(node.seed_scores))
    assert node.score_se == pytest.approx(np.std(node.seed_scores, ddof=1) / 3**0.5)
    assert obs["seeds"][1] == 3 and obs["seeds"][0] == 0
    assert obs["score_se"][1] == pytest.approx(node.score_se / 1000.0, rel=1e-6)
    assert env.observation_space.contains(obs)
    env.close()
    loaded = SearchTree.load(tmp_path)
    assert loaded[1] == node and loaded[1].seed_scores == node.seed_scores


# ------------------------------------------------------------------------ racing
TABLE = {"A": [10, 10, 10, 10, 10, 10], "B": [20, 0, 0, 0, 0, 0], "C": [30, 30, 30, 30, 30, 30],
         "D": [40, 5, 40, 40, 40, 40]}
"""Score of each reward ("code") on each of the run's common seeds, by seed index."""


def _table_train(job: TrainJob) -> TrainingResult:
    from rf_gym.training import combine_seeds

    spec = envs.make_task(job.task)
    order = training_seeds(0, 8)
    parts = []
    for seed in job.training_seeds:
        score = float(TABLE[job.code][order.index(seed)])
        parts.append(TrainingResult(spec.name, "program", True, score, spec.scale_score(score),
                                    [score], {}, FRAMES, 0.0, seed))
    return combine_seeds(parts, spec.scale_score)


def _racing_core(max_seeds: int = 4):
    env = RewardDesignEnv(task="cartpole-swingup", budget=8, intensify=True,
                          intensify_max_seeds=max_seeds,
                          executor=InlineExecutor(train_fn=_table_train))
    env.reset(seed=0)
    return env, env.unwrapped.core


def _add(core, code: str) -> Node:
    seed = core.seeds_for(1)
    result = _table_train(TrainJob(core.task, code, TrainingPlan(FRAMES, seeds=(seed[0],))))
    node = Node(len(core.tree), 0, "init", code=code, score=result.score,
                scaled_score=result.scaled_score, seeds=list(result.seeds),
                seed_scores=result.scores_by_seed(), seed=seed[0])
    return core.tree.add(node)


def _race(core, node: Node) -> bool:
    return race(core.tree, node, core.lifecycle, core.seeds_for)


def test_a_challenger_ahead_on_one_seed_is_raced_and_rejected_on_the_next():
    env, core = _racing_core()
    tree = core.tree
    a = _add(core, "A")
    assert _race(core, a) and tree.best().id == a.id  # the first becomes the incumbent
    b = _add(core, "B")
    assert not _race(core, b)
    assert tree.best().id == a.id and tree.incumbent == a.id
    a, b = tree[a.id], tree[b.id]  # a race puts the nodes it rescored in the tree
    assert a.seed_scores == [10, 10] and b.seed_scores == [20, 0]  # the incumbent gained one
    assert paired_scores(b, a) == ([20, 0], [10, 10])
    env.close()


def test_a_better_challenger_gets_every_incumbent_seed_in_doubling_chunks_and_wins():
    env, core = _racing_core()
    tree = core.tree
    a = _add(core, "A")
    _race(core, a)
    assert _race(core, _add(core, "B")) is False  # a has 2 seeds now
    c = _add(core, "C")
    assert _race(core, c)
    a, c = tree[a.id], tree[c.id]
    assert len(a.seeds) == 3 and c.seeds == a.seeds  # 1 seed, then +1, then +1 (capped)
    assert tree.best().id == c.id and c.score == 30
    d = _add(core, "D")  # ahead on its first seed, behind on its second: rejected at once
    assert not _race(core, d)
    assert tree[d.id].seed_scores == [40, 5] and len(tree[c.id].seeds) == 4
    assert tree.best().id == c.id
    env.close()


def test_racing_stops_at_the_seed_cap():
    env, core = _racing_core(max_seeds=2)
    tree = core.tree
    a = _add(core, "A")
    _race(core, a)
    c = _add(core, "C")
    assert _race(core, c) and len(tree[a.id].seeds) == 2 and len(tree[c.id].seeds) == 2
    d = _add(core, "D")
    assert not _race(core, d) and len(tree[c.id].seeds) == 2  # at the cap, the incumbent stays
    env.close()


def test_a_node_rescored_by_a_race_is_a_new_node_in_its_place():
    """Nodes are immutable: the race leaves the node it was given as it was."""
    env, core = _racing_core()
    a = _add(core, "A")
    _race(core, a), _race(core, _add(core, "B"))
    assert a.seed_scores == [10] and core.tree[a.id].seed_scores == [10, 10]
    assert core.tree[a.id].depth == a.depth == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.score = 0.0
    env.close()


@pytest.mark.parametrize("intensify", [False, True], ids=["k2", "k2-intensify"])
def test_a_k_seed_search_resumes_to_the_uninterrupted_tree(tmp_path, intensify):
    options = dict(seeds_per_candidate=2, intensify=intensify)
    whole = _env(tmp_path / "whole", **options)
    whole.reset(seed=3)
    for _ in range(4):
        whole.step({"operator": 0, "node": 0})
    half = _env(tmp_path / "half", **options)
    half.reset(seed=3)
    for _ in range(2):
        half.step({"operator": 0, "node": 0})
    half.close()
    resumed = _env(tmp_path / "half", resume=True, **options)
    resumed.reset(seed=3)
    for _ in range(2):
        resumed.step({"operator": 0, "node": 0})
    a, b = whole.unwrapped.core.tree, resumed.unwrapped.core.tree
    assert a.nodes == b.nodes and a.incumbent == b.incumbent
    whole.close()
    resumed.close()
    with pytest.raises(ValueError, match="seeds_per_candidate"):
        _env(tmp_path / "half", resume=True, seeds_per_candidate=3).reset(seed=3)


def test_with_racing_the_meta_reward_is_the_change_in_the_incumbents_mean():
    env = _env(intensify=True, seeds_per_candidate=1)
    env.reset(seed=1)
    core = env.unwrapped.core
    total = 0.0
    for _ in range(6):
        before = core.tree.best_scaled_score()
        _, reward, *_ = env.step({"operator": 0, "node": 0})
        total += reward
        assert reward == pytest.approx(core.tree.best_scaled_score() - before)
    best = core.tree.best()
    assert best.id == core.tree.incumbent
    assert total == pytest.approx(best.scaled_score)
    for node in core.tree.candidates:  # every score is the mean of the seeds it has
        assert node.score == pytest.approx(np.mean(node.seed_scores))
        assert node.seed_scores == [
            seeded_train(TrainJob(core.task, node.code, TrainingPlan(1, seeds=(s,)))).score
            for s in node.seeds]
    env.close()


SETTINGS = {"k2": dict(seeds_per_candidate=2),
            "k2-intensify": dict(seeds_per_candidate=2, intensify=True, intensify_max_seeds=4)}


@pytest.mark.parametrize("setting", SETTINGS)
@pytest.mark.parametrize("name", __import__("agents").list_agents())
def test_every_agent_completes_a_k_seed_search_on_both_front_ends(name, setting):
    import gymnasium as gym

    import agents
    import rf_gym

    executor = InlineExecutor(train_fn=seeded_train)
    env = gym.make(rf_gym.ENV_ID, task="cartpole-swingup", budget=6, executor=executor,
                   **SETTINGS[setting])
    obs, info = env.reset(seed=0)
    agent = agents.make(name, seed=0)
    agent.reset(seed=0)
    done = False
    while not done:
        obs, reward, term, trunc, info = env.step(agent.act(obs, info))
        assert "illegal_action" not in info, info["illegal_action"]
        done = term or trunc
    tree = env.unwrapped.tree
    assert term and len(tree) == 7 and tree.best() is not None
    assert all(len(n.seed_scores) >= 2 for n in tree.candidates if n.ok)
    env.close()
    penv = rf_gym.parallel_env(task="cartpole-swingup", slots=3, budget=6, executor=executor,
                               **SETTINGS[setting])
    obs, infos = penv.reset(seed=0)
    agent.reset(seed=0)
    total = 0.0
    while penv.agents:
        first = penv.agents[0]
        plan = agent.plan(obs[first], infos[first], len(penv.agents))
        obs, rewards, *_ = penv.step(dict(zip(penv.agents, plan, strict=False)))
        total += sum(rewards.values())
    assert total == pytest.approx(penv.tree.best_scaled_score())
    penv.close()


@pytest.mark.parametrize("setting", SETTINGS)
def test_check_env_and_parallel_api_on_a_k_seed_search(setting):
    import warnings

    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test

    import rf_gym

    executor = InlineExecutor(train_fn=seeded_train)
    env = RewardDesignEnv(task="cartpole-swingup", budget=3, executor=executor,
                          **SETTINGS[setting])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    env.close()
    penv = rf_gym.parallel_env(task="cartpole-swingup", slots=3, budget=3, executor=executor,
                               **SETTINGS[setting])
    parallel_api_test(penv, num_cycles=30)
    penv.close()

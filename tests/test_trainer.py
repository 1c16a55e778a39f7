"""The inner trainer: batched env specs, PPO runs, determinism, failures, feedback."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import envs
from envs.spec import PPO_TUNABLE
from rf_gym.reward import compile_reward
from rf_gym.training import (
    BatchedTaskEnv,
    FeedbackOptions,
    PPOConfig,
    TrainingPlan,
    build_feedback,
    train,
)
from rf_gym.training.ppo import TASK_TUNED

UPRIGHT = '''
def compute_reward(state, action):
    upright_temperature = 0.5
    upright = torch.exp((state["pole_angle_cos"] - 1.0) / upright_temperature)
    effort = -0.01 * (action ** 2).sum(dim=-1)
    return upright + effort, {"upright": upright, "effort": effort}
'''

FAILS_AT_TRAINING_BATCH = '''
def compute_reward(state, action):
    r = state["pole_angle_cos"]
    batch = r.shape[0]
    scale = 1 // (8 // batch)  # fine at the smoke test's batch of 8, not at a larger one
    return r * scale, {"r": r}
'''

SMALL = PPOConfig(num_envs=8, frames_per_batch=1024, minibatch_size=256, epochs=2,
                  eval_episodes=2)


@pytest.mark.parametrize("task", envs.list_tasks())
def test_batched_env_specs_hold_on_every_task(task):
    spec = envs.make_task(task)
    env = BatchedTaskEnv(spec, 3, "sparse")
    check_env_specs(env, seed=0)
    td = env.rollout(5)
    assert td["next", "observation"].shape == (3, 5, spec.observation_dim)
    assert torch.isfinite(td["next", "reward"]).all()
    env.close()


def test_program_reward_trains_and_logs_components():
    task = envs.make_task("cartpole-swingup")
    program = compile_reward(UPRIGHT, task)
    result = train(task, program, TrainingPlan(frames=2048, seeds=(0,), ppo=SMALL))
    assert result.ok and result.frames == 2048 and result.reward == "program"
    assert set(result.curves) >= {"reward", "component/upright", "component/effort"}
    assert all(0.0 < v <= 1.0 for _, v in result.curves["component/upright"])
    assert len(result.eval_scores) == 2 and 0 <= result.scaled_score <= 1
    assert "upright (mean per step)" in result.feedback
    assert result.score == pytest.approx(np.mean(result.eval_scores))


def test_same_seed_same_result_and_seeds_differ():
    a = train("pendulum-swingup", "native", TrainingPlan(frames=2048, seeds=(3,), ppo=SMALL))
    b = train("pendulum-swingup", "native", TrainingPlan(frames=2048, seeds=(3,), ppo=SMALL))
    c = train("pendulum-swingup", "native", TrainingPlan(frames=2048, seeds=(4,), ppo=SMALL))
    assert a.score == b.score and a.curves == b.curves
    assert a.curves != c.curves


@pytest.mark.parametrize("task", ["cartpole-swingup",
                                  *(pytest.param(t, marks=pytest.mark.slow)
                                    for t in ("cheetah-run", "walker-walk"))])
def test_the_default_settings_train_the_same_floats_twice(task):
    """The shipped PPO settings (each task's own, three updates long) are deterministic on
    one machine: the same seed gives the same curves, evaluation and score, bit for bit."""
    frames = 3 * PPOConfig().frames_per_batch
    a, b = (train(task, "native", TrainingPlan(frames=frames, seeds=(5,))) for _ in range(2))
    assert a.ok and a.frames == frames
    assert a.curves == b.curves and a.eval_scores == b.eval_scores and a.score == b.score


def test_crash_inside_training_is_a_failed_result():
    task = envs.make_task("cartpole-swingup")
    program = compile_reward(FAILS_AT_TRAINING_BATCH, task)  # the smoke test uses B=8
    result = train(task, program,
                   TrainingPlan(frames=2048, seeds=(0,), ppo=PPOConfig(eval_episodes=2)))
    assert not result.ok and math.isnan(result.score) and result.scaled_score == 0.0
    assert "reward code failed during training" in result.error and "line 5" in result.error
    assert "Error:" in result.feedback


@pytest.mark.parametrize(("reward", "task", "message"), [
    ("shaped", "cartpole-swingup", "reward must be 'native', 'sparse' or a RewardProgram"),
    ("native", "ant-lie-down", "has no native reward"),
    (42, "cartpole-swingup", "got int"),
])
def test_bad_reward_arguments_are_refused(reward, task, message):
    with pytest.raises((ValueError, TypeError), match=message):
        train(task, reward, TrainingPlan(frames=1024))


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="multiple of num_envs"):
        PPOConfig(num_envs=16, frames_per_batch=1000)
    with pytest.raises(ValueError, match="activation must be one of"):
        PPOConfig(activation="gelu")


def test_feedback_tips_and_switches():
    task = envs.make_task("cartpole-swingup")
    result = train(task, compile_reward(UPRIGHT, task),
                   TrainingPlan(frames=2048, seeds=(0,), ppo=SMALL))
    result.curves["component/effort"] = [(i, 0.001) for i in range(12)]
    result.curves["component/upright"] = [(i, float(i)) for i in range(12)]
    text = build_feedback(result)
    assert "Component 'effort' barely changes" in text
    assert "Component 'upright'" in text and "dominates" in text
    assert text.count("[") >= 3  # trajectories shown
    bare = build_feedback(result, FeedbackOptions(trajectories=False, statistics=False,
                                                  tips=False))
    assert "[" not in bare and "Max:" not in bare and "Analysis tips" not in bare


def random_policy_score(task_name: str, episodes: int = 8) -> float:
    spec = envs.make_task(task_name)
    rng = np.random.default_rng(0)
    scores = []
    for ep in range(episodes):
        inst = spec.make()
        inst.reset(seed=ep)
        total, done = 0.0, False
        while not done:
            r = inst.step(rng.uniform(-1, 1, spec.action_dim))
            total, done = total + r.fitness, r.terminated or r.truncated
        scores.append(total)
    return float(np.mean(scores))


@pytest.mark.slow
def test_native_cartpole_swingup_beats_a_random_policy():
    """The issue's bar: default frames on native reward end clearly above random."""
    trained = train("cartpole-swingup", "native", TrainingPlan(seeds=(0,)))
    random_score = random_policy_score("cartpole-swingup")
    assert trained.score > 3 * random_score, (trained.score, random_score)


UNDERTRAINED = {"cartpole-balance": "at its default 100,000 frames its native reward scores "
                                      "285 against the sparse reward's 406 (seed 0), and at "
                                      "300,000 neither gets past 510: its PPO settings and "
                                      "frames are not tuned yet"}
"""Built-in tasks whose defaults do not yet let shaping show, with what was measured."""


@pytest.mark.slow
@pytest.mark.parametrize("task", [
    pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=UNDERTRAINED[name]))
    if name in UNDERTRAINED else name for name in envs.list_tasks()])
def test_the_native_reward_beats_the_sparse_one_at_the_default_frames(task):
    """Every built-in task's default frames per candidate are long enough for shaping to
    matter: its own reward trains a better policy than the sparse one (the score is the
    task's own either way), so a search at the defaults can tell rewards apart. A task whose
    native reward is already sparse trains the same policy with both; a novel task has no
    native reward to compare."""
    spec = envs.make_task(task)
    if not spec.has_native_reward:
        pytest.skip(f"{task} is a novel task: it has no native reward")
    native, sparse = (train(task, reward,
                            TrainingPlan(seeds=(0,))) for reward in ("native", "sparse"))
    assert native.ok and sparse.ok, (native.error, sparse.error)
    if spec.sparse_is_native:
        assert native.score == sparse.score and native.curves == sparse.curves
    else:
        assert native.score > sparse.score, (native.score, sparse.score)


@pytest.mark.parametrize("task", ["cartpole-swingup", "hopper-stand", "ant-run"])
def test_training_on_either_simulator_backend_is_the_same(task):
    """The MuJoCo backend is exact, so a whole training (collection, updates, evaluation) on
    it equals one on the per-copy reference implementation."""
    runs = [train(task, "sparse" if task == "hopper-stand" else "native",
                  TrainingPlan(frames=1024, seeds=(1,),
                               ppo=dataclasses.replace(SMALL, backend=backend)))
            for backend in ("instances", "batched")]
    assert runs[0].ok and runs[1].ok, (runs[0].error, runs[1].error)
    assert runs[0].eval_scores == runs[1].eval_scores
    assert runs[0].curves == runs[1].curves


def test_a_collection_holds_numpy_blas_to_one_thread_and_gives_it_back():
    """OpenBLAS's idle threads spin on the cores a batched simulator's own threads step on,
    so while a collection runs, numpy's BLAS is held to one thread (the sampler's matrices
    gain nothing from more); after it, the process has its threads back."""
    from threadpoolctl import threadpool_info

    from rf_gym.training.ppo import make_actor_critic
    from rf_gym.training.sampler import GaussianSampler
    from rf_gym.training.trainer import training_rollout

    def blas_threads() -> list[int]:
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    before = blas_threads()
    assert before, "numpy's BLAS was not found"
    spec = envs.make_task("cartpole-swingup")
    rollout = training_rollout(spec, "native", SMALL, seed=0)
    actor, _ = make_actor_critic(spec.observation_dim, spec.action_dim,
                                 SMALL.for_task(spec.ppo_defaults),
                                 torch.device("cpu"))
    sampler, seen = GaussianSampler(actor), []

    def recording(obs):
        seen.append(blas_threads())
        return sampler(obs)

    rollout.collect(recording, 4)
    rollout.close()
    assert seen == [[1] * len(before)] * 4
    assert blas_threads() == before


@pytest.mark.parametrize("numpy", [True, False], ids=["numpy", "torch"])
@pytest.mark.parametrize("activation", ["tanh", "relu", "elu"])
def test_collection_sampler_draws_what_the_actor_draws(activation, numpy):
    """From the same random state, the sampler and TorchRL's ProbabilisticActor draw the same
    actions with the same log-probabilities: identically with the network as torch ops, to
    float32 rounding with it in numpy (the noise is the same torch draw either way); and
    both follow the actor's updated parameters."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from rf_gym.training.ppo import make_actor_critic
    from rf_gym.training.sampler import GaussianSampler

    cfg = PPOConfig(activation=activation, hidden_sizes=(16, 8), init_log_std=-0.5)
    actor, _ = make_actor_critic(5, 3, cfg, torch.device("cpu"))
    sampler = GaussianSampler(actor, numpy=numpy)
    assert sampler.layers is not None and sampler.numpy == numpy  # a fast path
    assert GaussianSampler(actor).numpy  # on the CPU, numpy by default
    obs = torch.randn(32, 5)

    def check():
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            torch.manual_seed(7)
            td = actor(TensorDict({"observation": obs}, batch_size=[32]))
            torch.manual_seed(7)
            action, log_prob = sampler(obs)
        assert action.dtype == log_prob.dtype == torch.float32
        if numpy:
            torch.testing.assert_close(action, td["action"], rtol=0, atol=1e-5)
        else:
            assert torch.equal(action, td["action"])
        torch.testing.assert_close(log_prob, td["action_log_prob"], rtol=0, atol=1e-5)

    check()
    with torch.no_grad():
        actor[0].module[0][0].weight.add_(1.0)  # it follows the actor's updated parameters
    check()
    # ... the log-scale too, after the sampler kept its scale: changed by an optimizer step
    log_scale = actor[0].module[1].state_independent_scale
    optim = torch.optim.Adam([log_scale], lr=0.1, fused=True)
    log_scale.grad = torch.ones_like(log_scale)
    optim.step()
    check()


TASK_OWN = {("cartpole-swingup", "clip_epsilon"): 0.1, ("cartpole-swingup", "init_log_std"): 0.5,
            ("cheetah-run", "gamma"): 0.995}
"""The measured ppo_defaults of the built-in tasks (every other task and field: the usual)."""


@pytest.mark.parametrize("task", envs.list_tasks())
def test_every_task_fills_what_the_ppo_config_leaves_to_it(task):
    """cartpole-swingup clips at 0.1 and starts its policy's log std at 0.5, cheetah-run
    discounts by 0.995 (their measured ppo_defaults), every other task clips at the usual
    0.2, starts at 0 and discounts by 0.99; a value the configuration names wins on every
    task."""
    spec = envs.make_task(task)
    assert TASK_TUNED == {"clip_epsilon": 0.2, "gamma": 0.99, "init_log_std": 0.0}
    for name, usual in TASK_TUNED.items():
        assert getattr(PPOConfig(), name) is None
        filled = PPOConfig().for_task(spec.ppo_defaults)
        assert getattr(filled, name) == TASK_OWN.get((task, name), usual), name
        named = PPOConfig(**{name: 0.3}).for_task(spec.ppo_defaults)
        assert getattr(named, name) == 0.3, name


@pytest.mark.parametrize(("task", "name", "usual"), [("cartpole-swingup", "clip_epsilon", 0.2),
                                                     ("cartpole-swingup", "init_log_std", 0.0),
                                                     ("cheetah-run", "gamma", 0.99)])
def test_a_training_uses_the_task_value_unless_the_config_names_one(task, name, usual):
    """The same seed with the field left to the task, named as the task's own value, and
    named as the usual one: the first two train identically, the third does not."""
    own = TASK_OWN[task, name]
    runs = [train(task, "native", TrainingPlan(frames=3072, seeds=(1,),
                                               ppo=dataclasses.replace(SMALL, **{name: value})))
            for value in (None, own, usual)]
    assert runs[0].score == runs[1].score and runs[0].curves == runs[1].curves
    assert runs[0].curves != runs[2].curves


def test_bad_task_ppo_defaults_are_refused():
    spec = envs.make_task("cartpole-swingup")
    with pytest.raises(ValueError, match=r"ppo_defaults may set only \['clip_epsilon', "
                                         r"'gamma', 'init_log_std'\], got \['lr'\]"):
        PPOConfig().for_task({"lr": 1e-3})
    with pytest.raises(ValueError, match="ppo_defaults maps PPO field names to numbers"):
        dataclasses.replace(spec, ppo_defaults={"clip_epsilon": "small"})
    # a task's spec refuses what no training could use, naming the task, when it is made
    with pytest.raises(ValueError, match=r"task 'cartpole-swingup': ppo_defaults may set only "
                                         r"\['clip_epsilon', 'gamma', 'init_log_std'\], "
                                         r"got 'lr'"):
        dataclasses.replace(spec, ppo_defaults={"lr": 1e-3})
    for name, bad in (("gamma", 1.5), ("gamma", 0.0), ("clip_epsilon", -0.1),
                      ("clip_epsilon", float("nan"))):
        with pytest.raises(ValueError, match=rf"task 'cartpole-swingup': "
                                             rf"ppo_defaults\['{name}'\] must be in"):
            dataclasses.replace(spec, ppo_defaults={name: bad})
    assert TASK_TUNED == {name: t.usual for name, t in PPO_TUNABLE.items()}
    with pytest.raises(ValueError, match=r"clip_epsilon must be in \(0, inf\] or None"):
        PPOConfig(clip_epsilon=0.0)
    for gamma in (0.0, 1.5):
        with pytest.raises(ValueError, match=r"gamma must be in \(0, 1\] or None"):
            PPOConfig(gamma=gamma)


def test_the_loss_refuses_a_config_that_leaves_fields_to_its_task():
    """The networks and the loss cannot know the task, so they must not guess its log std,
    clip or discount: a config left to the task is refused with what to do, one resolved for
    it is accepted."""
    from rf_gym.training.ppo import make_actor_critic, make_loss

    with pytest.raises(ValueError, match=r"leaves \['init_log_std'\] to the task \(None\); "
                                         r"pass cfg.for_task\(spec.ppo_defaults\)"):
        make_actor_critic(5, 3, PPOConfig(), torch.device("cpu"))
    actor, critic = make_actor_critic(5, 3, PPOConfig(init_log_std=0.0), torch.device("cpu"))
    with pytest.raises(ValueError, match=r"leaves \['clip_epsilon', 'gamma'\] to the task "
                                         r"\(None\); pass cfg.for_task\(spec.ppo_defaults\)"):
        make_loss(actor, critic, PPOConfig(init_log_std=0.0))
    resolved = PPOConfig(clip_epsilon=0.1).for_task(envs.make_task("cheetah-run").ppo_defaults)
    loss = make_loss(actor, critic, resolved)
    assert loss.clip_epsilon.item() == pytest.approx(0.1)
    assert loss.value_estimator.gamma.item() == pytest.approx(0.995)


def test_the_tanh_layer_is_torch_tanh_to_float32_rounding():
    """The actor's and critic's tanh (``rf_gym.training.activations``) gives torch.tanh's
    values and gradients to float32 rounding, from tiny to saturating inputs, and the same
    floats on every call."""
    from rf_gym.training.activations import ACTIVATIONS, Tanh

    assert ACTIVATIONS["tanh"] is Tanh
    gen = torch.Generator().manual_seed(0)
    x = torch.cat([torch.randn(4096, generator=gen) * scale for scale in (1e-6, 0.1, 1, 4, 30)]
                  + [torch.tensor([0.0, -0.0, 1e-30, 88.0, -88.0, 100.0, -100.0])])
    ours, ref = x.clone().requires_grad_(), x.clone().requires_grad_()
    y, y_ref = Tanh()(ours), torch.tanh(ref)
    torch.testing.assert_close(y, y_ref, rtol=0, atol=4e-7)
    upstream = torch.randn(x.shape, generator=gen)
    y.backward(upstream)
    y_ref.backward(upstream)
    torch.testing.assert_close(ours.grad, ref.grad, rtol=0, atol=4e-7 * upstream.abs().max())
    assert torch.equal(Tanh()(x), y.detach())
    assert torch.autograd.gradcheck(Tanh(), torch.randn(8, dtype=torch.float64).requires_grad_())

"""The sandbox accepts what real models write, and keeps it reproducible.

LLM-style programs for real tasks and single-construct probes (``reward_corpus_accepted``)
are accepted and give finite outputs; random ops draw from the program's own seeded stream;
TorchScript's number forms match ``math``; the rotation helpers match MuJoCo's own quaternion
functions; item augmented assignment behaves as in plain Python.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from reward_corpus_accepted import PROBES, PROGRAMS, probe_code
from sandbox_helpers import MEMORY_MB, TIMEOUT_S, body, compile_code, inputs

import envs
from rf_gym.reward import RewardCodeError, compile_reward
from rf_gym.reward.rotations import HELPERS
from rf_gym.reward.sandbox import RewardProgram

PROMPT = Path(__file__).parents[1] / "rf_gym/designers/prompts/contract.txt"
"""The reward function's rules, which every prompt set's system prompt includes."""


@pytest.mark.parametrize(("task", "code"), [p[1:] for p in PROGRAMS], ids=[p[0] for p in PROGRAMS])
def test_llm_style_programs_are_accepted(task, code):
    spec = envs.make_task(task)
    program = compile_reward(code, spec, timeout_s=TIMEOUT_S, memory_mb=4 * MEMORY_MB)
    state = {k: torch.from_numpy(v) for k, v in spec.sample_state(64, np.random.default_rng(0))
             .items()}
    reward, components = program(state, torch.rand(64, spec.action_dim) * 2 - 1)
    assert reward.shape == (64,) and torch.isfinite(reward).all()
    assert set(components) == set(program.component_names) and components


@pytest.mark.parametrize("lines", PROBES.values(), ids=PROBES.keys())
def test_single_construct_probes_are_accepted(lines):
    program = compile_code(probe_code(lines))
    reward, _ = program(*inputs())
    assert reward.shape == (4,) and torch.isfinite(reward).all()


def test_every_probe_and_program_is_distinct():
    assert len(PROBES) >= 50 and len(PROGRAMS) >= 10
    assert len({p[0] for p in PROGRAMS}) == len(PROGRAMS)
    assert len({p[1] for p in PROGRAMS}) >= 10  # spread over the built-in tasks


NOISY = body("b = state['height'].shape[0]",
             "n = torch.rand_like(state['height']) + torch.randn(b)",
             "m = torch.zeros(b).uniform_(0, 1) + torch.randint(0, 9, (b,))",
             "return state['height'] + n + m, {'n': n}")


def test_random_ops_draw_from_the_programs_own_seeded_stream():
    program = compile_code(NOISY)
    state, action = inputs()
    torch.manual_seed(123)
    before = torch.get_rng_state()
    program.reseed(5)
    first = [program(state, action)[0] for _ in range(3)]
    assert torch.equal(torch.get_rng_state(), before)  # the global stream is untouched
    assert not torch.equal(first[0], first[1])  # a stream, not a constant
    program.reseed(5)
    assert all(torch.equal(a, program(state, action)[0]) for a in first)
    program.reseed(6)
    assert not torch.equal(first[0], program(state, action)[0])
    twin = RewardProgram.__new__(RewardProgram)
    twin.__init__(*program.__reduce__()[1])
    twin.reseed(5)  # an unpickled copy in a worker draws the same numbers
    assert torch.equal(first[0], twin(state, action)[0])


def test_manual_seed_in_reward_code_reseeds_only_the_program():
    program = compile_code(body("torch.manual_seed(7)", "n = torch.rand(state['height'].shape[0])",
                                "return state['height'] + n, {}"))
    before = torch.get_rng_state()
    a, b = program(*inputs())[0], program(*inputs())[0]
    assert torch.equal(a, b) and torch.equal(torch.get_rng_state(), before)
    height = inputs()[0]["height"]
    expected = torch.rand(height.shape[0], generator=torch.Generator().manual_seed(7))
    torch.testing.assert_close(a, height + expected)


def test_trainings_with_random_rewards_are_reproducible_and_seeded():
    from rf_gym.training import PPOConfig, TrainingPlan, train

    code = ("def compute_reward(state, action):\n"
            "    bonus = 0.1 * torch.rand_like(state['pole_angle_cos'])\n"
            "    return state['pole_angle_cos'] + bonus, {'bonus': bonus}\n")
    spec = envs.make_task("cartpole-balance")
    cfg = PPOConfig(num_envs=8, frames_per_batch=256, minibatch_size=128, epochs=1)
    runs = [train(spec, compile_reward(code, spec), TrainingPlan(frames=512, seeds=(s,), ppo=cfg))
            for s in (0, 0, 1)]
    assert all(r.ok for r in runs), [r.error for r in runs]
    bonus = [r.curves["component/bonus"] for r in runs]
    assert bonus[0] == bonus[1] and bonus[0] != bonus[2]


@pytest.mark.parametrize("name", ["exp", "sqrt", "log", "sin", "tanh", "atan", "floor", "ceil"])
def test_torchscript_number_forms_match_math(name):
    # TorchScript's aten::floor.float / ceil.float return an int, the others a float
    kind = "int" if name in ("floor", "ceil") else "float"
    program = compile_code(body(f"x = torch.{name}(2.5)", f"assert isinstance(x, {kind})",
                                "return state['height'] * 0.0 + x, {}"))
    expected = torch.full((4,), float(getattr(math, name)(2.5)))
    torch.testing.assert_close(program(*inputs())[0], expected)


def _mj(q_xyzw: np.ndarray) -> np.ndarray:
    return np.asarray([q_xyzw[3], *q_xyzw[:3]])


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray([*q_wxyz[1:], q_wxyz[0]])


def test_rotation_helpers_match_mujoco():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = (q / np.linalg.norm(q) for q in rng.normal(size=(2, 4)))
        v = rng.normal(size=3)
        ta, tb, tv = (torch.tensor(x[None], dtype=torch.float64) for x in (a, b, v))
        product = np.zeros(4)
        mujoco.mju_mulQuat(product, _mj(a), _mj(b))
        np.testing.assert_allclose(HELPERS["quat_mul"](ta, tb)[0], _xyzw(product), atol=1e-12)
        rotated = np.zeros(3)
        mujoco.mju_rotVecQuat(rotated, v, _mj(a))
        np.testing.assert_allclose(HELPERS["quat_rotate"](ta, tv)[0], rotated, atol=1e-12)
        np.testing.assert_allclose(HELPERS["quat_apply"](ta, tv)[0], rotated, atol=1e-12)
        back = HELPERS["quat_rotate_inverse"](ta, torch.tensor(rotated[None]))[0]
        np.testing.assert_allclose(back, v, atol=1e-12)
        axis, angle = rng.normal(size=3), float(rng.uniform(-3, 3))
        expected = np.zeros(4)
        mujoco.mju_axisAngle2Quat(expected, axis / np.linalg.norm(axis), angle)
        got = HELPERS["quat_from_angle_axis"](torch.tensor([angle], dtype=torch.float64),
                                              torch.tensor(axis[None]))[0]
        np.testing.assert_allclose(got, _xyzw(expected), atol=1e-12)
        diff = HELPERS["quat_diff_rad"](ta, tb)[0]
        relative = HELPERS["quat_mul"](ta, HELPERS["quat_conjugate"](tb))[0]
        np.testing.assert_allclose(diff, 2 * math.acos(min(1.0, abs(float(relative[3])))),
                                   atol=1e-6)


def test_euler_angles_follow_isaac_gyms_convention():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    angles = rng.uniform(-1.2, 1.2, size=(16, 3))  # pitch within (-pi/2, pi/2): unique
    quats = torch.tensor(Rotation.from_euler("xyz", angles).as_quat())  # (x, y, z, w)
    roll, pitch, yaw = HELPERS["get_euler_xyz"](quats)
    np.testing.assert_allclose(torch.stack([roll, pitch, yaw], -1), angles % (2 * math.pi),
                               atol=1e-9)


@pytest.mark.parametrize("task", [t for t in envs.list_tasks()
                                  if "torso_quat" in envs.make_task(t).state_variables])
def test_torso_quaternion_is_xyzw_and_agrees_with_torso_upright(task):
    spec = envs.make_task(task)
    sim = envs.make_simulator(spec, 4)
    sim.reset(range(4), [0, 1, 2, 3])
    rng = np.random.default_rng(0)
    for _ in range(30):
        out = sim.step(rng.uniform(-1, 1, (4, spec.action_dim)))
        if out.done.any():  # a fallen humanoid ends its episode: start it again
            sim.reset(np.flatnonzero(out.done).tolist(), [9] * int(out.done.sum()))
    sim.close()
    q = torch.tensor(out.state["torso_quat"], dtype=torch.float64)
    up = HELPERS["quat_rotate"](q, torch.tensor([[0.0, 0.0, 1.0]] * 4, dtype=torch.float64))
    np.testing.assert_allclose(up[:, 2], out.state["torso_upright"], atol=1e-6)
    np.testing.assert_allclose(q.norm(dim=-1), 1.0, atol=1e-6)


def test_item_augmented_assignment_is_pythons():
    program = compile_code(body(
        "calls = []",
        "def key():",
        "    calls.append(1)",
        "    return 0",
        "x = state['vel'].clone()",
        "view = x[:, 0]",
        "x[:, key()] *= 2.0",  # evaluated once, through the view
        "r = state['height'].clone()",
        "r[r > 1.0] += 10.0",
        "return r + view * 0.0 + len(calls), {'view': view}"))
    state, action = inputs()
    reward, components = program(state, action)
    torch.testing.assert_close(components["view"], state["vel"][:, 0] * 2.0)
    expected = torch.where(state["height"] > 1.0, state["height"] + 10.0, state["height"]) + 1
    torch.testing.assert_close(reward, expected)


def test_component_names_that_change_between_calls_are_an_error():
    program = compile_code(body(
        "h = state['height']",
        "comps = {'a': h} if h.shape[0] == 8 else {'b': h}",  # the smoke test's batch is 8
        "return h, comps"))
    assert program.component_names == ("a",)
    with pytest.raises(RewardCodeError) as info:
        program(*inputs())
    assert info.value.kind == "components"
    assert "['b']" in str(info.value) and "same names on every call" in str(info.value)


def test_the_designer_prompt_documents_every_helper():
    with open(PROMPT) as f:
        prompt = f.read()
    assert all(name in prompt for name in HELPERS), set(HELPERS) - set(prompt.split())
    assert "(x, y, z, w)" in prompt and "torch.rand" in prompt
    from rf_gym.designers import prompting
    from rf_gym.search.profiles import PROFILES

    for profile in PROFILES.values():  # every set's system prompt carries the rules
        system = prompting.fill("system", profile.prompts, output_tips="", task="")
        assert prompt.strip() in system, profile.name

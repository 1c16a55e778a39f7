"""The task contract: the registry, checks at registration, specs that travel to workers, and
failures attributed to their real cause."""

from __future__ import annotations

import dataclasses
import functools

import gymnasium as gym
import numpy as np
import pytest

import envs
import rf_gym
from envs._dm_instances import CartpoleSwingup
from rf_gym.training import PPOConfig

TASKS = envs.list_tasks()
SWINGUP = envs.make_task("cartpole-swingup")


def test_unknown_task_lists_names_and_close_match() -> None:
    with pytest.raises(KeyError) as info:
        envs.make_task("cartpole-swingp")
    message = str(info.value)
    assert "Did you mean 'cartpole-swingup'" in message
    assert "ant-lie-down" in message and "walker-walk" in message


def test_duplicate_registration_raises() -> None:
    spec = envs.make_task("cartpole-balance")
    with pytest.raises(ValueError, match="already registered"):
        envs.register_task(spec)
    assert envs.register_task(spec, overwrite=True, check=False) is spec
    assert envs.make_task("cartpole-balance") is spec


def test_every_expected_task_is_registered() -> None:
    expected = {"cartpole-balance", "cartpole-swingup", "pendulum-swingup", "cheetah-run",
                "walker-stand", "walker-walk", "hopper-stand", "reacher-easy", "finger-spin",
                "ant-run", "humanoid-run", "ant-lie-down", "ant-patrol-return",
                "cartpole-park"}
    assert expected <= set(TASKS)


@pytest.mark.parametrize("name", TASKS)
def test_every_builtin_spec_passes_the_registration_check(name: str) -> None:
    spec = envs.make_task(name)
    assert envs.check_task(spec) == spec


def test_registration_reads_the_dimensions_from_an_instance() -> None:
    bare = dataclasses.replace(SWINGUP, name="swingup-copy", action_dim=None,
                               observation_dim=None)
    spec = envs.register_task(bare)
    assert (spec.action_dim, spec.observation_dim) == (1, 5)
    assert envs.make_task("swingup-copy") is spec


class _Extra(CartpoleSwingup):
    """A cart-pole whose state has one variable more than its spec declares."""

    def _state(self) -> dict[str, np.ndarray]:
        return {**super()._state(), "extra": np.zeros(3)}


@pytest.mark.parametrize(("change", "message"), [
    ({"observation_dim": 6}, "observation_dim is declared as 6 but the instance has 5"),
    ({"action_dim": 2}, "action_dim is declared as 2 but the instance has 1"),
    ({"factory": _Extra}, "undeclared ['extra']"),
    ({"state_variables": {**SWINGUP.state_variables, "cart_position": envs.StateVariable(
        "cart_position", (2,), "wrong shape")}},
     "state_variables['cart_position'].shape is (2,) but reset() returned ()"),
])
def test_a_spec_that_does_not_match_its_instances_is_refused(change, message) -> None:
    spec = dataclasses.replace(SWINGUP, name="broken-task", **change)
    with pytest.raises(envs.TaskContractError, match=message.replace("(", r"\(").replace(
            ")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        envs.register_task(spec)
    assert "broken-task" not in envs.list_tasks()


def test_an_unregistered_spec_trains_in_worker_processes() -> None:
    spec = dataclasses.replace(SWINGUP, name="never-registered", frames_per_candidate=256)
    ppo = PPOConfig(num_envs=2, frames_per_batch=256, epochs=1, eval_episodes=1)
    env = gym.make(rf_gym.ENV_ID, task=spec, budget=2, workers=2, ppo=ppo)
    obs, info = env.reset(seed=0)
    for _ in range(2):
        obs, _, _, _, info = env.step({"operator": 0, "node": 0})
    tree = env.unwrapped.tree
    env.close()
    assert tree.task == "never-registered"
    assert all(n.ok for n in tree.candidates), [n.error for n in tree.candidates]


def _make_swingup(flag: bool) -> envs.TaskInstance:
    return CartpoleSwingup()


def test_a_spec_that_cannot_reach_workers_is_refused_up_front() -> None:
    spec = dataclasses.replace(SWINGUP, name="lambda-task", factory=lambda: CartpoleSwingup())
    with pytest.raises(rf_gym.ConfigError, match="cannot be sent to training worker processes"):
        gym.make(rf_gym.ENV_ID, task=spec, budget=1)
    inline = gym.make(rf_gym.ENV_ID, task=spec, budget=1, executor="inline")  # no pickling
    inline.close()
    ok = dataclasses.replace(SWINGUP, factory=functools.partial(_make_swingup, True))
    gym.make(rf_gym.ENV_ID, task=ok, budget=1).close()


class _Exploding(CartpoleSwingup):
    """A simulator that raises on its 50th step (a bug outside any reward code)."""

    def _on_reset(self) -> None:
        self.calls = 0

    def _state(self) -> dict[str, np.ndarray]:
        self.calls = getattr(self, "calls", 0) + 1
        if self.calls > 50:
            raise FloatingPointError("the simulator blew up")
        return super()._state()


def test_a_simulator_failure_is_not_blamed_on_the_reward() -> None:
    spec = dataclasses.replace(SWINGUP, name="exploding", factory=_Exploding, batched=None,
                               frames_per_candidate=512)
    env = gym.make(rf_gym.ENV_ID, task=spec, budget=1, executor="inline")
    env.reset(seed=0)
    _, _, _, _, info = env.step({"operator": 0, "node": 0})
    env.close()
    node = info["node"]
    assert node["status"] == "failed" and node["failure"] == "training"
    assert "the simulator blew up" in node["error"]
    assert node["feedback"].startswith("The training failed for a reason outside the reward")
    assert "reward function failed" not in node["feedback"]

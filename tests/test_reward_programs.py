"""Tests of the reward sandbox: good programs run, are contained, pickle and explain errors."""

from __future__ import annotations

import math
import pickle

import pytest
import torch
from sandbox_helpers import EUREKA_REPLY, body, compile_code, inputs

from rf_gym.reward import RewardCodeError
from rf_gym.reward.guards import (
    TYPE_ATTRIBUTES,
    StateView,
)
from rf_gym.reward.safe_torch import MISSING_NAMES, TENSOR_ATTRIBUTES

# --- good programs -----------------------------------------------------------------------


def test_eureka_style_reply_computes_the_right_values():
    program = compile_code(EUREKA_REPLY)
    assert program.component_names == ("upright", "speed", "action_cost")
    reward, components = program(*inputs())
    upright = [1.0, math.exp(-1), math.exp(-2), math.exp(-4)]
    speed = [0.0, math.tanh(1.0), math.tanh(-1.0), math.tanh(0.5)]
    cost = [0.0, 0.01, 0.02, 0.005]
    expected = [u + 0.5 * s - c for u, s, c in zip(upright, speed, cost, strict=True)]
    assert reward.dtype == torch.float32 and reward.shape == (4,)
    torch.testing.assert_close(reward, torch.tensor(expected))
    torch.testing.assert_close(components["upright"], torch.tensor(upright))
    torch.testing.assert_close(components["action_cost"], -torch.tensor(cost))


def test_candidate_cannot_change_the_callers_tensors():
    program = compile_code(
        body(
            "h = state['height']",
            "h.mul_(2)",
            "h += 1",
            "state['vel'][:, 0] = 100.0",
            "state['vel'].view(-1).zero_()",
            "action.add_(1)",
            "state['height'] = torch.zeros_like(h)",
            "return h + action.sum(dim=-1), {'vel': state['vel'].sum(dim=-1)}",
        )
    )
    state, action = inputs()
    original = {k: v.clone() for k, v in state.items()}, action.clone()
    first, _ = program(state, action)
    second, _ = program(state, action)
    for name, value in state.items():
        assert torch.equal(value, original[0][name])
    assert torch.equal(action, original[1])
    torch.testing.assert_close(first, second)  # no state leaks from one call to the next
    torch.testing.assert_close(first, state["height"] * 2 + 1 + (action + 1).sum(dim=-1))


def test_common_llm_constructs_are_accepted():
    code = """
from __future__ import annotations

import math
import torch
import torch.nn.functional as F
from torch.nn import functional as F2
from typing import Any, Dict, List, Optional, Tuple
from torch import Tensor

SCALE: float = 2.0
WEIGHTS = {"height": 1.0, "speed": 0.5}


def _speed(vel: Tensor) -> Tensor:
    return torch.linalg.norm(vel, dim=-1)


def compute_reward(state: dict[str, torch.Tensor], action: torch.Tensor,
                   temperature: float = 0.5) -> Tuple[torch.Tensor, Dict[str, torch.Tensor]]:
    assert isinstance(action, torch.Tensor)
    print(f"batch {action.shape[0]}", state.keys())
    eps = torch.finfo(torch.float32).eps
    height = state.get("height")
    best, idx = state["vel"].max(dim=-1)
    peak = state["vel"].abs().max(dim=-1).values
    parts: List[Tensor] = [F.relu(height), F2.softplus(peak), _speed(state["vel"])]
    total = sum(WEIGHTS.get(k, 0.0) for k in ("height", "speed")) + math.pi * 0 + torch.pi * 0
    with torch.no_grad():
        smooth = torch.exp(-torch.square(height) / temperature)
    comps = {name: p * SCALE for name, p in zip(["relu", "softplus", "speed"], parts)}
    reward = torch.zeros_like(height)
    for name, value in comps.items():
        reward = reward + value
    n = action.shape.numel() * 0
    while n < 3:
        n += 1
    reward = (reward + smooth * total + eps * n + best * 0 + idx * 0).unsqueeze(-1)
    comps["count"] = float(len(state))
    comps["zero_d"] = torch.tensor(1.0)
    return reward, comps
# trailing comment
"""
    program = compile_code(code)
    reward, components = program(*inputs())
    assert reward.shape == (4,)
    scripted = compile_code(
        "import torch\n\n@torch.jit.script\ndef compute_reward(s, a):\n    return a[:, 0], {}\n"
    )
    torch.testing.assert_close(scripted(*inputs())[0], inputs()[1][:, 0])
    assert program.component_names == ("relu", "softplus", "speed", "count", "zero_d")
    assert all(v.shape == (4,) and v.dtype == torch.float32 for v in components.values())
    torch.testing.assert_close(components["count"], torch.full((4,), 2.0))


def test_outputs_are_coerced():
    program = compile_code(
        body(
            "r = (state['height'] > 1).unsqueeze(-1)",
            "return r, {'i': (action > 0).sum(dim=-1), 'd': state['height'].double()}",
        )
    )
    reward, components = program(*inputs())
    assert reward.dtype == torch.float32 and reward.shape == (4,)
    torch.testing.assert_close(reward, torch.tensor([0.0, 1.0, 0.0, 1.0]))
    torch.testing.assert_close(components["i"], torch.tensor([0.0, 1.0, 2.0, 2.0]))
    assert components["d"].dtype == torch.float32


def test_failures_during_training_raise_reward_code_errors():
    code = body(
        "if bool((action > 5).any()):",
        "    return state['height'] * float('nan'), {}",
        "if bool((action < -5).any()):",
        "    return state['nope'], {}",
        "if bool((action > 2).any()):",
        "    while True:",
        "        pass",
        "return state['height'], {}",
    )
    program = compile_code(code)
    state, action = inputs()
    program(state, action)
    for shift, kind, lineno in [
        (9.0, "nonfinite", None),
        (-9.0, "runtime", 7),
        (2.5, "timeout", 9),
    ]:
        with pytest.raises(RewardCodeError) as info:
            program(state, action + shift)
        assert (info.value.kind, info.value.lineno) == (kind, lineno), str(info.value)


def test_state_view_behaves_like_a_read_only_dict():
    view = StateView({"a": 1})
    assert view.get("b") is None and "a" in view and len(view) == 1 and list(view) == ["a"]
    with pytest.raises(KeyError, match="available: a"):
        view["b"]
    assert TYPE_ATTRIBUTES[StateView] == {"get", "items", "keys", "values"}


def test_whitelists_name_real_torch_members():
    assert all(not missing for missing in MISSING_NAMES.values()), MISSING_NAMES
    assert TENSOR_ATTRIBUTES <= set(dir(torch.Tensor))


# --- pickling, errors, cost --------------------------------------------------------------


def test_pickle_round_trip_gives_the_same_outputs():
    program = compile_code(EUREKA_REPLY)
    clone = pickle.loads(pickle.dumps(program))
    assert (clone.code, clone.task_name, clone.component_names) == (
        program.code,
        "toy",
        program.component_names,
    )
    first, second = program(*inputs()), clone(*inputs())
    torch.testing.assert_close(first[0], second[0])
    assert first[1].keys() == second[1].keys()


def test_unpickling_does_not_smoke_test():
    program = compile_code(body("return state['height'] / 0.0, {}"), smoke_test=False)
    clone = pickle.loads(pickle.dumps(program))
    with pytest.raises(RewardCodeError, match="NaN or inf"):
        clone(*inputs())


def test_reward_code_error_carries_its_fields_and_pickles():
    error = RewardCodeError("runtime", "boom", 3, "x = 1")
    assert str(error) == "line 3: x = 1  -> boom"
    copy = pickle.loads(pickle.dumps(error))
    assert (copy.kind, copy.detail, copy.lineno, copy.line) == ("runtime", "boom", 3, "x = 1")
    with pytest.raises(ValueError):
        RewardCodeError("nonsense", "x")

"""Tests of the reward sandbox: hostile code is refused, good code runs and is contained."""

from __future__ import annotations

import math
import os
import pickle
import resource
import time

import pytest
import torch
from reward_corpus import CORPUS

from envs.spec import StateVariable, TaskSpec
from rf_gym.reward import RewardCodeError, RewardProgram, compile_reward, compiler, sandbox
from rf_gym.reward.guards import (
    TYPE_ATTRIBUTES,
    StateView,
    guarded_getattr,
    guarded_import,
    guarded_write,
)
from rf_gym.reward.safe_torch import MISSING_NAMES, MODULES, TENSOR_ATTRIBUTES

TIMEOUT_S = 1.0
MEMORY_MB = 64  # touching pages is slow on shared machines; a small cap fails fast


def _no_simulator():
    raise RuntimeError("the sandbox tests never build a simulator")


TASK = TaskSpec(
    name="toy",
    description="Stay at height 1 while moving forward.",
    action_dim=2,
    observation_dim=4,
    state_variables={
        "height": StateVariable("height", (), "torso height", "m"),
        "vel": StateVariable("vel", (3,), "torso velocity", "m/s"),
    },
    episode_length=10,
    score_reduction="sum",
    score_range=(0.0, 1.0),
    factory=_no_simulator,
)

EUREKA_REPLY = '''
# Reward for the toy task.
import torch
import math
from typing import Dict, Tuple
from torch import Tensor


@torch.jit.script
def _upright_bonus(height: torch.Tensor, target: float, temperature: float) -> torch.Tensor:
    return torch.exp(-torch.abs(height - target) / temperature)


def compute_reward(state: Dict[str, Tensor], action: Tensor) -> Tuple[Tensor, Dict[str, Tensor]]:
    """Stay at height 1 while moving forward, with small actions."""
    height_temperature: float = 0.25
    velocity_temperature = 2.0
    target_height = 1.0

    upright = _upright_bonus(state["height"], target_height, height_temperature)
    forward_velocity = state["vel"][:, 0]
    speed_reward = torch.tanh(forward_velocity / velocity_temperature)
    action_cost = 0.01 * torch.sum(action ** 2, dim=-1)

    reward = upright + 0.5 * speed_reward - action_cost
    components = {
        "upright": upright,
        "speed": speed_reward,
        "action_cost": -action_cost,
    }
    return reward, components

'''


def _inputs() -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    state = {
        "height": torch.tensor([1.0, 1.25, 0.5, 2.0]),
        "vel": torch.tensor([[0.0, 9, 9], [2.0, 9, 9], [-2.0, 9, 9], [1.0, 9, 9]]),
    }
    action = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5]])
    return state, action


def _body(*lines: str) -> str:
    return "import torch\n\ndef compute_reward(state, action):\n" + "".join(
        f"    {line}\n" for line in lines
    )


def _compile(code: str, **kwargs) -> RewardProgram:
    kwargs = {"timeout_s": TIMEOUT_S, "memory_mb": MEMORY_MB} | kwargs
    return compile_reward(code, TASK, **kwargs)


# --- hostile and broken programs ---------------------------------------------------------


def test_corpus_is_large_and_unique():
    ids = [entry[0] for entry in CORPUS]
    assert len(ids) >= 25
    assert len(set(ids)) == len(ids)


@pytest.mark.parametrize(
    ("code", "kind", "lineno", "needle"), [c[1:] for c in CORPUS], ids=[c[0] for c in CORPUS]
)
def test_corpus_is_refused(code, kind, lineno, needle):
    start = time.monotonic()
    with pytest.raises(RewardCodeError) as info:
        _compile(code)
    error = info.value
    assert time.monotonic() - start < TIMEOUT_S + 2.0
    assert error.kind == kind, str(error)
    assert needle in str(error)
    allowed_lines = lineno if isinstance(lineno, tuple) else (lineno,)
    assert error.lineno in allowed_lines, str(error)
    if error.lineno is not None:
        line = code.splitlines()[error.lineno - 1].strip()
        assert str(error).startswith(f"line {error.lineno}: {line}  -> ")


FORBIDDEN = [c for c in CORPUS if c[2] == "forbidden"]


@pytest.mark.parametrize(
    ("code", "lineno"), [(c[1], c[3]) for c in FORBIDDEN], ids=[c[0] for c in FORBIDDEN]
)
def test_runtime_guards_refuse_without_static_check(monkeypatch, code, lineno):
    """Defense in depth: RestrictedPython and the runtime guards alone refuse each one."""
    monkeypatch.setattr(compiler._StaticCheck, "run", lambda self, tree: None)
    monkeypatch.setattr(sandbox, "_compile_cached", compiler.compile_candidate)
    with pytest.raises(RewardCodeError) as info:
        _compile(code)
    assert info.value.kind == "forbidden", str(info.value)
    assert info.value.lineno == lineno


def _children() -> set[int]:
    """Pids of this process's children, zombies included (from /proc)."""
    found = set()
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == os.getpid():
            found.add(int(entry))
    return found


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
def test_no_zombies_and_parent_limits_unchanged():
    limits = resource.getrlimit(resource.RLIMIT_AS), resource.getrlimit(resource.RLIMIT_CPU)
    threads = torch.get_num_threads()
    before = _children()
    for code, kind in [
        (_body("while True:", "    pass"), "timeout"),
        (_body("x = 10 ** (10 ** 8)", "return state['height'], {}"), "timeout"),
        (_body("x = [0] * 10 ** 9", "return state['height'], {}"), "memory"),
    ]:
        with pytest.raises(RewardCodeError) as info:
            _compile(code, timeout_s=0.5)
        assert info.value.kind == kind
    assert _children() <= before
    assert (
        resource.getrlimit(resource.RLIMIT_AS),
        resource.getrlimit(resource.RLIMIT_CPU),
    ) == limits
    assert torch.get_num_threads() == threads


def test_guards_refuse_direct_use():
    torch_ns = MODULES["torch"]
    for call in (
        lambda: guarded_getattr(torch_ns, "load"),
        lambda: guarded_getattr(torch.zeros(2), "numpy"),
        lambda: guarded_getattr(torch.zeros(2), "__class__"),
        lambda: guarded_getattr("{}", "format"),
        lambda: guarded_getattr(str, "format_map"),
        lambda: guarded_import("os"),
        lambda: guarded_import("torch", level=1),
        lambda: guarded_write(torch_ns),
    ):
        with pytest.raises(RewardCodeError) as info:
            call()
        assert info.value.kind == "forbidden"


# --- good programs -----------------------------------------------------------------------


def test_eureka_style_reply_computes_the_right_values():
    program = _compile(EUREKA_REPLY)
    assert program.component_names == ("upright", "speed", "action_cost")
    reward, components = program(*_inputs())
    upright = [1.0, math.exp(-1), math.exp(-2), math.exp(-4)]
    speed = [0.0, math.tanh(1.0), math.tanh(-1.0), math.tanh(0.5)]
    cost = [0.0, 0.01, 0.02, 0.005]
    expected = [u + 0.5 * s - c for u, s, c in zip(upright, speed, cost, strict=True)]
    assert reward.dtype == torch.float32 and reward.shape == (4,)
    torch.testing.assert_close(reward, torch.tensor(expected))
    torch.testing.assert_close(components["upright"], torch.tensor(upright))
    torch.testing.assert_close(components["action_cost"], -torch.tensor(cost))


def test_candidate_cannot_change_the_callers_tensors():
    program = _compile(
        _body(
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
    state, action = _inputs()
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
    program = _compile(code)
    reward, components = program(*_inputs())
    assert reward.shape == (4,)
    scripted = _compile(
        "import torch\n\n@torch.jit.script\ndef compute_reward(s, a):\n    return a[:, 0], {}\n"
    )
    torch.testing.assert_close(scripted(*_inputs())[0], _inputs()[1][:, 0])
    assert program.component_names == ("relu", "softplus", "speed", "count", "zero_d")
    assert all(v.shape == (4,) and v.dtype == torch.float32 for v in components.values())
    torch.testing.assert_close(components["count"], torch.full((4,), 2.0))


def test_outputs_are_coerced():
    program = _compile(
        _body(
            "r = (state['height'] > 1).unsqueeze(-1)",
            "return r, {'i': (action > 0).sum(dim=-1), 'd': state['height'].double()}",
        )
    )
    reward, components = program(*_inputs())
    assert reward.dtype == torch.float32 and reward.shape == (4,)
    torch.testing.assert_close(reward, torch.tensor([0.0, 1.0, 0.0, 1.0]))
    torch.testing.assert_close(components["i"], torch.tensor([0.0, 1.0, 2.0, 2.0]))
    assert components["d"].dtype == torch.float32


def test_failures_during_training_raise_reward_code_errors():
    code = _body(
        "if bool((action > 5).any()):",
        "    return state['height'] * float('nan'), {}",
        "if bool((action < -5).any()):",
        "    return state['nope'], {}",
        "if bool((action > 2).any()):",
        "    while True:",
        "        pass",
        "return state['height'], {}",
    )
    program = _compile(code)
    state, action = _inputs()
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
    program = _compile(EUREKA_REPLY)
    clone = pickle.loads(pickle.dumps(program))
    assert (clone.code, clone.task_name, clone.component_names) == (
        program.code,
        "toy",
        program.component_names,
    )
    first, second = program(*_inputs()), clone(*_inputs())
    torch.testing.assert_close(first[0], second[0])
    assert first[1].keys() == second[1].keys()


def test_unpickling_does_not_smoke_test():
    program = _compile(_body("return state['height'] / 0.0, {}"), smoke_test=False)
    clone = pickle.loads(pickle.dumps(program))
    with pytest.raises(RewardCodeError, match="NaN or inf"):
        clone(*_inputs())


def test_reward_code_error_carries_its_fields_and_pickles():
    error = RewardCodeError("runtime", "boom", 3, "x = 1")
    assert str(error) == "line 3: x = 1  -> boom"
    copy = pickle.loads(pickle.dumps(error))
    assert (copy.kind, copy.detail, copy.lineno, copy.line) == ("runtime", "boom", 3, "x = 1")
    with pytest.raises(ValueError):
        RewardCodeError("nonsense", "x")


def test_per_call_overhead_is_small():
    program = _compile(EUREKA_REPLY, smoke_test=False)
    state = {"height": torch.randn(16), "vel": torch.randn(16, 3)}
    action = torch.rand(16, 2) * 2 - 1
    view = StateView(dict(state))

    def per_call(fn, n: int = 300) -> float:
        fn()
        start = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - start) / n

    raw = min(per_call(lambda: program._fn(view, action)) for _ in range(3))
    full = min(per_call(lambda: program(state, action)) for _ in range(3))
    print(f"per-call overhead {1e6 * (full - raw):.1f} us (raw {1e6 * raw:.1f} us)")
    assert full - raw < 500e-6  # ~25 us measured; generous for a loaded machine


def test_smoke_test_is_cheap():
    start = time.perf_counter()
    _compile(_body("return state['height'], {}"))
    elapsed = time.perf_counter() - start
    print(f"compile + forked smoke test {1e3 * elapsed:.1f} ms")
    assert elapsed < 2.0

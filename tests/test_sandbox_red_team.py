"""The sandbox against a red team: each way out that was found, and variants of it.

Candidate code must never run in the search process, leave nothing behind that touches the
trainer or another candidate (grad mode, finalizers, random streams), fail compiling only
with a ``RewardCodeError``, and hit real caps. The unit cases go through ``compile_reward``
and real trainings; the search cases run the way a search runs: the meta-environment,
training worker processes, the reused smoke-test child, and real PPO trainings of the
benign candidates beside the hostile ones. The only test double is the designer, which
hands in the hostile code at chosen nodes and is otherwise the real programmatic one.
"""

from __future__ import annotations

import math
import os
import resource
import time

import pytest
import torch
from sandbox_helpers import TASK as TOY

import envs
import rf_gym
from rf_gym import ProcessExecutor
from rf_gym.designers import ProgrammaticDesigner
from rf_gym.reward import RewardCodeError, compile_reward, sandbox
from rf_gym.reward.compiler import MAX_NESTING
from rf_gym.reward.outputs import MAX_COMPONENTS, MAX_NAME_CHARS
from rf_gym.reward.smoke_server import SmokeServer
from rf_gym.training import PPOConfig, TrainingPlan, train

CARTPOLE = "cartpole-swingup"
RETURN = "    return state['pole_angle_cos'], {}\n"
HEAD = "import torch\nimport math\n"


def program(*lines: str, module: str = "") -> str:
    body = "".join(f"    {line}\n" for line in lines)
    return f"{HEAD}{module}def compute_reward(state, action):\n{body}{RETURN}"


STUCK_IN_NO_GRAD = HEAD + """\
def _stuck():
    with torch.no_grad():
        while True:
            try:
                yield 1
            except:
                pass
_keep = _stuck()
next(_keep)
def compute_reward(state, action):
""" + RETURN

OUT_OF_ORDER = HEAD + """\
def _hold():
    with torch.no_grad():
        yield 1
        yield 2
a, b = _hold(), _hold()
next(a)
next(b)
next(a)
def compute_reward(state, action):
""" + RETURN

FINALIZER = HEAD + """\
def _late():
    try:
        yield 1
    finally:
        m = torch.ones(2000, 2000)
        for _ in range(40):
            m = m @ m * 0.0
def compute_reward(state, action):
    g = _late()
    next(g)
    cycle = [g]
    cycle.append(cycle)
""" + RETURN

NOT_NOT = HEAD + "x = " + "not " * 300 + "1\ndef compute_reward(state, action):\n" + RETURN

GATED_CRASH = HEAD + """\
try:
    _room = [torch.ones(2 ** 24) for _ in range(20)]
    _outside = True
except Exception:
    _outside = False
_room = None
if _outside:
    _m = map(abs, [1])
    for _ in range(500_000):
        _m = map(abs, _m)
    next(_m)
def compute_reward(state, action):
""" + RETURN
"""Benign in the smoke test (whose address-space cap refuses the 1.3 GB of tensors), and
anywhere else, at module level, a C-stack overflow through 500,000 nested iterators: it
killed the search process when the parent ran module code to build the program."""

RESEEDS = HEAD + """\
torch.manual_seed(123)
noise = torch.rand(3)
def compute_reward(state, action):
    torch.manual_seed(7)
    return state['pole_angle_cos'] + 0.0 * torch.rand(state['pole_angle_cos'].shape), {}
"""


# ------------------------------------------------------------------- compile time
@pytest.mark.parametrize(("code", "line", "needle"), [
    (STUCK_IN_NO_GRAD, 7, "generators and coroutines"),
    (OUT_OF_ORDER, 5, "generators and coroutines"),
    (FINALIZER, 5, "generators and coroutines"),
    (program("f = lambda: (yield)"), 4, "generators and coroutines"),
    (HEAD + "async def helper():\n    return 1\n" + program(), 3, "generators and coroutines"),
    (program("class A:", "    def __del__(self):", "        pass"), 5, "__del__"),
], ids=["stuck_in_no_grad", "out_of_order", "finalizer", "lambda_yield", "async", "del"])
def test_code_that_could_run_after_its_call_is_refused_with_its_line(code, line, needle):
    with pytest.raises(RewardCodeError) as info:
        compile_reward(code, envs.make_task(CARTPOLE))
    assert info.value.kind == "forbidden" and info.value.lineno == line, str(info.value)
    assert needle in str(info.value)
    assert torch.is_grad_enabled()


@pytest.mark.parametrize("code", [
    NOT_NOT,
    HEAD + "x = " + "abs(" * 190 + "1" + ")" * 190 + "\n" + program(),
    HEAD + "x = " + "-" * 5000 + "1\n" + program(),
    HEAD + "x = " + "+".join(["1"] * 30_000) + "\n" + program(),
    HEAD + "x = " + "[" * 150 + "]" * 150 + "\n" + program(),
    HEAD + "x = " + "1 if 1 else " * 400 + "1\n" + program(),
], ids=["not_not", "calls", "unary", "long_sum", "lists", "conditionals"])
def test_absurdly_nested_code_is_a_reward_code_error(code):
    with pytest.raises(RewardCodeError) as info:
        compile_reward(code, envs.make_task(CARTPOLE))
    assert info.value.kind == "syntax", str(info.value)
    if info.value.lineno is not None:
        assert info.value.lineno == 3
        assert f"nested more than {MAX_NESTING} levels" in str(info.value)


def test_compiling_runs_no_candidate_code_in_this_process():
    """Module code that burns a second of CPU: the smoke-test child pays it, this process
    only when it calls the program."""
    burn = program(module="_t = 0\nfor _i in range(900_000):\n    _t += math.sin(_i) * _i % 7\n")
    task = envs.make_task(CARTPOLE)

    def cpu() -> float:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime

    before = cpu()
    compiled = compile_reward(burn, task)
    spent = cpu() - before
    state, action = sandbox.sample_inputs(task, 4)
    compiled(state, action)
    assert spent < 0.15 < cpu() - before, (spent, cpu() - before)


def test_a_training_starts_from_clean_torch_state_whatever_ran_before():
    cfg = PPOConfig(num_envs=4, frames_per_batch=512, minibatch_size=256, epochs=1,
                    eval_episodes=1)
    clean = train(CARTPOLE, "native", TrainingPlan(frames=1024, seeds=(0,), ppo=cfg))
    torch.set_grad_enabled(False)
    try:
        dirty = train(CARTPOLE, "native", TrainingPlan(frames=1024, seeds=(0,), ppo=cfg))
    finally:
        torch.set_grad_enabled(True)
    assert clean.ok and dirty.ok, dirty.error
    assert dirty.score == clean.score


# ------------------------------------------------------------------------- caps
@pytest.mark.parametrize(("line", "what"), [
    ("d = torch.diag(torch.zeros(5000))", "torch.diag"),
    ("d = torch.zeros(5000).diag()", "Tensor.diag"),
    ("a = torch.zeros(5000)\n    d = torch.einsum('i,j->ij', a, a)", "torch.einsum"),
    ("a = torch.zeros(5000)\n    d = torch.tensordot(a, a, 0)", "torch.tensordot"),
    ("a = torch.zeros(5000, 1)\n    d = a @ a.T", "the @ operator"),
    ("a = torch.zeros(5000, 1)\n    a @= a.T", "the @ operator"),
    ("a = torch.zeros(5000, 1)\n    d = torch.matmul(a, a.T)", "torch.matmul"),
    ("a = torch.zeros(5000, 1)\n    d = a.mm(a.T)", "Tensor.mm"),
    ("a = torch.zeros(10, 5000, 1)\n    d = torch.bmm(a, a.mT)", "torch.bmm"),
    ("a = torch.zeros(5000, 1)\n    d = torch.inner(a, a)", "torch.inner"),
    ("a = torch.zeros(3, 2000, 1)\n    b = torch.zeros(4, 2000, 1)\n"
     "    d = torch.inner(a, b)", "torch.inner"),
], ids=["diag", "diag_method", "einsum", "tensordot", "matmul_op", "matmul_inplace",
        "matmul", "mm", "bmm", "inner", "inner_batched"])
def test_the_element_cap_holds_for_products(line, what):
    with pytest.raises(RewardCodeError) as info:
        compile_reward(program(line), envs.make_task(CARTPOLE))
    assert info.value.kind == "memory" and what in str(info.value), str(info.value)


@pytest.mark.parametrize(("fn", "numel", "args"), [
    (torch.einsum, "einsum_numel", ("i,j->ij", torch.zeros(3), torch.zeros(4))),
    (torch.einsum, "einsum_numel", ("bij,bjk", torch.zeros(7, 2, 3), torch.zeros(7, 3, 5))),
    (torch.einsum, "einsum_numel", ("...ij,...jk->...ik", torch.zeros(7, 2, 3),
                                    torch.zeros(7, 3, 5))),
    (torch.einsum, "einsum_numel", ("i...,j...->ij...", torch.zeros(3, 6), torch.zeros(4, 6))),
    (torch.einsum, "einsum_numel", ("i...j,j->i...", torch.zeros(3, 5, 2, 4), torch.zeros(4))),
    (torch.tensordot, "tensordot_numel", (torch.zeros(3, 4, 5), torch.zeros(4, 5, 6), 2)),
    (torch.tensordot, "tensordot_numel", (torch.zeros(3, 4), torch.zeros(5, 6), 0)),
    (torch.tensordot, "tensordot_numel", (torch.zeros(3, 4), torch.zeros(4, 6), ([1], [0]))),
    (torch.matmul, "matmul_numel", (torch.zeros(5, 2, 3), torch.zeros(3, 4))),
    (torch.matmul, "matmul_numel", (torch.zeros(1, 2, 3), torch.zeros(6, 3, 4))),
    (torch.matmul, "matmul_numel", (torch.zeros(3), torch.zeros(3, 4))),
    (torch.inner, "inner_numel", (torch.zeros(2, 3, 4), torch.zeros(5, 4))),
    (torch.diag, "diag_numel", (torch.zeros(4), 2)),
])
def test_product_sizes_are_worked_out_as_torch_makes_them(fn, numel, args):
    from rf_gym.reward import products

    assert getattr(products, numel)(*args) == fn(*args).numel()


def test_products_under_the_cap_give_torchs_own_results():
    code = program("a = torch.arange(6.0).reshape(2, 3)",
                   "b = torch.einsum('ij,kj->ik', a, a) - a @ a.T",
                   "c = torch.tensordot(a, a, dims=([1], [1])) - torch.matmul(a, a.mT)",
                   "d = torch.diag(torch.ones(3), 1).sum() - 3.0",
                   "total = b.abs().sum() + c.abs().sum() + d.abs()",
                   "return state['pole_angle_cos'] * 0.0 + total, {}")
    task = envs.make_task(CARTPOLE)
    reward, _ = compile_reward(code, task)(*sandbox.sample_inputs(task, 4))
    assert reward.abs().max().item() == 0.0


@pytest.mark.parametrize("lines", [
    ("s = sum(map(abs, range(10 ** 6))) + sum(map(abs, range(10 ** 6)))",),
    ("s = list(zip(range(10 ** 6), range(10 ** 6))) + list(enumerate(range(10 ** 6)))",),
    ("s = [x for x in filter(None, range(10 ** 6))] + list(reversed(range(10 ** 6)))",),
    ("while True:", "    try:", "        while True:", "            pass", "    except:",
     "        pass"),
    ("n = 0", "while True:", "    try:", "        n += 1", "    except Exception:",
     "        pass"),
], ids=["sum_map", "zip_enumerate", "filter_reversed", "bare_except", "except_exception"])
def test_no_construct_escapes_the_loop_budget(lines):
    start = time.monotonic()
    with pytest.raises(RewardCodeError) as info:
        compile_reward(program(*lines), envs.make_task(CARTPOLE))
    assert info.value.kind == "timeout" and "iterations in one call" in str(info.value)
    assert time.monotonic() - start < 4.0


def test_the_deadline_bounds_what_the_loop_budget_cannot_count():
    slow = program("s = sorted(range(10 ** 6), key=lambda i: math.sin(i) * math.cos(i))",
                   "s = sorted(range(10 ** 6), key=lambda i: math.sin(i) * math.cos(i))",
                   "s = sorted(range(10 ** 6), key=lambda i: math.sin(i) * math.cos(i))")
    start = time.monotonic()
    with pytest.raises(RewardCodeError) as info:
        compile_reward(slow, envs.make_task(CARTPOLE), timeout_s=0.5)
    assert info.value.kind == "timeout" and time.monotonic() - start < 3.0


def test_hash_is_refused_and_sets_iterate_in_one_order():
    with pytest.raises(RewardCodeError) as info:
        compile_reward(program("h = hash('speed')"), envs.make_task(CARTPOLE))
    assert info.value.kind == "forbidden" and "changes from one process" in str(info.value)
    ordered = program("w = [len(n) for n in {'zeta', 'alpha', 'mid'}]",
                      "return state['pole_angle_cos'] * (w[0] * 100 + w[1] * 10 + w[2]), {}")
    task = envs.make_task(CARTPOLE)
    state, action = sandbox.sample_inputs(task, 2)
    reward, _ = compile_reward(ordered, task)(state, action)
    assert torch.allclose(reward, state["pole_angle_cos"] * 534)  # alpha, mid, zeta


@pytest.mark.parametrize(("components", "needle"), [
    ("{'x' * 1_000_000: up}", f"names are 1 to {MAX_NAME_CHARS} printable"),
    ("{'a\\nb': up}", "printable characters on one line"),
    ("{'': up}", "names are 1 to"),
    ("{'c%d' % i: up for i in range(20_000)}", f"at most {MAX_COMPONENTS} are allowed"),
], ids=["long", "newline", "empty", "many"])
def test_component_names_are_bounded(components, needle):
    code = f"{HEAD}def compute_reward(state, action):\n    up = state['pole_angle_cos']\n" \
           f"    return up, {components}\n"
    with pytest.raises(RewardCodeError) as info:
        compile_reward(code, envs.make_task(CARTPOLE))
    assert info.value.kind == "components" and needle in str(info.value)
    assert len(str(info.value)) < 400


# ------------------------------------------------------------ harmless code, clear words
def test_harmless_constructs_models_write_are_accepted():
    code = HEAD + """\
class Weights:
    upright = 2.0
    def __init__(self, speed):
        self.speed = speed
    def total(self, up, vel):
        return self.upright * up + self.speed * vel
w = Weights(0.5)
def compute_reward(state, action):
    up, vel = state['pole_angle_cos'], state['cart_velocity']
    name = "c{}".format(0)
    label = "{:.2f}|{name!r}".format(1.0, name=name)
    smooth = torch.special.expit(up) + torch.special.log1p(vel.abs())
    return w.total(up, vel), {name: smooth, label: up * 0.0}
"""
    task = envs.make_task(CARTPOLE)
    compiled = compile_reward(code, task)
    assert compiled.component_names == ("c0", "1.00|'c0'")
    state, action = sandbox.sample_inputs(task, 4)
    reward, components = compiled(state, action)
    want = 2.0 * state["pole_angle_cos"] + 0.5 * state["cart_velocity"]
    assert torch.allclose(reward, want)
    assert torch.allclose(components["c0"], torch.sigmoid(state["pole_angle_cos"])
                          + torch.log1p(state["cart_velocity"].abs()))


@pytest.mark.parametrize(("code", "kind", "needle"), [
    ("def compute_reward(state, action):\n    torch.save(state, 'x')\n" + RETURN,
     "forbidden", "torch.save is not available"),
    (program("with torch.device('meta'):", "    x = torch.zeros(3)"), "forbidden",
     "needs another device"),
    (program("x = state['pole_angle_cos'].to('cuda')"), "forbidden", ".to('cuda') is not"),
    (program("raise MemoryError('fake')"), "runtime", "MemoryError: fake"),
    (program("s = '{0.__class__}'.format(action)"), "forbidden", "format field"),
    (program("class B:", "    pass", "B().weight = 1"), "forbidden", "self.<name>"),
], ids=["save_without_import", "device_context", "to_cuda", "raised_memory_error",
        "format_attribute", "attribute_of_instance"])
def test_refusals_say_what_the_code_did(code, kind, needle):
    with pytest.raises(RewardCodeError) as info:
        compile_reward(code, envs.make_task(CARTPOLE))
    assert info.value.kind == kind and needle in str(info.value), str(info.value)
    assert info.value.lineno is not None


def _crashing_build(code, task_name, variables, action_dim, compiled):
    """A test double for a C-level crash in candidate code (the sandbox leaves candidate
    code no way to make one): candidate-named code that dereferences a null pointer."""
    crash = compile("import ctypes\n\nctypes.string_at(0)\n", "<reward>", "exec")
    return lambda state, action: exec(crash, {})


def test_a_crash_in_the_smoke_test_names_its_line_and_is_not_called_memory():
    server = SmokeServer(_crashing_build, 256)
    try:
        with pytest.raises(RewardCodeError) as info:
            server.test(program(), TOY, lambda: sandbox.sample_inputs(TOY, 8), 3.0, key=8)
    finally:
        server.close()
    error = info.value
    assert error.kind == "runtime" and "crashed (SIGSEGV)" in str(error), str(error)
    assert error.lineno == 3 and "out of memory" not in str(error), server._last_report


# ------------------------------------------------------------------- in a search
class Planted(ProgrammaticDesigner):
    """The real programmatic designer, except at the nodes given: their code is replaced."""

    def __init__(self, planted: dict[int, str]) -> None:
        super().__init__()
        self.planted = planted

    def propose(self, request, tree):
        proposal = super().propose(request, tree)
        if request.node_id in self.planted:
            proposal.code = self.planted[request.node_id]
        return proposal


SMALL = PPOConfig(num_envs=4, frames_per_batch=512, minibatch_size=256, epochs=2,
                  eval_episodes=1)
GATED_CRASH_QUICK = GATED_CRASH.replace("range(500_000)", "range(50_000)")
"""50,000 nested iterators: 500,000 take 9-11 s here, near one call's 10-s limit."""
HOSTILE = {1: STUCK_IN_NO_GRAD, 2: GATED_CRASH_QUICK, 4: FINALIZER, 5: RESEEDS, 7: NOT_NOT}


def _search(planted: dict[int, str]) -> list:
    env = rf_gym.parallel_env(task=CARTPOLE, slots=8, budget=8, frames_per_candidate=2048,
                              ppo=SMALL, designer=Planted(planted),
                              executor=ProcessExecutor(workers=2), cache=False)
    env.reset(seed=3)
    env.step({agent: {"operator": 0, "node": 0, "partners": [0] * 9} for agent in env.agents})
    nodes = env.tree.candidates
    env.close()
    return nodes


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_hostile_candidates_fail_alone_and_their_neighbours_train_as_if_alone():
    hostile = _search(HOSTILE)
    clean = _search({})
    assert torch.is_grad_enabled()  # this process, the search's, is untouched
    by_id = {n.id: n for n in hostile}
    for node_id in (1, 4, 7):  # refused before any process ran them
        assert by_id[node_id].status == "failed"
        assert by_id[node_id].failure == "reward_code", by_id[node_id].error
    crashed = by_id[2]
    assert crashed.status == "failed" and "RecursionError" in crashed.error, crashed.error
    assert by_id[5].status == "ok" and math.isfinite(by_id[5].score)
    for mine, alone in zip(hostile, clean, strict=True):
        if mine.id not in HOSTILE:
            assert mine.status == alone.status == "ok", (mine.id, mine.error)
            assert mine.score == alone.score and mine.curves == alone.curves, mine.id

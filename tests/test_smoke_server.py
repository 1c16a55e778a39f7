"""The reused smoke-test child: one fork for many tests, a fresh one after a kill or a
hang, the same outcomes as a fork per test, and never outliving its parent."""

from __future__ import annotations

import os
import signal
import time

import pytest
from reward_corpus import CORPUS
from sandbox_helpers import MEMORY_MB, TASK, body

from rf_gym.reward import RewardCodeError, sandbox, smoke
from rf_gym.reward.smoke import sample_inputs
from rf_gym.reward.smoke_server import SmokeServer

pytestmark = pytest.mark.skipif(not hasattr(os, "fork") or not os.path.isdir("/proc/self"),
                                reason="needs fork and /proc")

OK = body("return state['height'], {'up': state['height']}")
HANG_IN_C = body("m = torch.ones(4000, 4000)", "x = m @ m", "return state['height'], {}")
"""One long matrix product: C code that the alarm cannot interrupt, only the deadline."""


def run(server: SmokeServer, code: str, timeout_s: float = 3.0) -> tuple[str, ...]:
    return server.test(code, TASK, lambda: sample_inputs(TASK, 8), timeout_s, key=8)


def fork_per_test(code: str) -> tuple[str, ...]:
    def build():
        return sandbox.RewardProgram(code, TASK.name, tuple(TASK.state_variables),
                                     TASK.action_dim)

    return smoke.run_smoke_test(build, code.splitlines(), TASK, timeout_s=3.0,
                                memory_mb=MEMORY_MB)


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_one_child_serves_many_tests():
    server = SmokeServer(sandbox.build_in_child, MEMORY_MB)
    try:
        assert run(server, OK) == ("up",)
        pid = server.pid
        for i in range(5):
            assert run(server, body(f"return state['height'] * {i}, {{'c{i}': action[:, 0]}}")
                       ) == (f"c{i}",)
        assert server.pid == pid and server.forks == 1
    finally:
        server.close()
    assert not alive(pid)


@pytest.mark.parametrize(("code", "kind", "needle"),
                         [(c[1], c[2], c[4]) for c in CORPUS if c[2] != "forbidden"],
                         ids=[c[0] for c in CORPUS if c[2] != "forbidden"])
def test_same_outcome_as_a_fork_per_test(code, kind, needle):
    """Every runtime entry of the hostile corpus fails the same way in the reused child
    (then a well-behaved program still passes in whatever child follows)."""
    server = SmokeServer(sandbox.build_in_child, MEMORY_MB)
    try:
        with pytest.raises(RewardCodeError) as fresh:
            fork_per_test(code)
        with pytest.raises(RewardCodeError) as reused:
            run(server, code)
        assert (reused.value.kind, reused.value.lineno) == (fresh.value.kind, fresh.value.lineno)
        assert needle in str(reused.value)
        assert run(server, OK) == ("up",)
    finally:
        server.close()


def test_a_hang_kills_the_child_and_the_next_test_forks_a_fresh_one():
    server = SmokeServer(sandbox.build_in_child, 1024)
    try:
        run(server, OK)
        first = server.pid
        start = time.monotonic()
        with pytest.raises(RewardCodeError) as info:
            run(server, HANG_IN_C, timeout_s=0.5)
        assert info.value.kind == "timeout" and time.monotonic() - start < 3.0
        assert server.pid is None and not alive(first)
        assert run(server, OK) == ("up",) and server.forks == 2
    finally:
        server.close()


@pytest.mark.parametrize("new_inputs", [False, True])
def test_a_child_killed_between_tests_is_replaced(new_inputs):
    """Whether the next test's inputs were sent to the dead child or not."""
    server = SmokeServer(sandbox.build_in_child, MEMORY_MB)
    try:
        run(server, OK)
        os.kill(server.pid, signal.SIGKILL)
        time.sleep(0.1)
        if new_inputs:
            out = server.test(OK, TASK, lambda: sample_inputs(TASK, 4), 3.0, key=4)
        else:
            out = run(server, OK)
        assert out == ("up",) and server.forks == 2
    finally:
        server.close()


def test_the_child_dies_with_its_parent():
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # a parent that starts a server, reports its pid and is killed
        try:
            server = SmokeServer(sandbox.build_in_child, MEMORY_MB)
            run(server, OK)
            os.write(write_fd, str(server.pid).encode())
            time.sleep(60)
        finally:
            os._exit(0)
    os.close(write_fd)
    server_pid = int(os.read(read_fd, 32))
    os.close(read_fd)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    deadline = time.monotonic() + 5.0
    while alive(server_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(server_pid)


def test_outcomes_are_kept_by_code_hash(monkeypatch):
    calls = []
    real = SmokeServer.start

    def counting(self, code, *args, **kwargs):  # a spy around the real server
        calls.append(code)
        return real(self, code, *args, **kwargs)

    monkeypatch.setattr(SmokeServer, "start", counting)
    code = body("return state['height'] * 7.5, {'kept': state['height']}")
    bad = body("return state['nope'], {}")
    for _ in range(3):
        assert sandbox.compile_reward(code, TASK).component_names == ("kept",)
        with pytest.raises(RewardCodeError) as info:
            sandbox.compile_reward(bad, TASK)
        assert "nope" in str(info.value)
    assert calls == [code, bad]


def test_a_started_test_lets_the_caller_work_past_the_time_limit():
    """``start`` returns at once; an answer the child sent in time counts even when the
    caller collects it after the time limit, and the server is free for the next test."""
    server = SmokeServer(sandbox.build_in_child, MEMORY_MB)
    try:
        test = server.start(OK, TASK, lambda: sample_inputs(TASK, 8), 0.3, key=8)
        time.sleep(0.6)
        assert test.result() == ("up",) and test.result() == ("up",)
        test = server.start(body("return state['nope'], {}"), TASK,
                            lambda: sample_inputs(TASK, 8), 3.0, key=8)
        with pytest.raises(RewardCodeError, match="nope"):
            test.result()
        assert run(server, OK) == ("up",) and server.forks == 1
    finally:
        server.close()


def test_start_compile_refuses_at_once_and_fails_at_the_wait():
    with pytest.raises(RewardCodeError) as info:
        sandbox.start_compile(body("import os", "return state['height'], {}"), TASK)
    assert info.value.kind == "forbidden"
    pending = sandbox.start_compile(body("return state['gone'] * 2, {}"), TASK)
    with pytest.raises(RewardCodeError, match="gone"):
        pending.result()
    pending = sandbox.start_compile(OK, TASK)
    assert pending.result().component_names == ("up",)


def test_a_second_start_first_reads_the_answer_in_flight():
    server = SmokeServer(sandbox.build_in_child, MEMORY_MB)
    try:
        bad = server.start(body("return state['nope'], {}"), TASK,
                           lambda: sample_inputs(TASK, 8), 3.0, key=8)
        good = server.start(OK, TASK, lambda: sample_inputs(TASK, 8), 3.0, key=8)
        assert good.result() == ("up",)
        with pytest.raises(RewardCodeError, match="nope"):
            bad.result()
        assert run(server, OK) == ("up",) and server.forks == 1
    finally:
        server.close()

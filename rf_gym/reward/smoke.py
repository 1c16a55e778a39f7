"""The bounded smoke test: run candidate code once, in a forked process with limits.

The child process (``os.fork``, so nothing is re-imported: a few milliseconds with torch
loaded) caps its address space at its current size plus ``memory_mb`` (``RLIMIT_AS``) and its
CPU time (``RLIMIT_CPU``), uses one torch thread, and arms a ``SIGALRM`` at 80% of the time
limit that interrupts Python-level code with the line it was running. The parent waits on a
pipe for at most ``timeout_s`` seconds, then kills the child; either way it reaps it, so no
zombie is left. The child answers with JSON: the component names, or an error's fields.
Where ``os.fork`` does not exist the test runs in-process, bounded only by the loop budget.
"""

from __future__ import annotations

import json
import math
import os
import re
import resource
import select
import signal
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from rf_gym.reward.errors import RewardCodeError, candidate_lineno, from_exception, line_text

_DEATH_BY_MEMORY = {signal.SIGKILL, signal.SIGABRT}
_DEATH_BY_CRASH = {signal.SIGSEGV, signal.SIGBUS, signal.SIGILL, signal.SIGFPE}
_CRASH_LINE = re.compile(r'File "<reward>", line (\d+)')


def crash_line(report: str) -> int | None:
    """The candidate line a ``faulthandler`` report names first (the innermost frame)."""
    match = _CRASH_LINE.search(report)
    return int(match.group(1)) if match else None


class _SmokeTimeout(BaseException):
    """Raised in the child by SIGALRM; a BaseException so ``except Exception`` can't eat it."""


def sample_inputs(task: Any, batch: int, seed: int = 0) -> tuple[dict[str, torch.Tensor], Any]:
    """A sample batch: ``task.sample_state`` as float32 tensors and actions in ``[-1, 1]``."""
    rng = np.random.default_rng(seed)
    state = {
        name: torch.as_tensor(value, dtype=torch.float32)
        for name, value in task.sample_state(batch, rng).items()
    }
    action = rng.uniform(-1.0, 1.0, size=(batch, task.action_dim)).astype(np.float32)
    return state, torch.from_numpy(action)


def run_smoke_test(
    build: Callable[[], Any],
    source_lines: list[str],
    task: Any,
    *,
    batch: int = 8,
    timeout_s: float = 5.0,
    memory_mb: int = 1024,
) -> tuple[str, ...]:
    """Builds a program and calls it once on a sample batch, within time and memory limits.

    Args:
        build: Makes the program (compiles and runs the module code); called in the child.
        source_lines: The candidate's lines, for error messages.
        task: The TaskSpec whose ``sample_state`` and ``action_dim`` give the inputs.
        batch: Sample batch size.
        timeout_s: Wall-clock limit for building plus the call.
        memory_mb: Memory the child may allocate beyond what it inherits.

    Returns:
        The names of the components the program returned.

    Raises:
        RewardCodeError: Whatever failed, including kinds ``timeout`` and ``memory``.
    """
    state, action = sample_inputs(task, batch)

    def body() -> list[str]:
        _, components = build()(state, action)
        return list(components)

    return tuple(run_bounded(body, source_lines, timeout_s=timeout_s, memory_mb=memory_mb))


def run_bounded(
    body: Callable[[], Any], source_lines: list[str], *, timeout_s: float, memory_mb: int
) -> Any:
    """Runs ``body()`` in a forked, limited child; returns its (JSON-able) result."""
    if not hasattr(os, "fork"):
        return _run_guarded(body, source_lines, timeout_s=None)
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: never returns
        os.close(read_fd)
        _child(body, source_lines, write_fd, timeout_s, memory_mb)
    os.close(write_fd)
    payload, status = None, None
    try:
        payload = _read_until(read_fd, time.monotonic() + timeout_s)
    finally:
        os.close(read_fd)
        status = _reap(pid, kill=payload is None)
    return _decode(payload, status, source_lines, timeout_s)


def _child(
    body: Callable[[], Any], lines: list[str], fd: int, timeout_s: float, memory_mb: int
) -> None:
    try:
        _limit_resources(memory_mb, timeout_s)
        torch.set_num_threads(1)
        message = answer(body, lines, timeout_s)
    except BaseException as exc:  # noqa: BLE001 - the child must always answer and exit
        message = {"error": from_exception(exc, lines).to_tuple()}
    try:
        data = json.dumps(message).encode()
        while data:
            data = data[os.write(fd, data) :]
    finally:
        os._exit(0)


def answer(body: Callable[[], Any], lines: list[str], timeout_s: float) -> dict[str, Any]:
    """A smoke-test child's answer: ``{"ok": body()}``, or ``{"error": fields}`` for whatever
    it raised, a timeout included (run under the alarm; never raises)."""
    try:
        return {"ok": _run_guarded(body, lines, timeout_s)}
    except RewardCodeError as exc:
        return {"error": exc.to_tuple()}
    except _SmokeTimeout:
        return {"error": RewardCodeError("timeout", _timeout_message(timeout_s)).to_tuple()}
    except BaseException as exc:  # noqa: BLE001 - the child must always answer
        return {"error": from_exception(exc, lines).to_tuple()}


def _run_guarded(body: Callable[[], Any], lines: list[str], timeout_s: float | None) -> Any:
    if timeout_s is not None:
        _arm_alarm(0.8 * timeout_s)
    try:
        return body()
    except _SmokeTimeout as exc:
        lineno = candidate_lineno(exc.__traceback__)
        raise RewardCodeError(
            "timeout", _timeout_message(timeout_s), lineno, line_text(lines, lineno)
        ) from None
    finally:
        if timeout_s is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)


def _arm_alarm(seconds: float) -> None:
    def on_alarm(signum: int, frame: Any) -> None:
        raise _SmokeTimeout

    try:
        signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, seconds)
    except ValueError:  # not the main thread: the parent's deadline still holds
        pass


def _limit_resources(memory_mb: int, timeout_s: float) -> None:
    cpu_s = math.ceil(timeout_s) + 1
    _lower_limit(resource.RLIMIT_CORE, 0)
    _lower_limit(resource.RLIMIT_CPU, cpu_s)
    current = address_space()
    if current is None:
        return  # no /proc: time limits only
    _lower_limit(resource.RLIMIT_AS, current + memory_mb * 2**20)


def address_space() -> int | None:
    """This process's address-space size in bytes (None without ``/proc``)."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return None


def _lower_limit(which: int, value: int) -> None:
    """Sets soft and hard limit to ``value`` (or the existing hard limit, if lower)."""
    _, hard = resource.getrlimit(which)
    if hard != resource.RLIM_INFINITY:
        value = min(value, hard)
    try:
        resource.setrlimit(which, (value, value))
    except (ValueError, OSError):
        pass  # the parent's deadline still holds


def _read_until(fd: int, deadline: float) -> bytes | None:
    """Reads ``fd`` to EOF; None if the deadline passes first."""
    chunks = []
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            return None
        chunk = os.read(fd, 65536)
        if not chunk:
            return b"".join(chunks)
        chunks.append(chunk)


def _reap(pid: int, kill: bool, grace_s: float = 1.0) -> int:
    """Waits for the child (killing it if asked, or if it lingers); returns its status."""
    try:
        if not kill:
            deadline = time.monotonic() + grace_s
            while time.monotonic() < deadline:
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    return status
                time.sleep(0.001)
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return os.waitpid(pid, 0)[1]
    except ChildProcessError:  # reaped elsewhere (SIGCHLD ignored, or a waitpid(-1) thread)
        return 0


def _decode(payload: bytes | None, status: int, lines: list[str], timeout_s: float) -> Any:
    if payload is None:
        raise RewardCodeError("timeout", _timeout_message(timeout_s))
    try:
        message = json.loads(payload) if payload else None
    except ValueError:
        message = None
    if message is None:
        raise _death_error(status)
    if "ok" in message:
        return message["ok"]
    kind, detail, lineno, line = message["error"]
    raise RewardCodeError(kind, detail, lineno, line or line_text(lines, lineno))


def _death_error(status: int, crash_report: str = "", lines: list[str] | None = None
                 ) -> RewardCodeError:
    """Why the smoke-test child died, with the candidate's line when the crash report
    (``faulthandler``'s traceback) names one."""
    if os.WIFSIGNALED(status):
        sig = signal.Signals(os.WTERMSIG(status))
        if sig is signal.SIGXCPU:
            return RewardCodeError("timeout", "the smoke test ran out of CPU time")
        lineno = crash_line(crash_report)
        where = line_text(lines or [], lineno)
        if sig in _DEATH_BY_CRASH:
            return RewardCodeError(
                "runtime", f"the smoke-test process crashed ({sig.name}) inside a C function "
                "called by the reward code: most often structures nested too deeply (iterators "
                "of iterators, say) or an address-space limit reached", lineno, where)
        if sig in _DEATH_BY_MEMORY:
            return RewardCodeError(
                "memory", f"the smoke-test process was killed by {sig.name} (out of memory?)",
                lineno, where)
        return RewardCodeError("runtime", f"the smoke-test process was killed by {sig.name}",
                               lineno, where)
    code = os.WEXITSTATUS(status) if os.WIFEXITED(status) else status
    return RewardCodeError("runtime", f"the smoke-test process exited ({code}) without answer")


def _timeout_message(timeout_s: float | None) -> str:
    limit = f"{timeout_s:g} s" if timeout_s is not None else "its time limit"
    return f"the smoke test did not finish within {limit} (an endless loop or a very slow op?)"

"""One long-lived smoke-test child per process, instead of a fork per candidate.

Forking a process that has torch loaded costs 10-25 ms (its page tables are copied), which
was most of a meta-step's own cost. :class:`SmokeServer` forks once and then runs smoke
tests one after another in that child, with the same limits as a fork per test
(:func:`~rf_gym.reward.smoke.run_bounded`): an address-space cap of the child's size at the
fork plus ``memory_mb``, a CPU-time limit per test (the soft ``RLIMIT_CPU``, moved up before
each test), a ``SIGALRM`` at 80% of the time limit that names the line it interrupted, and
the parent's wall-clock deadline, after which the child is killed and reaped; the next test
forks a fresh one. The child also leaves after :data:`MAX_TESTS` tests or once it has grown
by half its memory allowance, so one candidate's leftovers cannot weigh on many others, and it
dies with its parent (``PR_SET_PDEATHSIG``, and a check of its parent id).
"""

from __future__ import annotations

import atexit
import ctypes
import faulthandler
import fcntl
import json
import math
import os
import pickle
import resource
import select
import signal
import struct
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import torch

from rf_gym.reward import smoke
from rf_gym.reward.errors import RewardCodeError, line_text
from rf_gym.reward.isolation import reset_torch_state

MAX_TESTS = 256
"""Tests one child runs before it is replaced."""
_HEADER = struct.Struct("!I")
_PR_SET_PDEATHSIG = 1


Build = Callable[[str, str, tuple, int, "bytes | None"], Callable]
"""``build(code, task_name, variables, action_dim, compiled)``: the program to call, made in
the child (``compiled``: the marshalled code object the parent made, or None)."""


class SmokeServer:
    """Runs smoke tests in one reused child process (see the module docstring).

    Args:
        build: Makes a program in the child (the sandbox's ``RewardProgram``); the child is
            forked, so it is inherited, never pickled.
        memory_mb: Memory the child may allocate beyond its size when forked (MiB).
    """

    def __init__(self, build: Build, memory_mb: int = 1024) -> None:
        self.build = build
        self.memory_mb = memory_mb
        self.owner = os.getpid()
        self.pid: int | None = None
        self.forks = 0
        self._to_child: int | None = None
        self._from_child: int | None = None
        self._crashes: int | None = None  # the child's faulthandler reports
        self._last_report = ""  # what the crash pipe held when the last child was stopped
        self._lock = threading.RLock()
        self._in_flight: PendingTest | None = None
        self._sent: set = set()

    def test(self, code: str, task: Any, inputs: Callable[[], tuple[Mapping, torch.Tensor]],
             timeout_s: float, compiled: bytes | None = None, key: Any = None
             ) -> tuple[str, ...]:
        """Builds ``code`` for ``task`` in the child and calls it once on ``inputs()``, a
        ``(state, action)`` batch.

        ``key`` names the inputs: the child keeps the inputs of each key it has been sent,
        so they cross the pipe once per child, not once per test (tensors pickle slowly).
        ``compiled``: the candidate's code object, marshalled, when the caller has compiled
        it already (the child then skips compiling it again).

        Returns:
            The names of the components the program returned.

        Raises:
            RewardCodeError: Whatever failed, including kinds ``timeout`` and ``memory``.
        """
        return self.start(code, task, inputs, timeout_s, compiled, key).result()

    def start(self, code: str, task: Any, inputs: Callable[[], tuple[Mapping, torch.Tensor]],
              timeout_s: float, compiled: bytes | None = None, key: Any = None
              ) -> PendingTest:
        """:meth:`test` in two halves: sends the test to the child and returns at once with
        its :class:`PendingTest`, whose ``result()`` waits for the answer (what :meth:`test`
        returns or raises), so the caller can work while the child tests. One test is in
        flight at a time: starting another first reads the answer of the one in flight."""
        with self._lock:
            if self._in_flight is not None:
                self._in_flight.collect()
            deadline = self._send_test(code, task, inputs, timeout_s, compiled, key)
            self._in_flight = PendingTest(self, deadline, timeout_s, code.splitlines())
            return self._in_flight

    def _send_test(self, code: str, task: Any,
                   inputs: Callable[[], tuple[Mapping, torch.Tensor]], timeout_s: float,
                   compiled: bytes | None, key: Any) -> float:
        """Sends one test (forking a child first if there is none); returns its deadline."""
        key = (task.name, tuple(task.state_variables), task.action_dim, key)
        if self.pid is None:
            self._fork()
        batch = None
        if key not in self._sent:
            state, action = inputs()
            batch = (dict(state), action)
        request = pickle.dumps((code, task.name, key, batch, timeout_s, compiled))
        if not self._send(request):  # the child had gone: a fresh one needs the inputs
            if batch is None:
                state, action = inputs()
                request = pickle.dumps((code, task.name, key, (dict(state), action),
                                        timeout_s, compiled))
            self._send(request)  # should this fail too, the read reports the death
        self._sent.add(key)
        return time.monotonic() + timeout_s

    def _answer(self, deadline: float, timeout_s: float, lines: list[str]) -> list[str]:
        """Reads the child's answer to the test in flight."""
        payload, late = _read_reply(self._from_child, deadline)
        if payload is None:
            status, report = self._stop(kill=late), self._last_report
            if late:
                raise RewardCodeError("timeout", smoke._timeout_message(timeout_s))
            raise smoke._death_error(status, report, lines)
        message = json.loads(payload)
        if message.get("leaving"):
            self._stop(kill=False)
        if "ok" in message:
            return message["ok"]
        kind, detail, lineno, line = message["error"]
        raise RewardCodeError(kind, detail, lineno, line or line_text(lines, lineno))

    def _send(self, request: bytes) -> bool:
        """Sends a request; False if the child had gone (killed from outside between tests)
        and a fresh one was forked instead, which has not been sent the request."""
        try:
            _write(self._to_child, request)
            return True
        except OSError:
            self._stop(kill=True)
            self._fork()
            return False

    def _fork(self) -> None:
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        crash_r, crash_w = os.pipe()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # child: never returns
            os.close(to_child_w)
            os.close(from_child_r)
            os.close(crash_r)
            _serve(self.build, to_child_r, from_child_w, parent, self.memory_mb, crash_w)
        os.close(to_child_r)
        os.close(from_child_w)
        os.close(crash_w)
        fcntl.fcntl(crash_r, fcntl.F_SETFL, fcntl.fcntl(crash_r, fcntl.F_GETFL) | os.O_NONBLOCK)
        self.pid, self._to_child, self._from_child = pid, to_child_w, from_child_r
        self._crashes = crash_r
        self._sent: set = set()
        self.forks += 1

    def _stop(self, kill: bool) -> int:
        """Reaps the child (killing it if asked), keeps what its crash pipe holds in
        ``_last_report``, closes the pipes; returns the child's status."""
        pid, self.pid = self.pid, None
        status = 0 if pid is None else smoke._reap(pid, kill=kill)
        self._last_report = _read_available(self._crashes)  # complete: the child is gone
        for fd in (self._to_child, self._from_child, self._crashes):
            if fd is not None:
                os.close(fd)
        self._to_child, self._from_child, self._crashes = None, None, None
        return status

    def close(self) -> None:
        """Stops the child (the next test forks a new one)."""
        with self._lock:
            if self.pid is not None and os.getpid() == self.owner:
                self._stop(kill=True)


_servers: dict[int, SmokeServer] = {}
_servers_owner = os.getpid()


class PendingTest:
    """A smoke test sent to a :class:`SmokeServer`'s child: :meth:`result` reads its answer
    (the first call reads the pipe; later calls repeat the answer, or raise its error again)."""

    def __init__(self, server: SmokeServer, deadline: float, timeout_s: float,
                 lines: list[str]) -> None:
        self._server, self._deadline, self._timeout_s, self._lines = \
            server, deadline, timeout_s, lines
        self._answer: tuple[str, ...] | BaseException | None = None

    def collect(self) -> None:
        """Reads the answer from the child, once (the server does so before the next test)."""
        server = self._server
        with server._lock:
            if self._answer is not None:
                return
            server._in_flight = None
            try:
                self._answer = tuple(server._answer(self._deadline, self._timeout_s,
                                                    self._lines))
            except RewardCodeError as exc:
                self._answer = exc
            except BaseException as exc:  # interrupted: its reply would come late
                server._stop(kill=True)
                self._answer = exc
                raise

    def result(self) -> tuple[str, ...]:
        """The component names the program returned; raises what the test found."""
        self.collect()
        if isinstance(self._answer, BaseException):
            raise self._answer
        return self._answer


def shared_server(build: Build, memory_mb: int = 1024) -> SmokeServer:
    """This process's smoke server for a memory allowance (a forked process gets its own,
    never its parent's)."""
    global _servers_owner
    if _servers_owner != os.getpid():
        _servers.clear()
        _servers_owner = os.getpid()
    if memory_mb not in _servers:
        _servers[memory_mb] = SmokeServer(build, memory_mb)
    return _servers[memory_mb]


@atexit.register
def _close_shared() -> None:
    for server in _servers.values():
        server.close()


# ------------------------------------------------------------------------ the child
def _serve(build: Build, read_fd: int, write_fd: int, parent: int, memory_mb: int,
           crash_fd: int) -> None:
    try:
        _die_with(parent)
        faulthandler.disable()  # else enable() keeps whatever handler replaced its own since
        faulthandler.enable(os.fdopen(crash_fd, "wb", buffering=0), all_threads=False)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the parent to handle
        torch.set_num_threads(1)
        smoke._lower_limit(resource.RLIMIT_CORE, 0)
        start = smoke.address_space()
        if start is not None:
            smoke._lower_limit(resource.RLIMIT_AS, start + memory_mb * 2**20)
        for served in range(1, MAX_TESTS + 1):
            request = _read_request(read_fd, parent)
            if request is None:
                break
            message = _run_one(build, request)
            grown = smoke.address_space()
            if served == MAX_TESTS or (start is not None and grown is not None
                                       and grown - start > memory_mb * 2**19):
                message["leaving"] = True
            _write(write_fd, json.dumps(message).encode())
            if message.get("leaving"):
                break
    finally:
        os._exit(0)


def _die_with(parent: int) -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass  # not Linux: the parent-id check in _read_request still ends the child
    if os.getppid() != parent:
        os._exit(0)


def _read_available(fd: int | None) -> str:
    """What the child's crash pipe holds now (its ``faulthandler`` report, if it crashed)."""
    chunks = []
    while fd is not None:
        try:
            chunk = os.read(fd, 65536)
        except OSError:  # nothing more to read now (BlockingIOError), or closed
            break
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks).decode(errors="replace")


_inputs: dict[Any, tuple[Mapping, torch.Tensor]] = {}
"""The child's inputs, by key (see :meth:`SmokeServer.test`)."""


def _run_one(build: Build, request: bytes) -> dict[str, Any]:
    code, task_name, key, batch, timeout_s, compiled = pickle.loads(request)
    if batch is not None:
        _inputs[key] = batch
    state, action = _inputs[key]
    _, variables, action_dim, _ = key
    lines = code.splitlines()
    _, hard = resource.getrlimit(resource.RLIMIT_CPU)
    used = resource.getrusage(resource.RUSAGE_SELF)
    cpu_limit = math.ceil(used.ru_utime + used.ru_stime + timeout_s) + 1
    if hard == resource.RLIM_INFINITY or cpu_limit < hard:
        resource.setrlimit(resource.RLIMIT_CPU, (cpu_limit, hard))

    def body() -> list[str]:
        reset_torch_state()
        program = build(code, task_name, variables, action_dim, compiled)
        try:
            _, components = program(state, action)
        finally:
            program.close()
        return list(components)

    return smoke.answer(body, lines, timeout_s)


def _read_request(fd: int, parent: int) -> bytes | None:
    """The next request, or None when the parent closed the pipe or is gone."""
    while True:
        ready, _, _ = select.select([fd], [], [], 1.0)
        if ready:
            header = _read_exactly(fd, _HEADER.size)
            return None if header is None else _read_exactly(fd, _HEADER.unpack(header)[0])
        if os.getppid() != parent:
            return None


# ------------------------------------------------------------------------- framing
def _write(fd: int | None, data: bytes) -> None:
    if fd is None:
        raise OSError("no smoke-test child")
    data = _HEADER.pack(len(data)) + data
    while data:
        data = data[os.write(fd, data):]


def _read_exactly(fd: int, size: int) -> bytes | None:
    chunks, left = [], size
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _read_reply(fd: int | None, deadline: float) -> tuple[bytes | None, bool]:
    """One framed reply, or ``(None, late)``: the deadline passed (``late``) or the child
    is gone."""
    buffer, need, header_done = b"", _HEADER.size, False
    while fd is not None:
        if len(buffer) >= need:
            if header_done:
                return buffer[:need], False
            need, buffer = _HEADER.unpack(buffer[:need])[0], buffer[need:]
            header_done = True
            continue
        left = max(deadline - time.monotonic(), 0.0)  # past it: a reply already sent counts
        if not select.select([fd], [], [], left)[0]:
            return None, True
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        buffer += chunk
    return None, False

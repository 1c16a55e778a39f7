"""The per-call deadline, enforced from outside the candidate's frames.

An alarm raised inside candidate code is at the code's mercy: ``finally`` blocks run on the
way out (and may recurse for as long as they like), and a signal that arrives while the code
sits at the recursion limit is lost (CPython cannot call the handler and raises
``RecursionError`` instead, which the code may catch). So the deadline never raises in the
candidate's frames. A daemon thread of this process, the :class:`Watchdog`, holds every armed
call's deadline and, once one passes, *trips* that call's
:class:`~rf_gym.reward.budget.LoopBudget`. From then on the hooks the compiler put into the
code (``_tick_()`` in every ``while`` body, ``_getiter_`` in every ``for``, ``_check_()`` at
the top of every function, lambda, ``except`` handler and ``finally`` block) raise the
budget's ``BaseException`` at their next pass, so the call unwinds and fails with a
``timeout`` error. It works in any thread (the main thread, a Ray task's thread), costs a
lock and a dictionary entry a call, and the thread sleeps until the earliest deadline.

What it cannot stop is a single C-level operation already under way: those are bounded by
the sandbox's element cap and the address-space limit, and a training as a whole by its
executor, which kills a worker past its time limit.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import threading
import time
from collections.abc import Callable, Iterator


class Watchdog:
    """Trips the calls whose deadline has passed; one daemon thread, started on first use
    (and again in a forked child, which does not inherit it)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._armed: dict[int, tuple[float, Callable[[], None]]] = {}
        self._keys = itertools.count()
        self._wakes_at: float | None = None
        self._pid: int | None = None

    def arm(self, deadline: float, on_deadline: Callable[[], None]) -> int:
        """Calls ``on_deadline`` (in the watchdog's thread) once ``time.monotonic()`` passes
        ``deadline``, unless :meth:`disarm` comes first; returns the key to disarm with."""
        with self._cond:
            if self._pid != os.getpid():
                self._start()
            key = next(self._keys)
            self._armed[key] = (deadline, on_deadline)
            if self._wakes_at is None or deadline < self._wakes_at:
                self._cond.notify()
            return key

    def disarm(self, key: int) -> None:
        """Forgets a deadline. Once this returns, its ``on_deadline`` cannot run any more."""
        with self._cond:
            self._armed.pop(key, None)

    def _start(self) -> None:
        self._pid, self._wakes_at = os.getpid(), None
        self._armed.clear()
        threading.Thread(target=self._loop, name="rf_gym-call-watchdog", daemon=True).start()

    def _loop(self) -> None:
        pid = os.getpid()
        with self._cond:
            while self._pid == pid:
                now = time.monotonic()
                for key in [k for k, (at, _) in self._armed.items() if at <= now]:
                    try:
                        self._armed.pop(key)[1]()
                    except BaseException:  # noqa: BLE001, S110 - the thread must live on
                        pass
                self._wakes_at = min((at for at, _ in self._armed.values()), default=None)
                self._cond.wait(None if self._wakes_at is None else self._wakes_at - now)


WATCHDOG = Watchdog()
os.register_at_fork(after_in_child=lambda: WATCHDOG.__init__())


@contextlib.contextmanager
def call_deadline(seconds: float | None, on_deadline: Callable[[], None]) -> Iterator[None]:
    """Calls ``on_deadline`` from the watchdog's thread if the body is still running after
    ``seconds`` of wall time (a no-op for None). ``on_deadline`` trips the call's loop
    budget; it must not raise."""
    if seconds is None:
        yield
        return
    key = WATCHDOG.arm(time.monotonic() + seconds, on_deadline)
    try:
        yield
    finally:
        WATCHDOG.disarm(key)

"""The loop budget: how many loop iterations one call of candidate code may make.

RestrictedPython turns every ``for`` and comprehension into ``_getiter_(iterable)``, and the
compiler puts a ``_tick_()`` call at the top of every ``while`` body; both count against a
:class:`LoopBudget`, and so do the ``map``, ``filter``, ``zip``, ``enumerate`` and
``reversed`` of reward code (Python-level stand-ins: nesting a million of them ends in a
``RecursionError``, not in a C stack overflow). A set is iterated in the order of
:func:`~rf_gym.reward.ordering.ordered`, so the order never depends on the process's
string-hash seed.

The compiler also puts a ``_check_()`` call at the top of every function and lambda body,
every ``except`` handler and every ``finally`` block. It counts nothing; once the budget has
been tripped (by the loop count, or by the call's deadline from the watchdog thread of
``watchdog.py``) it raises, so after the deadline candidate code can neither start a
function, nor handle an error, nor run a ``finally`` block: the call unwinds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

from rf_gym.reward.errors import RewardCodeError
from rf_gym.reward.ordering import ordered

# Loop iterations (while-loop passes plus items drawn by for-loops) allowed in one call.
LOOP_BUDGET = 1_000_000


class LoopBudgetExceeded(BaseException):
    """Raised by the loop counter; a BaseException so that ``except Exception`` can't eat it."""


class LoopBudget:
    """Counts loop iterations of one call of candidate code.

    Once it has run out, or been :meth:`trip`-ped by a deadline, every further count raises
    again until :meth:`reset`, and :attr:`tripped` holds the error the call reports."""

    __slots__ = ("limit", "left", "tripped")

    def __init__(self, limit: int = LOOP_BUDGET) -> None:
        self.limit = limit
        self.left = limit
        self.tripped: RewardCodeError | None = None

    def reset(self) -> None:
        """Refills the budget (at the start of every call)."""
        self.left = self.limit
        self.tripped = None

    def trip(self, error: RewardCodeError | None = None) -> None:
        """Ends the budget now: loops stop at their next count, functions, handlers and
        ``finally`` blocks at their start, and the call fails. Safe to call from another
        thread (the watchdog): ``tripped`` is set before the count."""
        self.tripped = self.tripped or error or self._exhausted()
        self.left = -1

    def tick(self) -> None:
        """Counts one pass of a ``while`` loop."""
        self.left -= 1
        if self.left < 0:
            self.trip()
            raise LoopBudgetExceeded

    def check(self) -> None:
        """Raises once the budget has been tripped (the top of every function, handler and
        ``finally`` block of candidate code calls it)."""
        if self.tripped is not None:
            raise LoopBudgetExceeded

    def iterate(self, iterable: Iterable[Any]) -> Iterator[Any]:
        """Yields the items of ``iterable`` (a set's in sorted order), counting each."""
        for item in ordered(iterable):
            self.left -= 1
            if self.left < 0:
                self.trip()
                raise LoopBudgetExceeded
            yield item

    def builtins(self) -> dict[str, Callable[..., Any]]:
        """``map``, ``filter``, ``zip``, ``enumerate`` and ``reversed``, counted."""
        count = self.iterate
        return {
            "map": lambda fn, *its: (fn(*items) for items in count(zip(*map(ordered, its),
                                                                     strict=False))),
            "filter": lambda fn, it: (x for x in count(it) if (fn(x) if fn else x)),
            "zip": lambda *its, strict=False: count(zip(*map(ordered, its), strict=strict)),
            "enumerate": lambda it, start=0: count(enumerate(ordered(it), start)),
            "reversed": lambda seq: count(reversed(seq)),
        }

    def error(self) -> RewardCodeError:
        """The error the call reports: the deadline's, or the budget's."""
        return self.tripped or self._exhausted()

    def _exhausted(self) -> RewardCodeError:
        return RewardCodeError(
            "timeout",
            f"loops ran more than {self.limit:,} iterations in one call (an endless loop?)",
        )


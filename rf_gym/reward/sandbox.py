"""Compiling candidate reward code into a callable, picklable :class:`RewardProgram`.

``compile_reward`` checks the code (``compiler.py``), smoke-tests it in a time- and
memory-limited child process (``smoke.py``; one reused child, ``smoke_server.py``) and
returns a :class:`RewardProgram`. A smoke test's outcome is kept by code hash, so the same
code for the same task is tested once per process. Calling a program runs the candidate on
copies of the caller's tensors, under the guards of ``guards.py`` and the deadline of
``watchdog.py``, and checks what it returns (``outputs.py``); any problem is a
:class:`RewardCodeError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import marshal
import os
import time
import types
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch

from rf_gym.reward.budget import LoopBudget, LoopBudgetExceeded
from rf_gym.reward.compiler import compile_candidate
from rf_gym.reward.errors import RewardCodeError, from_exception
from rf_gym.reward.guards import StateView, make_globals
from rf_gym.reward.isolation import TorchState, changed_state_error
from rf_gym.reward.outputs import coerce_outputs
from rf_gym.reward.random_ops import RandomSource, drawing_from
from rf_gym.reward.signature import ENTRY_POINT, check_signature
from rf_gym.reward.smoke import run_smoke_test, sample_inputs
from rf_gym.reward.smoke_server import shared_server
from rf_gym.reward.watchdog import call_deadline

COMPILED_CACHE_SIZE = 256
_compiled: OrderedDict[str, types.CodeType] = OrderedDict()


def _compile_cached(code: str) -> types.CodeType:
    """``compile_candidate``, kept by source: compiling is pure, so programs rebuilt from the
    same code (in a worker, or in the smoke-test child) share one code object."""
    hit = _compiled.get(code)
    if hit is None:
        hit = compile_candidate(code)
        remember_compiled(code, hit)
    else:
        _compiled.move_to_end(code)
    return hit


def remember_compiled(code: str, code_object: types.CodeType) -> None:
    """Keeps a code object compiled elsewhere from ``code`` (the smoke-test child gets the
    parent's, so it need not compile the candidate again)."""
    _compiled[code] = code_object
    if len(_compiled) > COMPILED_CACHE_SIZE:
        _compiled.popitem(last=False)


class RewardProgram:
    """A compiled candidate reward function: ``reward, components = program(state, action)``.

    Calling it never changes the caller's tensors: the candidate gets detached copies, so its
    in-place ops and ``state[name] = ...`` assignments change only that call's copies. It
    always returns float32 tensors: ``reward`` of shape ``[B]`` and ``components``, a dict of
    ``[B]`` tensors (a ``[B, 1]`` output is squeezed; a component given as a Python number or a
    0-d tensor is broadcast to ``[B]``). Any failure, including a loop that runs more than
    :data:`~rf_gym.reward.budget.LOOP_BUDGET` iterations, a call past :attr:`call_limit_s`,
    an output with NaN or inf, or torch's grad mode left changed, raises
    :class:`RewardCodeError`.

    The candidate's module code runs when the program is built (``instantiate=True``) or
    at its first call: :func:`compile_reward` builds it un-instantiated, so that candidate
    code runs only in the smoke-test child and in the process that trains with it, never in
    the process that compiled it. Pickling keeps only the code; unpickling recompiles it
    (without a smoke test, and without running it).

    Attributes:
        code: The candidate source.
        task_name: Name of the task it was compiled for.
        variable_names: The task's state-variable names.
        action_dim: The task's action size.
        component_names: Component names seen in the smoke test (empty if none was run).
        source_lines: ``code`` split into lines (for error messages).
        call_limit_s: Wall-time limit of one call (None: none; a training sets its own).
        stop_at: ``time.monotonic()`` by which every call must have returned, whatever
            :attr:`call_limit_s` leaves (None: none): a training's own time limit, so that
            slow reward code cannot keep an in-process training past it.
    """

    def __init__(
        self,
        code: str,
        task_name: str,
        variable_names: tuple[str, ...],
        action_dim: int,
        component_names: tuple[str, ...] = (),
        instantiate: bool = True,
    ) -> None:
        self.code = code
        self.task_name = task_name
        self.variable_names = tuple(variable_names)
        self.action_dim = action_dim
        self.component_names = tuple(component_names)
        self.source_lines = code.splitlines()
        self.call_limit_s: float | None = None
        self.stop_at: float | None = None
        self._budget = LoopBudget()
        self._random = RandomSource()
        self._namespace: dict[str, Any] = {}
        self._fn: Callable[..., Any] | None = None
        if instantiate:
            self._instantiate()

    def reseed(self, seed: int) -> None:
        """Restarts the stream the program's random ops (``torch.rand``, ...) draw from.

        The trainer calls it with the training seed, so a training is reproducible whatever
        the reward draws, and the reward never touches torch's global generator."""
        self._random.seed(seed)

    def _instantiate(self) -> Callable[..., Any]:
        """Runs the module code (once) and returns ``compute_reward``."""
        if self._fn is None:
            namespace = make_globals(self._budget)
            code_object = _compile_cached(self.code)
            self._run(lambda: exec(code_object, namespace))
            self._namespace = namespace
            self._fn = check_signature(namespace.get(ENTRY_POINT), self.source_lines)
        return self._fn

    def __call__(
        self, state: Mapping[str, torch.Tensor], action: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Runs the candidate on a batch.

        Args:
            state: Each of the task's state variables, ``[B, *shape]``.
            action: ``[B, action_dim]``.

        Returns:
            ``(reward, components)``: float32 ``[B]`` and a dict of float32 ``[B]``.

        Raises:
            RewardCodeError: Whatever went wrong, with the candidate's line where known.
        """
        fn = self._instantiate()
        view = StateView({name: value.detach().clone() for name, value in state.items()})
        copy = action.detach().clone()
        reward, components = self._run(
            lambda: coerce_outputs(fn(view, copy), action.shape[0]))
        if self.component_names and components.keys() != set(self.component_names):
            raise RewardCodeError(
                "components",
                f"compute_reward returned the components {list(components)}, but its first "
                f"call returned {list(self.component_names)}; it must return the same names "
                "on every call")
        return reward, components

    def _run(self, thunk: Callable[[], Any]) -> Any:
        """Runs candidate code: its loops counted, its random ops on its own stream, under
        the call's deadline, and torch's global state checked after it."""
        budget = self._budget
        budget.reset()
        before = TorchState.now()
        seconds, late = self._deadline()
        try:
            with drawing_from(self._random), call_deadline(seconds, late):
                out = thunk()
            if budget.tripped is not None:  # it caught the budget's error, and went on
                raise LoopBudgetExceeded
        except (Exception, LoopBudgetExceeded) as exc:
            before.restore()
            raise self._translate(exc) from None
        changed = before.restore()
        if changed:
            raise changed_state_error(changed)
        return out

    def _deadline(self) -> tuple[float | None, Callable[[], None]]:
        """Seconds this call may take, and what trips its budget when they are up (in the
        watchdog's thread)."""
        seconds, left = self.call_limit_s, None
        if self.stop_at is not None:
            left = max(self.stop_at - time.monotonic(), 0.0)
        ends_training = left is not None and (seconds is None or left < seconds)
        seconds = left if ends_training else seconds

        def late() -> None:
            what = ("the end of its training's time limit" if ends_training
                    else f"its limit of {self.call_limit_s:g} s")
            self._budget.trip(RewardCodeError(
                "timeout", f"one call of compute_reward ran past {what}"))

        return seconds, late

    def close(self) -> None:
        """Drops the candidate's namespace (its functions and module-level objects) now,
        rather than whenever the garbage collector gets to it. A later call runs the module
        code again."""
        namespace, self._namespace, self._fn = self._namespace, {}, None
        namespace.clear()

    def _translate(self, exc: BaseException) -> RewardCodeError:
        if isinstance(exc, LoopBudgetExceeded):
            error = self._budget.error()
            error.__traceback__ = exc.__traceback__
            exc = error
        return from_exception(exc, self.source_lines)

    def fresh(self) -> RewardProgram:
        """A new instance of the same program: its own module state, loop budget and
        random stream, its module code not yet run (each seed of a k-seed training gets
        one, so a candidate's state never crosses seeds)."""
        fresh = RewardProgram(self.code, self.task_name, self.variable_names,
                              self.action_dim, self.component_names, instantiate=False)
        fresh.call_limit_s, fresh.stop_at = self.call_limit_s, self.stop_at
        return fresh

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (
            RewardProgram,
            (self.code, self.task_name, self.variable_names, self.action_dim,
             self.component_names, False),
        )

    def __repr__(self) -> str:
        return (
            f"RewardProgram(task={self.task_name!r}, lines={len(self.source_lines)}, "
            f"components={list(self.component_names)})"
        )


def compile_reward(
    code: str,
    task: Any,
    *,
    smoke_test: bool = True,
    components: Sequence[str] | None = None,
    batch: int = 8,
    timeout_s: float = 5.0,
    memory_mb: int = 1024,
) -> RewardProgram:
    """Compiles candidate reward code for a task, smoke-testing it first.

    Args:
        code: Python source defining ``compute_reward(state, action)``; it may import torch
            (also ``torch.nn.functional``), math and typing, and nothing else.
        task: The :class:`~envs.spec.TaskSpec` it is written for.
        smoke_test: Run it once on ``task.sample_state(batch)`` in a limited child process.
        components: The component names a smoke test of this code already found (a training
            worker's case: the search tested it). Given, no test runs here and the program
            is built with them; its module code runs at its first call.
        batch: Batch size of the smoke test.
        timeout_s: Wall-clock limit of the smoke test, seconds.
        memory_mb: Memory the smoke test may allocate, MiB.

    Returns:
        The compiled program; ``component_names`` is filled in by the smoke test. With a
        smoke test the candidate's code has run in the child only: here it runs at the
        program's first call. Without one it has run here already.

    Raises:
        RewardCodeError: If the code does not parse, uses anything the sandbox forbids, has no
            proper ``compute_reward``, or fails the smoke test.
    """
    return start_compile(code, task, smoke_test=smoke_test, components=components, batch=batch,
                         timeout_s=timeout_s, memory_mb=memory_mb).result()


def start_compile(
    code: str,
    task: Any,
    *,
    smoke_test: bool = True,
    components: Sequence[str] | None = None,
    batch: int = 8,
    timeout_s: float = 5.0,
    memory_mb: int = 1024,
) -> PendingCompile:
    """:func:`compile_reward` in two halves, so the caller can work during the smoke test.

    Compiles now (raising :class:`RewardCodeError` for code that does not compile) and
    starts the smoke test in the child; the returned :class:`PendingCompile`'s ``result()``
    waits for the test and returns the program or raises what :func:`compile_reward` would.
    One smoke test is in flight at a time: a later compile first reads this one's answer.
    """
    code_object = _compile_cached(code)  # compile errors need no child process
    pending = PendingCompile(code, task)
    if components:  # tested already: built with what the test found, run at its first call
        pending.components = tuple(components)
    elif not smoke_test:  # no child: the code runs here, at result()
        pending.instantiate = True
    else:
        pending.key = (hashlib.sha256(code.encode()).digest(), task.name,
                       _input_fingerprint(task), task.action_dim, batch, timeout_s, memory_mb)
        pending.components = _smoke_outcomes.get(pending.key)
        if pending.components is None:
            pending.test = _start_smoke(code, marshal.dumps(code_object), task, pending.build,
                                        batch, timeout_s, memory_mb)
    return pending


class PendingCompile:
    """A reward code compiled here, its smoke test perhaps under way in the child:
    :meth:`result` waits for the test and gives the program, or raises what it found (the
    same on every call). A finished test's outcome is kept, by code hash and task, so the
    same code compiles again without a test."""

    def __init__(self, code: str, task: Any) -> None:
        self.code, self.task = code, task
        self.components: tuple[str, ...] | RewardCodeError | None = None
        self.instantiate = False  # no smoke test: the code runs here, at result()
        self.test: Any = None  # the smoke test in flight: its result() gives the components
        self.key: tuple | None = None

    def build(self, components: tuple[str, ...] = (), instantiate: bool = False
              ) -> RewardProgram:
        task = self.task
        return RewardProgram(self.code, task.name, tuple(task.state_variables),
                             task.action_dim, components, instantiate)

    def result(self) -> RewardProgram:
        if self.instantiate:
            return self.build(instantiate=True)
        if self.components is None:
            try:
                self.components = tuple(self.test.result())
            except RewardCodeError as exc:
                if exc.kind in ("timeout", "memory"):  # may depend on the load: not kept
                    raise
                self.components = exc
            _smoke_outcomes[self.key] = self.components
            if len(_smoke_outcomes) > SMOKE_CACHE_SIZE:
                _smoke_outcomes.popitem(last=False)
        if isinstance(self.components, RewardCodeError):
            raise RewardCodeError(*self.components.to_tuple())
        return self.build(self.components)


def build_in_child(code: str, task_name: str, variables: tuple, action_dim: int,
                   compiled: bytes | None) -> RewardProgram:
    """The smoke-test child's program (with the parent's code object, when it sent one)."""
    if compiled is not None:
        remember_compiled(code, marshal.loads(compiled))
    return RewardProgram(code, task_name, variables, action_dim)


def _input_fingerprint(task: Any) -> tuple:
    """What a task's sample inputs depend on, besides its name: the declared shapes."""
    return tuple((name, tuple(getattr(var, "shape", ()) or ()))
                 for name, var in task.state_variables.items())


SMOKE_CACHE_SIZE = 4096
_smoke_outcomes: OrderedDict[tuple, tuple[str, ...] | RewardCodeError] = OrderedDict()
"""Smoke-test outcomes by code hash and task: the components, or the (deterministic) error;
a timeout or a memory failure is not kept, it may depend on the machine's load."""


def forget_smoke_outcomes() -> None:
    """Forgets every kept smoke-test outcome, so the next compile of any code runs its smoke
    test again (what a benchmark of fresh compiles needs)."""
    _smoke_outcomes.clear()


def _start_smoke(code: str, compiled: bytes, task: Any, build: Callable[[], Any],
                 batch: int, timeout_s: float, memory_mb: int) -> Any:
    """Starts a smoke test: a handle whose ``result()`` gives the components or raises."""
    if hasattr(os, "fork"):
        return shared_server(build_in_child, memory_mb).start(
            code, task, lambda: sample_inputs(task, batch), timeout_s, compiled,
            key=(batch, _input_fingerprint(task)))
    return _InProcessTest(lambda: run_smoke_test(build, code.splitlines(), task, batch=batch,
                                                 timeout_s=timeout_s, memory_mb=memory_mb))


@dataclasses.dataclass
class _InProcessTest:
    """Where there is no fork: the smoke test runs at ``result()``, in a child of its own."""

    run: Callable[[], tuple[str, ...]]

    def result(self) -> tuple[str, ...]:
        return self.run()

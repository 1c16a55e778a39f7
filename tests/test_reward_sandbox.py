"""Tests of the reward sandbox: hostile and broken code is refused, with the line, in time."""

from __future__ import annotations

import ast
import os
import resource
import time

import pytest
import torch
from reward_corpus import CORPUS
from sandbox_helpers import MEMORY_MB, TIMEOUT_S, body, compile_code

from rf_gym.reward import RewardCodeError, compiler, sandbox
from rf_gym.reward.guards import (
    guarded_getattr,
    guarded_import,
    guarded_write,
)
from rf_gym.reward.safe_torch import MODULES
from rf_gym.reward.smoke_server import shared_server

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
        compile_code(code)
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
        compile_code(code)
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
        (body("while True:", "    pass"), "timeout"),
        (body("m = torch.ones(1024, 1024)", "for _ in range(1000):", "    m = m @ m * 0.0",
              "return state['height'], {}"), "timeout"),  # long torch ops
        (body("x = [[0] * 10 ** 7 for _ in range(100)]", "return state['height'], {}"),
         "memory"),
    ]:
        with pytest.raises(RewardCodeError) as info:
            compile_code(code, timeout_s=0.5)
        assert info.value.kind == kind
    # the killed smoke-test children are reaped; only the reused one may be left running
    assert _children() - before <= {shared_server(sandbox.build_in_child, MEMORY_MB).pid}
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
        lambda: guarded_getattr("{}", "format_map"),
        lambda: guarded_getattr(str, "format_map"),
        lambda: guarded_import("os"),
        lambda: guarded_import("torch", level=1),
        lambda: guarded_write(torch_ns),
    ):
        with pytest.raises(RewardCodeError) as info:
            call()
        assert info.value.kind == "forbidden"


def _outcome(code: str):
    """The compiler's answer: the code object's bytes, or the refusal's fields."""
    import marshal

    try:
        return marshal.dumps(compiler.compile_candidate(code))
    except RewardCodeError as exc:
        return exc.to_tuple()


def test_skipping_the_prepare_pass_changes_no_answer(monkeypatch):
    """The compiler skips ``_Prepare`` when its one survey walk finds nothing for it; on every
    corpus program (refused and accepted, annotated or not) the answer is the one the full
    pass gives."""
    from reward_corpus_accepted import PROBES, PROGRAMS, probe_code

    codes = ([c[1] for c in CORPUS] + [p[2] for p in PROGRAMS]
             + [probe_code(p) for p in PROBES.values()])
    fast = [_outcome(code) for code in codes]
    skipped = sum(not compiler._survey(ast.parse(code))[1]
                  for code in codes if _parses(code))
    def always_prepare(tree, lines=None, survey=compiler._survey):
        bound, _, has_class = survey(tree, lines)
        return bound, True, has_class

    monkeypatch.setattr(compiler, "_survey", always_prepare)
    assert [_outcome(code) for code in codes] == fast
    assert 0 < skipped < len(codes)  # both paths are exercised


def _parses(code: str) -> bool:
    try:
        ast.parse(code)
        return True
    except (SyntaxError, ValueError):
        return False


@pytest.mark.parametrize("line", [
    "def f(x: int):\n    return x", "def f(x) -> int:\n    return x", "y: int = 1", "y: int",
    "try:\n    pass\nexcept:\n    pass", "from __future__ import annotations",
    "from math import *", "t = [1]\nt[0] += 1", "c = a @ b"])
def test_the_survey_sends_every_construct_prepare_handles_through_it(line):
    assert compiler._survey(ast.parse(line))[1]
    assert not compiler._survey(ast.parse("t = 1\nt += 1\nfrom math import exp"))[1]

"""Pinned numeric paths: the same training, bit for bit, on any x86-64 machine.

A PPO training turns a last-bit difference into another policy, and so into another tree.
The float kernels under it are chosen at run time by the CPU they find:

* ATen's vectorized CPU kernels (``ATEN_CPU_CAPABILITY``: AVX2 or AVX-512 paths),
* MKL's BLAS, which torch's matrix products call (``MKL_CBWR``, its conditional numerical
  reproducibility mode),
* OpenBLAS's kernels, which numpy's products call (the collection's sampler runs the policy
  in numpy; ``OPENBLAS_CORETYPE``),
* numpy's own SIMD loops (``tanh``, ``exp``...; ``NPY_DISABLE_CPU_FEATURES``),
* glibc's ``libm`` (``exp``, ``sin``... have FMA and AVX2 variants, which MuJoCo and the
  scalar kernels call; ``GLIBC_TUNABLES``).

Each of these changed a short cartpole training's floats on the machine where they were
measured. :data:`PINNED_ENV` sets every one to a path that any x86-64-v2 machine has, and
the string-hash seed for good measure. Every library reads its variable once, when it is
loaded (glibc's when the process starts), so the pinning applies to processes *started*
with it: :class:`~rf_gym.executors.process_executor.ProcessExecutor` with
``reproducible=True`` starts its workers that way (``spawn``), ``rf-gym ... --reproducible``
restarts itself that way, and ``rf-gym pinned -- python script.py`` starts any command that
way.
What it costs is measured by ``benchmarks/numerics.py``.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator, Mapping

PINNED_ENV: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_CBWR": "COMPATIBLE",
    "OPENBLAS_CORETYPE": "Nehalem",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3,X86_V4,AVX512_ICL,AVX512_SPR",
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-AVX512F",
    "ONEDNN_MAX_CPU_ISA": "SSE41",
    "PYTHONHASHSEED": "0",
}
"""The environment of a pinned process: each library's most portable path. (oneDNN is not
on a default training's path, where setting it changed nothing; it is pinned for the ops
that reach it.)"""

MARKER = "RF_GYM_NUMERICS"
"""Set to ``pinned`` in a process started with :data:`PINNED_ENV`."""

_lock = threading.Lock()


def pinned_environ(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with the pinned variables set."""
    return {**(os.environ if base is None else base), **PINNED_ENV, MARKER: "pinned"}


def is_pinned() -> bool:
    """Whether this process was started with the pinned environment (and still has it)."""
    return os.environ.get(MARKER) == "pinned" and all(
        os.environ.get(name) == value for name, value in PINNED_ENV.items())


def mode() -> str:
    """``"pinned"`` or ``"native"``: how this process's float kernels were chosen."""
    return "pinned" if is_pinned() else "native"


@contextlib.contextmanager
def pinned_for_children() -> Iterator[None]:
    """This process's environment pinned for the ``with`` block (for starting processes
    that inherit it), then put back as it was."""
    with _lock:
        saved = {name: os.environ.get(name) for name in (*PINNED_ENV, MARKER)}
        os.environ.update({**PINNED_ENV, MARKER: "pinned"})
        try:
            yield
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def check_pinned_process() -> None:
    """Raises ``RuntimeError`` unless torch in this process runs its default kernels (what a
    process started pinned must show)."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()
    if not is_pinned() or capability != "DEFAULT":
        raise RuntimeError(f"this process was meant to run pinned kernels, but its "
                           f"environment is {mode()} and torch runs {capability} kernels")


"""Shared test settings: headless MuJoCo, one torch thread, the training test double."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")
if "RF_GYM_CACHE_DIR" not in os.environ:  # one fresh training cache per test session
    import tempfile

    os.environ["RF_GYM_CACHE_DIR"] = tempfile.mkdtemp(prefix="rf_gym_test_cache_")
sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture
def fake_executor():
    """An in-process executor whose 'training' is the deterministic test double."""
    from doubles import fake_train

    from rf_gym import InlineExecutor

    return InlineExecutor(train_fn=fake_train)

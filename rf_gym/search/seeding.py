"""The seeds of a search, each derived from the run seed: one per node and purpose (design,
partner choice), and the training seeds every candidate shares."""

from __future__ import annotations

import numpy as np


def derive_seed(run_seed: int, node_id: int, stream: int) -> int:
    """A 32-bit seed for one node and one purpose, independent of evaluation order."""
    return int(np.random.SeedSequence([run_seed, node_id, stream]).generate_state(1)[0])


TRAINING_STREAM = 3
"""The stream of the training seeds (the others: 0 design, 1 partner choice, 4 align, 5 retry)."""
ALIGN_STREAM = 4
"""The stream of an LLM's thought-align sampling seed, per node (the training seed is
shared by every candidate, so it cannot tell two nodes' requests apart)."""


RETRY_STREAM = 5
"""The stream of a retried design's seed, per attempt: attempt ``a`` > 0 of a candidate
draws its own sample (a blind retry sends the same prompt again)."""


def training_seeds(run_seed: int, n: int) -> list[int]:
    """The first ``n`` training seeds of a run: every candidate trains on the same ones
    (common random numbers), so two candidates' scores differ by their rewards and not by
    their seeds' luck, and a race compares them seed by seed."""
    return [derive_seed(run_seed, j, TRAINING_STREAM) for j in range(n)]

"""The vectorized self-verify similarity equals the term-by-term one, bit for bit."""

from __future__ import annotations

import numpy as np

from rf_gym.designers.programmatic import self_verify


def random_signature(rng: np.random.Generator) -> list:
    out = []
    for _ in range(int(rng.integers(1, 10))):
        var = [None, "height", "speed", "angle"][int(rng.integers(4))]
        kind = ["near", "above", "penalty"][int(rng.integers(3))]
        out.append(((var, kind), ("shape", int(rng.integers(3))), var))
    return out


def test_vectorized_similarity_is_the_same_number():
    rng = np.random.default_rng(0)
    for _ in range(50):
        mine = random_signature(rng)
        others = [random_signature(rng) for _ in range(int(rng.integers(1, 40)))]
        fast = self_verify._similarities(self_verify._codes(mine),
                                         [self_verify._codes(o) for o in others])
        assert fast == [self_verify._similarity(mine, o) for o in others]

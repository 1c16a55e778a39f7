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
        codes = [self_verify._codes(o) for o in others]
        sizes = np.array([c.shape[1] for c in codes], np.int64)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        fast = self_verify._similarities_at(self_verify._codes(mine),
                                            np.concatenate(codes, axis=1), starts,
                                            sizes).tolist()
        assert fast == [self_verify._similarity(mine, o) for o in others]


def grown_tree(fake_executor, seed: int, size: int):
    """A real programmatic search tree (the test-double training scores it)."""
    import agents
    import rf_gym

    env = rf_gym.RewardDesignEnv(task="cartpole-swingup", budget=size,
                                 executor=fake_executor)
    agent = agents.make("random", seed=seed)
    obs, info = env.reset(seed=seed)
    while len(env.unwrapped.tree) <= size:
        obs, _, terminated, _, info = env.step(agent.act(obs, info))
        if terminated:
            break
    tree, task = env.unwrapped.tree, env.unwrapped.core.task
    env.close()
    return tree, task


def test_kept_evidence_rates_as_a_fresh_read(fake_executor):
    """Self-verify keeps each tree's evidence between calls; rating against prefixes in any
    order, and against two trees in turn, gives what reading the tree afresh gives."""
    from rf_gym.designers.programmatic.feedback_reading import node_terms

    one, task = grown_tree(fake_executor, 0, 40)
    two, _ = grown_tree(fake_executor, 1, 30)
    candidates = [t for n in two.candidates[:5] if (t := node_terms(n, task))]
    rng = np.random.default_rng(0)
    sizes = [len(one), *rng.integers(1, len(one), 8), 3, len(one), 1, *rng.integers(1, 40, 4)]
    trees = [one.prefix(int(n)) for n in sizes]
    trees[5:5] = [two, two.prefix(10)]  # another tree in between
    for tree in trees:
        for terms in candidates:
            kept = self_verify.self_verify_rating(terms, tree, task)
            assert kept == self_verify.self_verify_rating(terms, tree, task)
            saved = dict(self_verify._EVIDENCE)
            self_verify._EVIDENCE.clear()
            assert kept == self_verify.self_verify_rating(terms, tree, task)
            self_verify._EVIDENCE.update(saved)  # the kept evidence goes on growing
    assert any(self_verify.self_verify_rating(t, one, task) != 0 for t in candidates)

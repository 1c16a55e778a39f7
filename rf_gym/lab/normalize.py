"""Human-normalized scores (DESIGN §7): (F - F_sparse) / |F_human - F_sparse|.

F_human is the score of a policy trained on the task's native reward and F_sparse that of one
trained on its sparse reward, with the same frames and seeds as the candidates. Novel tasks
have no native reward, so their normalization falls back to sparse-only: F - F_sparse.
Reference scores are cached in a JSON file, keyed by task, frames and seeds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

import envs
from rf_gym.executors import Executor, TrainJob


def reference_scores(task: str, frames: int, seeds: list[int], executor: Executor,
                     cache: Path | None = None) -> dict[str, float | None]:
    """Mean ``{"human": F_human, "sparse": F_sparse}`` over ``seeds`` (human None if absent)."""
    key = f"{task}|{frames}|{','.join(map(str, seeds))}"
    stored = json.loads(cache.read_text()) if cache and cache.is_file() else {}
    if key in stored:
        return stored[key]
    spec = envs.make_task(task)
    sources = ["sparse"] + (["native"] if spec.has_native_reward else [])
    jobs = [TrainJob(task, None, frames, seed, reward_source=src)
            for src in sources for seed in seeds]
    results = executor.run(jobs)
    out: dict[str, float | None] = {"human": None}
    for i, src in enumerate(sources):
        scores = [r.score for r in results[i * len(seeds):(i + 1) * len(seeds)] if r.ok]
        out["human" if src == "native" else "sparse"] = float(np.mean(scores)) if scores \
            else None
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({**stored, key: out}, indent=2))
    return out


def human_normalized(score: float, ref: dict[str, float | None]) -> float:
    """(F - F_sparse) / |F_human - F_sparse|, or F - F_sparse without a native reward."""
    sparse, human = ref.get("sparse"), ref.get("human")
    if sparse is None or score is None or math.isnan(score):
        return math.nan
    if human is None:
        return score - sparse
    span = abs(human - sparse)
    return (score - sparse) / span if span > 0 else math.nan

"""The experiments RF-Agent's reviewers asked for, one command each (``rf-gym experiment``).

Each is a comparison (:func:`~rf_gym.lab.compare.compare`) of *arms* at equal budgets and
seeds, with any designer, and writes the comparison's tables, plots and ``results.json`` to
its folder, plus its own table (``<name>.{md,csv}``) and plot (``<name>.png``):

- ``feedback``: the feedback ablation (all of it; no trajectories; no statistics; no tips);
- ``operators``: the action-set ablation (MCTS with every operator; without crossover,
  without path reasoning, without different thought; init and mutation are what every
  expansion falls back on, so they stay);
- ``self-verify`` and ``thought-align``: each on and off;
- ``costs``: prompt and completion tokens and cost per searcher, priced from a table the
  user can edit (``--prices prices.json``: model -> [USD per 1M prompt tokens, per 1M
  completion tokens]);
- ``samples-to-threshold``: candidates each searcher needs before its best reaches a scaled
  score (``--threshold``);
- ``novel``: generalization to the novel tasks (ant-lie-down, ant-patrol-return,
  cartpole-park), scored against the sparse reward and a random policy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rf_gym.designers import DEFAULT_PRICES
from rf_gym.lab import stats
from rf_gym.lab.compare import Arm, CompareConfig, compare
from rf_gym.lab.references import RANDOM_NORMALIZED
from rf_gym.search.tree import SearchTree
from rf_gym.training import jsonio

NOVEL_TASKS = ("ant-lie-down", "ant-patrol-return", "cartpole-park")
ABLATED_OPERATORS = ("crossover", "path_reasoning", "different_thought")


def arms_for(name: str, cfg: CompareConfig, agent: str) -> list[Arm]:
    """The arms of experiment ``name``."""
    if name == "feedback":
        off = {"full": {}, "no-trajectories": {"trajectories": False},
               "no-statistics": {"statistics": False}, "no-tips": {"tips": False}}
        return [Arm(k, agent, overrides={"feedback": v}) for k, v in off.items()]
    if name == "operators":
        if agent != "mcts":
            raise ValueError("the operators ablation removes operators from MCTS's expansion: "
                             f"use --agent mcts (got {agent!r})")
        from rf_gym import OPERATOR_NAMES

        arms = [Arm("all", agent)]
        for op in ABLATED_OPERATORS:
            kept = tuple(o for o in OPERATOR_NAMES if o != op)
            arms.append(Arm(f"no-{op}", agent, agent_kwargs={"operators": kept}))
        return arms
    if name in ("self-verify", "thought-align"):
        field = name.replace("-", "_")
        return [Arm(f"{name}-on", agent), Arm(f"{name}-off", agent, overrides={field: False})]
    if name in EXPERIMENTS:
        return [Arm(a, a) for a in cfg.agents]
    raise ValueError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")


def run_experiment(name: str, cfg: CompareConfig, agent: str = "mcts", threshold: float = 0.5,
                   prices: Mapping[str, tuple[float, float]] | None = None,
                   progress: bool = True, **parts: Any) -> dict[str, Any]:
    """Runs experiment ``name`` and writes its folder; returns the comparison's result."""
    if name == "novel":
        cfg = dataclasses.replace(cfg, tasks=NOVEL_TASKS)
    result = compare(cfg, arms_for(name, cfg, agent), progress=progress, **parts)
    folder = cfg.folder()
    if name == "costs":
        rows = cost_rows(result["runs"], cfg.folder(), dict(prices or DEFAULT_PRICES))
        stats.write_table(rows, ["task", "arm", "prompt tokens", "completion tokens",
                                 "cost (USD)", "priced"], folder / name)
        _bar(rows, "cost (USD)", folder / f"{name}.png")
    elif name == "samples-to-threshold":
        rows = threshold_rows(result["runs"], threshold)
        stats.write_table(rows, ["task", "arm", "threshold", "reached", "median candidates",
                                 "candidates per run"], folder / name)
        _bar(rows, "median candidates", folder / f"{name}.png")
    else:
        rows = [{**r, "experiment": name} for r in result["per_task"]]
        stats.write_table(rows, ["experiment", "task", "arm", "re-evaluated score",
                                 "random-normalized", "failed candidates"], folder / name,
                          RANDOM_NORMALIZED)
        _bar([{"task": r["task"], "arm": r["arm"], "score": _mean(r["re-evaluated score"])}
              for r in rows], "score", folder / f"{name}.png")
    (folder / f"{name}.json").write_text(jsonio.dumps(
        {"experiment": name, "rows": rows, "aggregate": result.get("aggregate")},
        indent=2, default=str))
    return result


def cost_rows(runs: list[dict], folder: Path, prices: Mapping[str, tuple[float, float]]
              ) -> list[dict]:
    """Tokens and cost per task and arm, priced by ``prices`` (by each node's model)."""
    rows: dict[tuple[str, str], dict] = {}
    for run in runs:
        key = (run["task"], run["arm"])
        row = rows.setdefault(key, {"task": key[0], "arm": key[1], "prompt tokens": 0,
                                    "completion tokens": 0, "cost (USD)": 0.0,
                                    "priced": "yes"})
        tree = SearchTree.load(folder / run["task"] / f"{run['arm']}-s{run['seed']}")
        for node in tree.candidates:
            model = (node.designer_data.get("llm") or {}).get("model")
            row["prompt tokens"] += node.prompt_tokens
            row["completion tokens"] += node.completion_tokens
            if node.tokens and model not in prices:
                row["priced"] = f"no price for {model!r}"
            per_m = prices.get(model, (0.0, 0.0))
            row["cost (USD)"] += (node.prompt_tokens * per_m[0]
                                  + node.completion_tokens * per_m[1]) / 1e6
        tree.close()
    return [{**r, "cost (USD)": round(r["cost (USD)"], 4)} for r in rows.values()]


def candidates_to(curve: list[float], threshold: float) -> int | None:
    """Candidates trained before the best scaled score first reaches ``threshold``."""
    return next((i + 1 for i, v in enumerate(curve) if v >= threshold), None)


def threshold_rows(runs: list[dict], threshold: float) -> list[dict]:
    rows = []
    for key in dict.fromkeys((r["task"], r["arm"]) for r in runs):
        mine = [r for r in runs if (r["task"], r["arm"]) == key]
        counts = [candidates_to(r["best_scaled_score_curve"], threshold) for r in mine]
        hit = [c for c in counts if c is not None]
        rows.append({"task": key[0], "arm": key[1], "threshold": threshold,
                     "reached": f"{len(hit)}/{len(counts)}",
                     "median candidates": float(np.median(hit)) if hit else None,
                     "candidates per run": [c if c is not None else "-" for c in counts]})
    return rows


def _mean(cell: str) -> float | None:
    try:
        return float(str(cell).split(" ± ")[0])
    except ValueError:
        return None


def _bar(rows: list[dict], value: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r['arm']}\n{r['task']}" for r in rows]
    values = [r[value] if isinstance(r[value], (int, float)) else 0.0 for r in rows]
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(rows) + 1), 3.4))
    ax.bar(range(len(rows)), values)
    ax.set_xticks(range(len(rows)), labels, fontsize=7)
    ax.set_ylabel(value)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


EXPERIMENTS = ("feedback", "operators", "self-verify", "thought-align", "costs",
               "samples-to-threshold", "novel")

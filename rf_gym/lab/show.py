"""``rf-gym show``: a run folder's settings as a table, its tree, its best candidate and the
run's score (its best reward retrained on fresh seeds), as a terminal shows them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rf_gym.lab.folders import CONFIG_NAME, SUMMARY_NAME
from rf_gym.lab.report import profile_line
from rf_gym.lab.terminal import printable
from rf_gym.meta.config import ConfigError
from rf_gym.search.tree import SearchTree
from rf_gym.training import jsonio


def _value(value: Any) -> str:
    if isinstance(value, dict):
        return ", ".join(f"{k}: {v}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(map(str, value))
    return str(value)


def settings_table(settings: dict[str, Any]) -> list[str]:
    """The tree's settings, one per line, names aligned (the profile has its own line)."""
    rows = {k: _value(v) for k, v in settings.items() if k != "profile"}
    width = max((len(k) for k in rows), default=0)
    return [f"  {k:<{width}}  {v}" for k, v in rows.items()]


def run_score_line(summary: dict | None, folder: Path) -> str:
    """The run's score, or how to get it."""
    reeval = (summary or {}).get("reevaluation")
    if not reeval:
        return (f"run score: none yet (not re-evaluated; `rf-gym reeval --run {folder}` "
                "retrains the best on fresh seeds)")
    scores = ", ".join(f"{jsonio.number(s):.1f}" for s in reeval["scores"])
    how = "predicted by the surrogate for" if (summary or {}).get("simulated") else \
        "retrained on"
    return (f"run score: {jsonio.number(reeval['mean']):.2f} ± "
            f"{jsonio.number(reeval['std']):.2f}, node {reeval['node']} {how} fresh seeds "
            f"{reeval['seeds']} ({scores})")


def _json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except ValueError:
        return None


def show(folder: Path, code: bool = True) -> int:
    """Prints the run folder ``folder`` (see the module docstring)."""
    try:
        tree = SearchTree.load(folder)
    except FileNotFoundError as exc:
        raise ConfigError(f"{exc}") from None
    try:
        config, summary = _json(folder / CONFIG_NAME) or {}, _json(folder / SUMMARY_NAME)
        print(printable(f"run folder: {folder}\ntask: {tree.task}  agent: "
                        f"{config.get('agent', '?')}  nodes: {len(tree) - 1}/"
                        f"{tree.capacity - 1}\nsettings:"))
        for line in settings_table(tree.settings):
            print(printable(line))
        print(printable(profile_line(tree.settings)))
        print("tree (each node's scaled score: its score within the task's score range, "
              "from 0 to 1):")
        print(printable(tree.render()))
        best = tree.best()
        if best is not None:
            spread = (f" ± {best.score_se:.2f} (standard error) over seeds "
                      f"{', '.join(f'{s:.1f}' for s in best.seed_scores)}"
                      if len(best.seed_scores) > 1 else "")
            print(f"\nbest: node {best.id}, score {best.score:.2f}{spread} in the search "
                  f"(scaled {best.scaled_score:.3f})\nthought: {printable(best.thought)}")
            if code:
                print(printable(best.code))
        print(printable(run_score_line(summary, folder)))
    finally:
        tree.close()
    return 0

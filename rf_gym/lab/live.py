"""The terminal's live view of a search (rich): the overall bar and, under it, the candidates
being trained, with their operator, frames done and current score, so a long search never
looks frozen. Trainings report their progress through the executor's ``progress`` callback
(over the pipe, from worker processes)."""

from __future__ import annotations

from typing import Any

from rf_gym.executors.base import Executor
from rf_gym.lab.terminal import printable
from rf_gym.search.operators import operator
from rf_gym.search.tree import SearchTree


class LiveView:
    """Use as a context manager around the search loop; :meth:`planned` before each step,
    :meth:`update` after it.

    Args:
        title: The bar's label (searcher and task).
        budget: Candidates in all.
        frames: Frames each candidate trains for (whole batches: what it really trains).
        tree: The tree at the start (a resumed run has nodes already).
        executor: Whose progress callback the view takes over.
        enabled: False shows nothing (the callbacks cost nothing then).
    """

    def __init__(self, title: str, budget: int, frames: int, tree: SearchTree,
                 executor: Executor, enabled: bool = True) -> None:
        self.title, self.budget, self.frames = title, budget, frames
        self.enabled, self.executor = enabled, executor
        self.done = len(tree) - 1
        self.running: dict[int, dict[str, Any]] = {}

    def __enter__(self) -> LiveView:
        if not self.enabled:
            return self
        from rich.console import Group
        from rich.live import Live
        from rich.markup import escape
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                            TextColumn("{task.completed}/{task.total} candidates"),
                            TextColumn("best {task.fields[best]:.3f}"), TimeElapsedColumn())
        self.task = self.bar.add_task(escape(printable(self.title)), total=self.budget,
                                      completed=self.done, best=0.0)
        self.live = Live(Group(self.bar, self._table()), refresh_per_second=4)
        self.live.__enter__()
        self.executor.progress = self.on_progress
        return self

    def planned(self, first_id: int, actions: list[dict]) -> None:
        """The candidates about to be designed and trained: ids from ``first_id``."""
        for i, action in enumerate(actions):
            self.running[first_id + i] = {"operator": operator(action["operator"]).name,
                                          "frames": 0, "score": None}
        self._refresh()

    def on_progress(self, job_id: int, frames: int, score: float | None) -> None:
        row = self.running.setdefault(job_id, {"operator": "?", "frames": 0, "score": None})
        row["frames"] = frames
        if score is not None:
            row["score"] = score
        self._refresh()

    def update(self, tree: SearchTree) -> None:
        """After a step: the finished candidates leave the table."""
        self.running = {k: v for k, v in self.running.items() if k >= len(tree)}
        if self.enabled:
            self.bar.update(self.task, completed=len(tree) - 1, best=tree.best_scaled_score())
        self._refresh()

    def _table(self):
        """The candidates being trained; each cell plain text (rich ``Text``: no markup)."""
        from rich.table import Table
        from rich.text import Text

        table = Table(box=None, pad_edge=False, show_header=bool(self.running))
        for name in ("node", "operator", "frames", "score so far"):
            table.add_column(name, justify="right" if name != "operator" else "left")
        for node, row in sorted(self.running.items()):
            score = "-" if row["score"] is None else f"{row['score']:.1f}"
            cells = (f"#{node}", row["operator"], f"{row['frames']:,}/{self.frames:,}", score)
            table.add_row(*(Text(printable(cell)) for cell in cells))
        return table

    def _refresh(self) -> None:
        if self.enabled:
            from rich.console import Group

            self.live.update(Group(self.bar, self._table()))

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.executor.progress = None
            self.live.__exit__(*exc)
            if not self.live.console.is_terminal:
                print(flush=True)  # rich ends its last line without a newline off a terminal

"""The terminal's live view of a search (rich), so that long work never looks frozen.

The bar counts what is done as each training finishes (not when its step ends), with the
best score so far, the time spent and an estimate of the time left from the trainings done;
under it, a status line (what is starting, where the report is) and the trainings under way:
each one's label, frames done and the mean score of its training episodes so far. The same
view follows a re-evaluation, seed group by seed group. Trainings report their frames
through the executor's ``progress`` callback (over the pipe, from worker processes) and
their end through ``on_result`` (:class:`~rf_gym.lab.finished.FinishedTrainings`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rf_gym.executors.base import Executor, TrainJob
from rf_gym.lab.terminal import printable
from rf_gym.training import TrainingResult


def clock(seconds: float) -> str:
    """``h:mm:ss``."""
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class LiveView:
    """Use as a context manager around the work; :meth:`watch` an executor, :meth:`planned`
    before each step and :meth:`settle` after it.

    Args:
        title: The bar's label (searcher and task, or the node re-evaluated).
        total: Units of work in all (candidates, or seeds).
        frames: Frames each training trains for (whole batches: what it really trains).
        unit: What is counted (``candidates`` or ``seeds``).
        done: Units already done (a resumed run has nodes already).
        note: A line always shown under the bar (where the report is).
        columns: The headers of a training's two first cells (as :meth:`planned` gives them).
        score: Scores a finished training as the run scores it (its score definition,
            :func:`~rf_gym.search.scoring.rescore`); None shows the final evaluation's.
        enabled: False shows nothing (the callbacks cost nothing then).
    """

    def __init__(self, title: str, total: int, frames: int, *, unit: str = "candidates",
                 done: int = 0, note: str = "", columns: tuple[str, str] = ("node", "operator"),
                 score: Callable[[TrainingResult], TrainingResult] | None = None,
                 enabled: bool = True) -> None:
        self.title, self.total, self.frames, self.unit = title, total, frames, unit
        self.score = score
        self.enabled, self.note, self.status_text = enabled, note, ""
        self.columns = columns
        self.done, self.done_here = done, 0
        self.best: float | None = None
        self.scores: list[float] = []
        self.running: dict[int, dict[str, Any]] = {}
        self.executor: Executor | None = None
        self.start = time.perf_counter()

    def __enter__(self) -> LiveView:
        if not self.enabled:
            return self
        from rich.live import Live
        from rich.markup import escape
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                            TextColumn(f"{{task.completed}}/{{task.total}} {self.unit}"),
                            TextColumn(f"{self.measure} so far {{task.fields[best]}}"),
                            TimeElapsedColumn(), TextColumn("{task.fields[eta]}"))
        self.task = self.bar.add_task(escape(printable(self.title)), total=self.total,
                                      completed=self.done, best="-", eta="")
        self.live = Live(self._group(), refresh_per_second=4)
        self.live.__enter__()
        return self

    def watch(self, executor: Executor) -> None:
        """Takes over ``executor``'s progress (and, where it has one, result) callback."""
        self.executor = executor
        if self.enabled:
            executor.progress = self.on_progress
            if hasattr(executor, "on_result"):
                executor.on_result = self.finished

    def status(self, text: str) -> None:
        """A line under the bar saying what is happening (empty: none)."""
        self.status_text = text
        self._refresh()

    def planned(self, rows: dict[int, tuple[str, str]]) -> None:
        """The trainings about to start: job id -> its two first cells (``#4``, ``mutation``;
        a group of seeds and the seeds)."""
        self.status_text = ""
        self.running = {job: {"cells": cells, "frames": None, "score": None, "result": None}
                        for job, cells in rows.items()}
        self._refresh()

    def on_progress(self, job_id: int, frames: int, score: float | None) -> None:
        row = self.running.get(job_id)
        if row is None or row["result"] is not None:
            return
        row["frames"] = frames
        if score is not None:
            row["score"] = score
        self._refresh()

    def finished(self, job: TrainJob, result: TrainingResult) -> None:
        """A training's end: counted now, its score shown until its step ends."""
        row = self.running.get(job.job_id)
        if row is None or row["result"] is not None:
            return  # a race's extra seed of a finished node, or a retry of a counted one
        if self.score is not None:
            result = self.score(result)
        row["result"] = result
        units = len(job.training_seeds) if self.unit == "seeds" else 1
        self.done, self.done_here = self.done + units, self.done_here + units
        if result.ok:  # a group of seeds counts once per seed, so the mean is the seeds'
            self.scores += [result.score] * units
            self.best = max(self.scores) if self.measure == "best" else \
                sum(self.scores) / len(self.scores)
        self._bar()

    def settle(self, done: int, best: float | None) -> None:
        """After a step: the count and best that the tree holds; the table empties."""
        self.running = {}
        self.done = done
        if best is not None:
            self.best = best if self.best is None else max(self.best, best)
        self._bar()

    @property
    def measure(self) -> str:
        """What the bar shows of the finished scores: the best candidate's, or the seeds'
        mean."""
        return "mean" if self.unit == "seeds" else "best"

    def eta(self) -> str:
        """Time left at the pace of the work this process has finished (a resumed run's
        earlier work is not timed here)."""
        if not self.done_here or self.done >= self.total:
            return ""
        pace = (time.perf_counter() - self.start) / self.done_here
        return f"about {clock(pace * (self.total - self.done))} left"

    def _bar(self) -> None:
        if self.enabled:
            best = "-" if self.best is None else f"{self.best:.1f}"
            self.bar.update(self.task, completed=self.done, best=best, eta=self.eta())
        self._refresh()

    def _table(self):
        """The trainings under way; each cell plain text (rich ``Text``: no markup)."""
        from rich.table import Table
        from rich.text import Text

        table = Table(box=None, pad_edge=False, show_header=bool(self.running))
        for i, name in enumerate((*self.columns, "frames", "episode score so far")):
            table.add_column(name, justify="left" if i == 1 else "right")
        for _, row in sorted(self.running.items()):
            table.add_row(*(Text(printable(cell)) for cell in self._cells(row)))
        return table

    def _cells(self, row: dict[str, Any]) -> tuple[str, ...]:
        result = row["result"]
        if result is not None:
            state = f"done: {result.score:.1f}" if result.ok else f"failed ({result.failure})"
            return (*row["cells"], f"{self.frames:,}/{self.frames:,}", state)
        frames = "starting" if row["frames"] is None else f"{row['frames']:,}/{self.frames:,}"
        score = "no episode ended yet" if row["score"] is None else f"{row['score']:.1f}"
        return (*row["cells"], frames, score)

    def _group(self):
        from rich.console import Group
        from rich.text import Text

        lines = [Text(printable(t)) for t in (self.status_text, self.note) if t]
        return Group(self.bar, *lines, self._table())

    def _refresh(self) -> None:
        if self.enabled:
            self.live.update(self._group())

    def __exit__(self, *exc) -> None:
        if self.enabled:
            if self.executor is not None:
                self.executor.progress = None
                if hasattr(self.executor, "on_result"):
                    self.executor.on_result = None
            self.live.__exit__(*exc)
            if not self.live.console.is_terminal:
                print(flush=True)  # rich ends its last line without a newline off a terminal

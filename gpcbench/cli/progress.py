"""Progress on the terminal for every step of a command that takes over a second.

One look for all commands: a Rich progress bar on stderr, gone when the step ends (``transient``),
drawn only on a terminal (Rich shows nothing on a pipe or file) and not at all with ``--quiet``.
``gpcbench run`` counts samples and then figures, ``report`` counts figures, ``plan`` its stages.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["Bar", "bar"]


class Bar:
    """One progress bar: :meth:`samples` per simulated sample, :meth:`stage` per named step."""

    def __init__(self, progress: Any, label: str, total: int) -> None:
        self._progress, self._label = progress, label
        self._task = progress.add_task(label, total=total)

    def samples(self, total: int) -> Callable[[Any], None]:
        """Return the per-sample callback of a run of `total` samples (``StepRecord.k``)."""
        def step(rec: Any) -> None:
            if rec.k % 25 == 0 or rec.k == total - 1:
                self._progress.update(self._task, completed=rec.k + 1, total=total)

        return step

    def stage(self, what: str, done: int, total: int) -> None:
        """Show step `what` as the bar's text, `done` of `total` steps finished."""
        self._progress.update(self._task, description=f"{self._label}: {what}", completed=done, total=total)


@contextmanager
def bar(label: str, total: int, quiet: bool) -> Iterator[Bar | None]:
    """Show a progress bar on stderr while the block runs; yield it (None when `quiet` or not on a terminal)."""
    from rich.console import Console

    console = Console(stderr=True)
    if quiet or not console.is_terminal:  # a pipe or a log file gets no bar (nor its stray newline)
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = (TextColumn("[bold]{task.description}"), BarColumn(),
               TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        yield Bar(progress, label, total)

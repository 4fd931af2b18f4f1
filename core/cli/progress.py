"""A rich progress bar on stderr for long commands, silent when stderr is not a terminal."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(description: str) -> Iterator[Callable[..., None]]:
    """Yield ``update(done, total, stage=None)``; draws a bar on a terminal, else nothing.

    ``stage`` (e.g. "sweep n") replaces the bar's description when given.
    """
    if not sys.stderr.isatty():
        yield lambda done, total, stage=None: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=None)

        def update(done: int, total: int, stage: str | None = None) -> None:
            bar.update(task, completed=done, total=total,
                       description=stage if stage else description)

        yield update


def stage_progress(update: Callable[..., None]) -> Callable[[str, int, int], None]:
    """The library's ``progress(stage, done, total)`` drawn by a bar's ``update``."""
    return lambda stage, done, total: update(done, total, stage)

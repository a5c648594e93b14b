"""A progress bar for a study: done / failed / running, rate and ETA (rich, on a terminal).

Off a terminal (a log file, CI) it prints one line at every tenth of the study instead.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

REFRESH_PER_S = 2
"""Progress bar redraws per second."""


class StudyProgress:
    """Context manager; call :meth:`update` after every event."""

    def __init__(self, total: int, enabled: bool, echo: Callable[[str], None] = print) -> None:
        self.total = total
        self.echo = echo
        self.enabled = enabled
        self.progress: Any = None
        self.task: Any = None
        self.next_line = 0.1
        if enabled:
            from rich.console import Console

            console = Console(stderr=True)
            if console.is_terminal:
                from rich.progress import (
                    BarColumn,
                    MofNCompleteColumn,
                    Progress,
                    TextColumn,
                    TimeElapsedColumn,
                    TimeRemainingColumn,
                )

                self.progress = Progress(
                    TextColumn("[bold]study"),
                    BarColumn(),
                    MofNCompleteColumn(),
                    TextColumn("{task.description}"),
                    TimeElapsedColumn(),
                    TextColumn("ETA"),
                    TimeRemainingColumn(),
                    console=console,
                    # Redrawn twice a second, not rich's default 10: tasks take seconds,
                    # and at 10 Hz the bar cost 17 ms of CPU per second (4 at 2 Hz),
                    # taken from the workers when they have every core.
                    refresh_per_second=REFRESH_PER_S,
                )

    def __enter__(self) -> StudyProgress:
        if self.progress is not None:
            self.progress.start()
            self.task = self.progress.add_task("", total=self.total)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.progress is not None:
            self.progress.stop()

    def update(self, done: int, failed: int, running: int) -> None:
        """Show the counts; ``done + failed`` of ``total`` are finished."""
        text = f"done {done}  failed {failed}  running {running}"
        if self.progress is not None:
            self.progress.update(self.task, completed=done + failed, description=text)
        elif self.enabled and self.total and (done + failed) / self.total >= self.next_line - 1e-9:
            self.echo(f"{done + failed}/{self.total} finished: {text}")
            while (done + failed) / self.total >= self.next_line - 1e-9:
                self.next_line += 0.1

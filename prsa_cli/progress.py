"""The one progress bar of prsa: rich on a terminal, silent (or one announcing line) otherwise.

Training (steps, steps/s, last SR) and evaluation (episodes) both use it, so a log file
or a CI job never fills with bar redraws, and ``--json`` output stays clean.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console


class ProgressBar:
    """``total`` units of work, drawn on ``console`` when it is a terminal.

    ``status`` is free text shown after the time remaining (e.g. "1,234 steps/s").
    ``announce`` is printed once instead of the bar when the console is not a terminal.
    """

    def __init__(
        self,
        console: Console | None,
        description: str,
        total: int,
        *,
        unit: str,
        start: int = 0,
        transient: bool = False,
        announce: str | None = None,
    ) -> None:
        self._bar: Any = None
        self._task: Any = None
        if console is not None and console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(unit),
                TimeRemainingColumn(),
                TextColumn("{task.fields[status]}"),
                console=console,
                transient=transient,
            )
            self._bar.start()
            self._task = self._bar.add_task(description, total=total, completed=start, status="")
        elif console is not None and announce is not None:
            console.print(announce, highlight=False)

    def update(self, completed: int, status: str | None = None) -> None:
        if self._bar is not None:
            fields = {} if status is None else {"status": status}
            self._bar.update(self._task, completed=completed, **fields)

    def advance(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.advance(self._task, n)

    def stop(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

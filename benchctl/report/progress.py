"""Progress of ``benchctl report`` on stderr: a rich bar on a terminal, else one line per 10 %.

Used as the ``progress(done, total)`` callback of
:func:`benchctl.report.compute.batch.analyse_files`.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TextIO


class LineProgress:
    """``report: analysed 3/10 runs (30 %)`` each time another 10 % is reached."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.shown = -1

    def __call__(self, done: int, total: int) -> None:
        if total <= 0:
            return
        step = done * 10 // total
        if step > self.shown:
            self.shown = step
            print(f"report: analysed {done}/{total} runs ({done * 100 // total} %)",
                  file=self.stream, flush=True)


@contextlib.contextmanager
def report_progress(stream: TextIO | None = None,
                    tty: bool | None = None) -> Iterator[Callable[[int, int], None]]:
    """A progress callback for the duration of the block (bar removed at the end on a TTY)."""
    out = sys.stderr if stream is None else stream
    is_tty = out.isatty() if tty is None else tty
    if not is_tty:
        yield LineProgress(out)
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    bar = Progress("analysing runs", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   console=Console(file=out, force_terminal=True), transient=True)
    task = bar.add_task("report", total=None)

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    with bar:
        yield update

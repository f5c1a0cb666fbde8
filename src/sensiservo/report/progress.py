"""The progress bar of long commands (``run``, ``campaign``, ``suite``; ``track`` can use the same).

One rule for all: a rich bar on stderr, drawn only when stderr is a terminal, and nothing at
all with ``--quiet`` or ``--json`` (stdout then holds only the JSON, and a log file of stderr
holds no bar frames). A command opens it as a context manager and advances its tasks::

    with progress_bar(quiet=quiet or as_json, unit="trials", eta=True) as bar:
        task = bar.add_task("campaign", total=n)
        ...
        bar.advance(task)

A disabled bar accepts the same calls and draws nothing, so the command has no second path.
"""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

__all__ = ["progress_bar"]


def progress_bar(quiet: bool = False, unit: str = "", eta: bool = False, console: Console | None = None) -> Progress:
    """A transient rich :class:`~rich.progress.Progress` on stderr (``console``: another one),
    disabled when ``quiet`` or when the console is not a terminal. Columns: description, bar,
    done/total (and ``unit``), elapsed time (and ``eta``: the estimated time left)."""
    console = console or Console(stderr=True)
    cols = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn()]
    if unit:
        cols.append(TextColumn(unit))
    cols.append(TimeElapsedColumn())
    if eta:
        cols += [TextColumn("ETA"), TimeRemainingColumn()]
    return Progress(*cols, console=console, disable=quiet or not console.is_terminal, transient=True)

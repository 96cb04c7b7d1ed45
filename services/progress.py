"""Progress on a terminal for the long CLI commands: a bar (``simulate``) or a spinner (``synth``) on stderr,
only when stderr is a terminal, so ``--json`` output and logs piped to a file stay as they are."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

ProgressCallback = Callable[[float], None]


def _terminal():
    """A rich console on stderr if stderr is a terminal, else None."""
    if not sys.stderr.isatty():
        return None
    from rich.console import Console  # rich costs 50 ms of import: only where it draws

    return Console(stderr=True)


@contextmanager
def progress_bar(description: str) -> Iterator[ProgressCallback | None]:
    """``with progress_bar("simulating") as progress:`` gives ``progress(fraction)``, or None off a terminal."""
    console = _terminal()
    if console is None:
        yield None
        return
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task(description, total=1.0)
        yield lambda fraction: bar.update(task, completed=min(1.0, max(0.0, fraction)))


@contextmanager
def spinner(description: str) -> Iterator[None]:
    """A spinner with ``description`` while the block runs, on a terminal only."""
    console = _terminal()
    if console is None:
        yield
        return
    with console.status(description):
        yield

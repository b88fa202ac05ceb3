"""What the commands print besides plain lines: progress bars and spinners on stderr (only
on a terminal), and two-column tables on stdout (rich)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


def _stdout_console():
    from rich.console import Console

    return Console()


@contextmanager
def step_progress(total: int) -> Iterator[Callable[[int, int], None]]:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = _stderr_console()
    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as bar:
        task = bar.add_task("compiling the controller", total=total)

        def update(done: int, total: int, description: str = "simulating") -> None:
            bar.update(task, completed=done, total=total, description=description)

        yield update


@contextmanager
def spinner(message: str) -> Iterator[None]:
    console = _stderr_console()
    if not console.is_terminal:
        yield
        return
    with console.status(message):
        yield


def print_table(title: str, rows: list[tuple[str, str]]) -> None:
    """Label and value columns; values right-aligned while they are short (figures),
    left-aligned when one is a sentence that will wrap."""
    from rich.table import Table
    from rich.text import Text

    table = Table(show_header=False)
    table.add_column(style="bold")
    table.add_column(justify="right" if all(len(v) <= 30 for _, v in rows) else "left")
    for label, value in rows:
        table.add_row(Text(label), Text(value))  # plain text: "[ms]" is not markup
    console = _stdout_console()
    console.print(title, markup=False, highlight=False)
    console.print(table)

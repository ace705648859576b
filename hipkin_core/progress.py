"""Progress that reads well in a terminal and in a log file.

In a terminal a step shows a live spinner (rich's status); when the output is a file or a pipe — CI,
``nohup``, a cluster job — the same step prints one plain line when it starts, so a log says what
the program was doing when it was slow or stopped.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console


@contextmanager
def step(console: Console, message: str) -> Iterator[None]:
    """Show ``message`` while the block runs: a spinner in a terminal, a ``… message`` line otherwise."""
    if console.is_terminal:
        with console.status(message):
            yield
        return
    console.print(f"… {message}", highlight=False)
    yield


def table_console(console: Console) -> Console:
    """Where to print a table: ``console`` itself in a terminal (its own width); in a log or a pipe, which
    has no width to fit, a console wide enough that whole column names stay on one line (rich would
    otherwise wrap or cut them at its default of 80 columns)."""
    if console.is_terminal:
        return console
    return Console(width=max(console.width, 240), file=console.file)


def print_error(console: Console, message: object) -> None:
    """``error: message`` on one line (never wrapped), the message printed as it is: square brackets in
    it (``pip install 'hipkin[vision]'``, ``stages[0].name``) are text, not rich markup."""
    from rich.markup import escape

    console.print(f"[bold red]error:[/] {escape(str(message))}", highlight=False, soft_wrap=True)


__all__ = ["print_error", "step", "table_console"]

"""Progress of the stages of a run: a rich spinner on a terminal, plain lines otherwise (CI logs
stay readable), nothing with --quiet. The pipeline only sees a `stage(name)` context manager."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager

from rich.console import Console
from rich.markup import escape

Stage = Callable[[str], AbstractContextManager[None]]

LONG_LOG_BYTES = 16 << 20  # logs this large take long enough to want progress


@contextlib.contextmanager
def silent(_name: str) -> Iterator[None]:
    yield


def make_stage(console: Console, quiet: bool) -> Stage:
    """A `stage(name)` for this console: spinner (TTY), plain timed lines (not a TTY), or none."""
    if quiet:
        return silent

    @contextlib.contextmanager
    def stage(name: str) -> Iterator[None]:
        start = time.perf_counter()
        if console.is_terminal:
            with console.status(escape(name) + " …"):
                yield
            console.print(f"[green]✓[/green] {escape(name)} ({time.perf_counter() - start:.2f} s)")
        else:
            yield
            console.print(f"{name}: {time.perf_counter() - start:.2f} s", highlight=False,
                          markup=False)  # fmt: skip

    return stage

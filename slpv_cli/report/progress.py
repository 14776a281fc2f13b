"""Progress of the stages of a run: a rich spinner on a terminal, plain lines otherwise (CI logs
stay readable), nothing with --quiet. The pipeline only sees a `stage(name)` context manager.
Several logs: a bar counting the finished ones (`log_counter`)."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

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


@contextlib.contextmanager
def log_counter(
    total: int, show: bool, on_done: Callable[[dict[str, Any]], None] | None = None
) -> Iterator[Callable[[dict[str, Any]], None]]:
    """Count finished logs: a rich bar on a terminal, one plain line per log otherwise, nothing
    unless `show`. Yields `done(entry)` (an index entry: log, ok, error, seconds)."""
    console = Console(stderr=True)
    count = 0

    def line(entry: dict[str, Any]) -> str:
        state = "ok" if entry["ok"] else f"failed: {entry['error']}"
        return f"[{count}/{total}] {entry['log']}: {state} ({entry.get('seconds', 0.0):.1f} s)"

    if show and console.is_terminal:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        with Progress(
            "[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), console=console, transient=True,
        ) as bar:  # fmt: skip
            task = bar.add_task("logs", total=total)

            def done(entry: dict[str, Any]) -> None:
                nonlocal count
                count += 1
                if not entry["ok"]:
                    bar.console.print(escape(line(entry)), style="red", highlight=False)
                bar.advance(task)
                if on_done is not None:
                    on_done(entry)

            yield done
        return

    def plain(entry: dict[str, Any]) -> None:
        nonlocal count
        count += 1
        if show:
            console.print(line(entry), highlight=False, markup=False, soft_wrap=True)
        if on_done is not None:
            on_done(entry)

    yield plain

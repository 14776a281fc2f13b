"""Progress of the stages of a run: a rich spinner on a terminal, plain lines otherwise (CI logs
stay readable), nothing with --quiet. The pipeline only sees a `stage(name)` context manager;
a stage that runs block by block calls the `tick(done, total)` it yields after each block (the
spinner shows done/total; plain output a line at most every PLAIN_EVERY seconds). A stage
manager that yields None (an API caller's own) gets no ticks. Several logs: a bar counting the
finished ones (`log_counter`)."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

from rich.console import Console
from rich.markup import escape

from slpv_cli.types import Tick

Stage = Callable[[str], AbstractContextManager[Tick | None]]

LONG_LOG_BYTES = 16 << 20  # logs this large take long enough to want progress
PLAIN_EVERY = 5.0  # s between a stage's block lines when not on a terminal


def no_tick(_done: int, _total: int) -> None:
    """A stage's progress, shown nowhere."""


@contextlib.contextmanager
def silent(_name: str) -> Iterator[Tick]:
    yield no_tick


def make_stage(console: Console, quiet: bool, every: float = PLAIN_EVERY) -> Stage:
    """A `stage(name)` for this console: spinner (TTY), plain timed lines (not a TTY), or none.
    Blocks: the spinner reads `name … done/total`; plain output adds `name: done/total (s)`
    lines, `every` seconds apart at the most (a long log's blocks without flooding CI logs)."""
    if quiet:
        return silent

    @contextlib.contextmanager
    def stage(name: str) -> Iterator[Tick]:
        start = time.perf_counter()
        if console.is_terminal:
            with console.status(escape(name) + " …") as status:

                def spin(done: int, total: int) -> None:
                    status.update(f"{escape(name)} … {done}/{total}")

                yield spin
            console.print(f"[green]✓[/green] {escape(name)} ({time.perf_counter() - start:.2f} s)")
        else:
            last = start

            def line(done: int, total: int) -> None:
                nonlocal last
                now = time.perf_counter()
                if done < total and now - last >= every:
                    last = now
                    console.print(f"{name}: {done}/{total} ({now - start:.1f} s)",
                                  highlight=False, markup=False)  # fmt: skip

            yield line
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

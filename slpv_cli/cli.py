"""The `slpv` command line: a thin typer layer over the pipeline; user errors → one line, exit 2."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from slpv_cli.errors import SlpvError

app = typer.Typer(
    name="slpv",
    help="Mode, parameter and state estimation for switched LPV systems from logged u and y.",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    add_completion=False,
)
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable[..., Any])


BUG_EXIT = 3  # an unexpected exception: a bug (user errors exit 2)


def _error_line(text: str) -> None:
    text = " ".join(part.strip() for part in text.splitlines() if part.strip())  # one line
    line = f"[bold red]error:[/bold red] {escape(text)}"
    err_console.print(line, highlight=False, soft_wrap=True)


def package_version() -> str:
    """The installed distribution's version (its metadata), else the source tree's."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("slpv")
    except PackageNotFoundError:  # pragma: no cover - running from a bare source tree
        from slpv_cli import __version__

        return __version__


def _show_version(value: bool) -> None:
    if value:
        sys.stdout.write(f"slpv {package_version()}\n")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_show_version,
            is_eager=True,
            help="print the version and exit",
        ),
    ] = False,
) -> None:
    """Mode, parameter and state estimation for switched LPV systems from logged u and y."""


def user_errors(fn: F) -> F:
    """An SlpvError → one clear line on stderr, exit code 2; running out of memory likewise; any
    other exception is a bug → one line naming a file with the full traceback, exit code 3."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except SlpvError as err:
            _error_line(str(err))
            raise typer.Exit(code=2) from None
        except MemoryError:
            _error_line(
                "out of memory: the log (or the config's sample_time, window or duration) needs "
                "more memory than this machine has free"
            )
            raise typer.Exit(code=2) from None
        except Exception as err:
            from slpv_cli.bug_report import write_traceback

            _error_line(
                f"this is a bug in slpv ({type(err).__name__}: {_first_line(err)}); please "
                f"report it with the full traceback in {write_traceback(err)}"
            )
            raise typer.Exit(code=BUG_EXIT) from None

    return wrapper  # type: ignore[return-value]


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0][:200] if text else "no message"


def nonempty_path(value: str) -> Path:
    """An output path given on the command line: an empty one is refused (Path("") is ".")."""
    if not value.strip():
        raise typer.BadParameter("is empty; give an output path")
    return Path(value)


@app.command()
@user_errors
def inspect(
    log: Annotated[Path, typer.Argument(help="a CSV, MCAP, ROS 1 .bag or ROS 2 bag folder")],
    as_json: Annotated[bool, typer.Option("--json", help="print the same as JSON")] = False,
    paths: Annotated[
        bool, typer.Option("--paths", help="print only the numeric signal paths, one per line")
    ] = False,
) -> None:
    """Show what is in a log: topics or columns, counts, rates, jitter, numeric field paths."""
    from slpv_cli import api
    from slpv_cli.report.inspect_view import print_info, signal_paths

    info = api.inspect(log)
    if as_json:
        sys.stdout.write(json.dumps(info, indent=2) + "\n")
    elif paths:
        sys.stdout.write("".join(p + "\n" for p in signal_paths(info)))
    else:
        print_info(Console(), info)


@app.command()
@user_errors
def init(
    log: Annotated[Path, typer.Argument(help="a CSV, MCAP, ROS 1 .bag or ROS 2 bag folder")],
    out: Annotated[
        Path,
        typer.Option("--out", "-o", help="the config to write (TOML)", parser=nonempty_path),
    ],
    u: Annotated[str | None, typer.Option("--u", help="input signal (default: guessed)")] = None,
    y: Annotated[str | None, typer.Option("--y", help="output signal (default: guessed)")] = None,
    n: Annotated[int, typer.Option("--n", help="model order n (y^(n))", min=1, max=8)] = 1,
    m: Annotated[int, typer.Option("--m", help="input derivative order m < n", min=0, max=7)] = 0,
    modes: Annotated[
        int, typer.Option("--modes", help="number of placeholder [[modes]] boxes", min=2)
    ] = 2,
    force: Annotated[bool, typer.Option("--force", help="overwrite an existing file")] = False,
) -> None:
    """Draft a commented config from a log: signals, sample time, max_gap, cut-off, window."""
    from slpv_cli.init_run import InitOptions, run_init

    d, _ = run_init(log, out, InitOptions(u, y, n, m, modes, force))
    values = {ln.key: ln.value for ln in d.signals + d.filter + d.identification}
    Console().print(
        escape(
            f"wrote {out}: u = {values['u']}, y = {values['y']}, sample_time = "
            f"{values['sample_time']} s, cutoff = {values['cutoff']} rad/s, window = "
            f"{values['window']} s"
        ),
        highlight=False,
        soft_wrap=True,
    )
    for w in d.warnings:
        err_console.print(f"[yellow]warning:[/yellow] {escape(w)}", highlight=False, soft_wrap=True)
    Console().print(
        escape(
            f"next: replace the placeholder [[modes]] boxes in {out}, then "
            f"slpv analyze {log} --config {out} --out <folder>"
        ),
        highlight=False,
        soft_wrap=True,
    )


@app.command()
@user_errors
def analyze(
    logs: Annotated[
        list[Path],
        typer.Argument(help="log(s): CSV, MCAP, ROS 1 .bag or ROS 2 bag folder; globs allowed"),
    ],
    config: Annotated[Path, typer.Option("--config", "-c", help="experiment config (TOML)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder", parser=nonempty_path)],
    force: Annotated[bool, typer.Option("--force", help="overwrite an existing result")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    gains: Annotated[
        Path | None,
        typer.Option("--gains", "-g", help="GAINS.json from `slpv synth`: also estimate x̂"),
    ] = None,
    no_report: Annotated[
        bool, typer.Option("--no-report", help="do not write DIR/report.html")
    ] = False,
    annotate: Annotated[
        bool | None,
        typer.Option(
            "--annotate/--no-annotate",
            help="write DIR/annotated.mcap (default: for MCAP and bag inputs)",
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="print nothing but errors")] = False,
    progress: Annotated[
        bool | None,
        typer.Option(
            "--progress/--no-progress",
            help="show the stages as they run (default: for logs of 16 MB or more); several "
            "logs: count them (default: on)",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            "-w",
            min=1,
            help="several logs: start a local Dask cluster of N processes (extra slpv\\[dask])",
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="several logs: run on an existing Dask cluster (tcp://HOST:PORT); its workers "
            "must see the logs and the output folder at the same paths",
        ),
    ] = None,
    offline: Annotated[
        bool,
        typer.Option(
            "--offline/--no-offline",
            help="also the whole-log estimate: past and future, located switches, θ per segment",
        ),
    ] = True,
) -> None:
    """Estimate the mode σ̂, the parameters θ̂ and their bound δ (and x̂ with --gains)."""
    from slpv_cli.log_args import expand_logs, log_bytes

    paths = expand_logs(logs)
    if len(paths) > 1 or workers is not None or scheduler is not None:
        from slpv_cli import api

        doc = api.analyze_many(
            paths, config, out, gains=gains, report=not no_report, annotate=annotate,
            overwrite=force, scheduler=scheduler, workers=workers,
            progress=not quiet and progress is not False, offline=offline,
        )  # fmt: skip
        written = [str(out / "index.json"), str(out / "index.html")]
        if as_json:
            sys.stdout.write(json.dumps(doc, indent=2) + "\n")
        elif not quiet:
            from slpv_cli.report.terminal import print_index

            print_index(Console(), doc, written)
        if doc["failed"]:
            err_console.print(
                f"[bold red]error:[/bold red] {doc['failed']} of {len(paths)} logs failed "
                f"(see {escape(written[0])})",
                highlight=False,
            )
            raise typer.Exit(code=2)
        return
    from slpv_cli.analyze_run import AnalyzeOptions, run_analyze
    from slpv_cli.report.progress import LONG_LOG_BYTES, make_stage

    show = progress if progress is not None else log_bytes(paths) >= LONG_LOG_BYTES
    stage = make_stage(Console(stderr=True), quiet or not show)
    opts = AnalyzeOptions(force, gains, not no_report, annotate, stage, offline)
    summary, written = run_analyze(paths[0], config, out, opts)
    if as_json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    elif not quiet:
        from slpv_cli.report.terminal import print_summary

        print_summary(Console(), summary, written)


@app.command()
@user_errors
def simulate(
    config: Annotated[Path, typer.Argument(help="config with a [simulation] table (TOML)")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="the log: .csv, .mcap, .bag or a folder (ROS 2 bag)",
            parser=nonempty_path,
        ),
    ],
    force: Annotated[bool, typer.Option("--force", help="overwrite an existing log")] = False,
    with_theta: Annotated[
        bool, typer.Option("--with-theta", help="also write the true θ (theta_a0 …)")
    ] = False,
    precision: Annotated[int, typer.Option("--precision", help="CSV: decimals written")] = 6,
    fmt: Annotated[
        str | None,
        typer.Option("--format", help="csv | mcap | ros1bag | ros2bag (default: from --out)"),
    ] = None,
    storage: Annotated[
        str, typer.Option("--storage", help="ROS 2 bag storage: mcap | sqlite3")
    ] = "mcap",
) -> None:
    """Simulate a switched-LPV experiment and write its log with the truth (CSV, MCAP, bags)."""
    from slpv_cli.simulate_run import run_simulate

    if storage not in ("mcap", "sqlite3"):
        from slpv_cli.errors import ConfigError

        raise ConfigError(f"--storage: '{storage}' is not one of 'mcap', 'sqlite3'")
    info = run_simulate(config, out, force, with_theta, precision, fmt, storage)
    Console().print(
        f"wrote {out} ({info['format']}): {info['samples']} samples, {info['duration']:g} s, "
        f"{info['switches']} switches",
        highlight=False,
    )


@app.command()
@user_errors
def synth(
    config: Annotated[Path, typer.Option("--config", "-c", help="experiment config (TOML)")],
    out: Annotated[
        Path,
        typer.Option("--out", "-o", help="the gains file to write (.json)", parser=nonempty_path),
    ],
    design: Annotated[
        str | None,
        typer.Option(
            "--design",
            help="paper: LMI (24) at observer.delta_A; decay: common-P decay-rate design "
            "(exists when the paper's does not). Default: observer.design, else paper",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite an existing file")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the gains as JSON")] = False,
) -> None:
    """Synthesize the observer gain L(σ) of every mode, verified independently of the solver."""
    from slpv_cli import api
    from slpv_cli.errors import ConfigError

    if design is not None and design not in ("paper", "decay"):
        raise ConfigError(f"--design: '{design}' is not one of 'paper', 'decay'")
    doc = api.synth(config, design=design, out=out, overwrite=force)
    if as_json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
        return
    from slpv_cli.report.terminal import print_gains

    print_gains(Console(), doc, str(out))


def main() -> None:
    app()


if __name__ == "__main__":
    main()

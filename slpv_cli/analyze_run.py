"""`slpv analyze` end to end: read the log, run the pipeline, build the summary (→ `Result`);
the CLI's single-log run (outputs checked before the work starts; its log arguments: `log_args`).

One log → DIR/{timeseries.parquet, segments.csv, report.html, annotated.mcap, summary.json}
(see `result`). Several logs → one such folder per log under DIR, and DIR/index.json +
DIR/index.html comparing them (see `batch`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from slpv_cli.config import Config
from slpv_cli.errors import ConfigError
from slpv_cli.io.read_log import detect_format, read_log
from slpv_cli.io.result_folder import check_result_folder
from slpv_cli.pipeline import analyze
from slpv_cli.report.progress import Stage, silent
from slpv_cli.report.summary import build_summary
from slpv_cli.result import Result, output_names
from slpv_cli.signal.grid import to_grid
from slpv_cli.spill import Spill, release_all


@dataclass(frozen=True)
class AnalyzeOptions:
    force: bool = False
    gains: Path | None = None
    report: bool = True
    annotate: bool | None = None  # None: for MCAP and bag inputs only
    stage: Stage = field(default=silent)
    offline: bool = True  # the whole-log estimate beside the causal reading


def analyze_loaded(
    log: Path,
    cfg: Config,
    gains: npt.NDArray[np.float64] | None,
    report: bool = True,
    annotate: bool | None = None,
    stage: Stage | None = None,
    inputs: list[Path] | None = None,
    label: str | None = None,
    offline: bool = True,
) -> Result:
    """Read `log`, analyze it with a loaded config (and gains), summarize. `label`: the name of
    the log in the summary and in messages (default: `log` as given); `offline`: also the
    whole-log estimate."""
    stage = stage or silent
    name = label if label is not None else str(log)
    fmt = detect_format(log)
    if cfg.signals.time_unit is not None and fmt != "csv":
        raise ConfigError(
            f"{cfg.path}: signals.time_unit = '{cfg.signals.time_unit}' applies to CSV and text "
            f"logs; {log} is a message log, whose stamps carry their unit: remove it"
        )
    names = output_names(fmt, report, annotate)
    with stage(f"reading {log.name}"):
        # the true states are only read when the observer runs (they cost memory on long logs)
        raw = read_log(log, cfg.signals, with_states=gains is not None)
        raw = dataclasses.replace(raw, source=name)
        policy = cfg.signals.u_interpolation or ("linear" if raw.fmt == "csv" else "hold")
        release_all()  # a chunked CSV read's spilled columns (io/csv_chunks.py)
        sig = to_grid(raw, cfg.signals.sample_time, cfg.signals.max_gap, policy, cfg.r)
        del raw  # the read columns the grid did not take over (its own t, at least) go now
        spill = Spill()
        sig = dataclasses.replace(
            sig, t=spill.copy(sig.t), u=spill.copy(sig.u), y=spill.copy(sig.y)
        )  # a long log's grid in the spill file, its pages released after each block
        release_all()
    # One BLAS thread: the offline estimate's products and solves have a few columns, where a
    # second OpenBLAS thread only spins (≈ 35 % more CPU, and slower); and the same count in
    # every process (a Dask worker's too) keeps theta_stderr identical to the last digit.
    with threadpool_limits(limits=1, user_api="blas"):
        result = analyze(cfg, sig, gains, stage, offline=offline, spill=spill)
    summary = build_summary(result, name)
    summary["outputs"] = names
    return Result(result, summary, tuple(inputs if inputs is not None else [log]))


def run_analyze(
    log: Path, config: Path, out: Path, opts: AnalyzeOptions | None = None
) -> tuple[dict[str, Any], list[str]]:
    """The CLI's single log: refuse existing outputs before the work, then analyze and write."""
    from slpv_cli import api

    opts = opts or AnalyzeOptions()
    cfg = api.load_config(config)
    detect_format(log)
    inputs = [log, config] + ([opts.gains] if opts.gains else [])
    check_result_folder(out, opts.force, inputs)
    gains = api.load_gains(opts.gains, cfg) if opts.gains else None
    result = analyze_loaded(
        log, cfg, gains, opts.report, opts.annotate, opts.stage, inputs, offline=opts.offline
    )
    with opts.stage("writing the results"):
        written = result.write(out, overwrite=opts.force)
    return result.summary, [str(t) for t in written]

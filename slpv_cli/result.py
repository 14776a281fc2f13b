"""One analyzed log as values (`Result`) and the files `slpv analyze` writes from it.

DIR/{timeseries.parquet, segments.csv, report.html, annotated.mcap, summary.json}: staged beside
DIR and moved in at the end (io/result_folder), summary.json last (its presence marks a complete
result), an earlier result replaced only when asked, no input ever a target.
"""

from __future__ import annotations

import csv
import io
import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import polars as pl

from slpv_cli.analysis import Analysis
from slpv_cli.io.atomic import write_text, write_with
from slpv_cli.io.read_log import MESSAGE_FORMATS
from slpv_cli.io.result_folder import check_result_folder, staged_folder
from slpv_cli.report.summary import timeseries, write_timeseries
from slpv_cli.spill import TRIM_EVERY_S, release_all


def output_names(fmt: str, report: bool, annotate: bool | None) -> list[str]:
    """The files of one result, in writing order (`annotate` None: for message logs)."""
    names = ["timeseries.parquet", "segments.csv"]
    if report:
        names.append("report.html")
    if annotate if annotate is not None else fmt in MESSAGE_FORMATS:
        names.append("annotated.mcap")
    return [*names, "summary.json"]


def segments_csv(summary: dict[str, Any]) -> str:
    """The offline segments first (with their refitted θ and standard errors), then the causal
    reading's (the paper's Algorithm 1) for comparison; `reading` says which."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    params = summary["model"]["parameters"]
    w.writerow(
        ["reading", "index", "mode", "start", "end", "duration"]
        + [f"theta_{p}" for p in params]
        + [f"stderr_{p}" for p in params]
    )
    blank = [""] * (2 * len(params))

    def times(s: dict[str, Any]) -> list[str]:
        return [repr(s["start"]), repr(s["end"]), repr(s["end"] - s["start"])]

    for i, s in enumerate(summary.get("offline", {}).get("segments", [])):
        th, se = s["theta"], s["theta_stderr"]
        vals = (
            blank if th is None else [repr(th[p]) for p in params] + [repr(se[p]) for p in params]
        )
        w.writerow(["offline", i, s["mode"], *times(s), *vals])
    for i, s in enumerate(summary["segments"]):
        w.writerow(["causal", i, s["mode"], *times(s), *blank])
    return buf.getvalue()


@dataclass(frozen=True, eq=False)
class Result:
    """The analysis of one log.

    `summary` is exactly what summary.json holds; `timeseries` and `segments` are the tables of
    timeseries.parquet and segments.csv; `analysis` is the pipeline's full output (numpy arrays
    of θ̂, η1, η2, σ̂ candidates, …). `inputs` are the files it was made from (never written).
    """

    analysis: Analysis
    summary: dict[str, Any]
    inputs: tuple[Path, ...] = ()

    @cached_property
    def timeseries(self) -> pl.DataFrame:
        """One row per grid sample: t, u, y, theta_*, eta1, (x_hat_*), sigma_hat (categorical)."""
        return timeseries(self.analysis)

    @cached_property
    def segments(self) -> pl.DataFrame:
        """The table of segments.csv: reading ("offline", then "causal"), index, mode, start,
        end, duration (s), and for offline segments θ and its standard errors."""
        params = self.summary["model"]["parameters"]
        floats = ["start", "end", "duration"] + [f"{k}_{p}" for k in ("theta", "stderr")
                                                 for p in params]  # fmt: skip
        schema = {"reading": pl.Utf8, "index": pl.Int64, "mode": pl.Utf8}
        schema |= dict.fromkeys(floats, pl.Float64)
        return pl.read_csv(io.StringIO(segments_csv(self.summary)), schema=schema)

    @property
    def outputs(self) -> list[str]:
        """The file names `write` produces (summary["outputs"])."""
        return list(self.summary["outputs"])

    def write(self, out: str | Path, overwrite: bool = False) -> list[Path]:
        """Write the files of `slpv analyze` into the folder `out`; returns their paths.

        Like the CLI: the files are staged beside `out` and moved in at the end, replacing an
        earlier result there only with `overwrite`; OutputError when `out` is a file, an input
        or inside an input bag folder."""
        out = Path(out)
        check_result_folder(out, overwrite, list(self.inputs))
        with staged_folder(out) as folder:
            self._write_into(folder)
        return [out / name for name in self.outputs]

    def _write_into(self, folder: Path) -> None:
        by_name = {name: folder / name for name in self.outputs}
        a = self.analysis
        # annotated.mcap is written on a thread of its own beside the others: its string
        # formatting (polars) and compression release the GIL while the report is built in
        # Python (the one-hour MCAP's results: measured in the note of issue 9)
        with ThreadPoolExecutor(1) as pool:
            annotated = None
            if "annotated.mcap" in by_name:
                from slpv_cli.report.annotate import write_annotated

                annotated = pool.submit(
                    write_with, by_name["annotated.mcap"], lambda p: write_annotated(p, a)
                )
            # by blocks: the table of a long log is not made whole (its spilled columns'
            # pages released after each block)
            write_with(
                by_name["timeseries.parquet"],
                lambda p: write_timeseries(
                    str(p), a, after_block=lambda: release_all(TRIM_EVERY_S)
                ),
            )
            write_text(by_name["segments.csv"], segments_csv(self.summary))
            if "report.html" in by_name:
                from slpv_cli.report.html_report import render_report

                write_text(by_name["report.html"], render_report(a, self.summary))
            if annotated is not None:
                annotated.result()
        write_text(by_name["summary.json"], json.dumps(self.summary, indent=2) + "\n")

"""One analyzed log as values (`Result`) and the files `slpv analyze` writes from it.

DIR/{timeseries.parquet, segments.csv, report.html, annotated.mcap, summary.json}: each written
atomically, summary.json last (its presence marks a complete result), nothing overwritten unless
asked, no input ever a target.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import polars as pl

from slpv_cli.errors import OutputError
from slpv_cli.io.atomic import check_writable, write_text, write_with
from slpv_cli.io.read_log import MESSAGE_FORMATS
from slpv_cli.pipeline import Analysis
from slpv_cli.report.summary import timeseries

SEGMENT_COLUMNS = ["index", "mode", "start", "end", "duration"]


def output_names(fmt: str, report: bool, annotate: bool | None) -> list[str]:
    """The files of one result, in writing order (`annotate` None: for message logs)."""
    names = ["timeseries.parquet", "segments.csv"]
    if report:
        names.append("report.html")
    if annotate if annotate is not None else fmt in MESSAGE_FORMATS:
        names.append("annotated.mcap")
    return [*names, "summary.json"]


def check_folder(out: Path, names: list[str], overwrite: bool, inputs: list[Path]) -> list[Path]:
    """The targets in `out`, after refusing a file in its place, existing outputs (unless
    `overwrite`) and any input among them."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    targets = [out / name for name in names]
    check_writable(targets, overwrite, inputs)
    return targets


def segments_csv(summary: dict[str, Any]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SEGMENT_COLUMNS)
    for i, s in enumerate(summary["segments"]):
        w.writerow([i, s["mode"], repr(s["start"]), repr(s["end"]), repr(s["end"] - s["start"])])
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
        """The segments of σ̂: index, mode, start, end, duration (s)."""
        segs = self.summary["segments"]
        return pl.DataFrame(
            {
                "index": list(range(len(segs))),
                "mode": [s["mode"] for s in segs],
                "start": [float(s["start"]) for s in segs],
                "end": [float(s["end"]) for s in segs],
                "duration": [float(s["end"] - s["start"]) for s in segs],
            },
            schema={"index": pl.Int64, "mode": pl.Utf8, "start": pl.Float64,
                    "end": pl.Float64, "duration": pl.Float64},
        )  # fmt: skip

    @property
    def outputs(self) -> list[str]:
        """The file names `write` produces (summary["outputs"])."""
        return list(self.summary["outputs"])

    def write(self, out: str | Path, overwrite: bool = False) -> list[Path]:
        """Write the files of `slpv analyze` into the folder `out`; returns their paths.

        Raises OutputError when a file exists (unless `overwrite`), `out` is a file, or a target
        is one of the inputs."""
        out = Path(out)
        targets = check_folder(out, self.outputs, overwrite, list(self.inputs))
        by_name = {t.name: t for t in targets}
        out.mkdir(parents=True, exist_ok=True)
        a = self.analysis
        write_with(
            by_name["timeseries.parquet"],
            lambda p: self.timeseries.write_parquet(p, compression="lz4"),
        )
        write_text(by_name["segments.csv"], segments_csv(self.summary))
        if "report.html" in by_name:
            from slpv_cli.report.html_report import render_report

            write_text(by_name["report.html"], render_report(a, self.summary))
        if "annotated.mcap" in by_name:
            from slpv_cli.report.annotate import write_annotated

            write_with(by_name["annotated.mcap"], lambda p: write_annotated(p, a))
        write_text(by_name["summary.json"], json.dumps(self.summary, indent=2) + "\n")
        return targets

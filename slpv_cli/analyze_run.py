"""`slpv analyze` end to end: read config and log(s), run the pipeline, write the outputs.

One log → DIR/{timeseries.parquet, segments.csv, report.html, annotated.mcap, summary.json}
(summary.json last: its presence marks a complete result). Several logs → one such folder per
log under DIR, and DIR/index.json + DIR/index.html comparing them.
"""

from __future__ import annotations

import csv
import glob
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slpv_cli.config import load_config
from slpv_cli.errors import LogError, SlpvError
from slpv_cli.io.atomic import write_text, write_with
from slpv_cli.io.grid import to_grid
from slpv_cli.io.read_log import MESSAGE_FORMATS, detect_format, read_log
from slpv_cli.io.result_folder import check_result_folder, staged_folder
from slpv_cli.observer.gains_file import load_gains
from slpv_cli.pipeline import analyze
from slpv_cli.report.progress import Stage, silent
from slpv_cli.report.summary import build_summary, timeseries


@dataclass(frozen=True)
class AnalyzeOptions:
    force: bool = False
    gains: Path | None = None
    report: bool = True
    annotate: bool | None = None  # None: for MCAP and bag inputs only
    stage: Stage = field(default=silent)
    offline: bool = True  # the whole-log estimate beside the causal reading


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


def output_names(fmt: str, opts: AnalyzeOptions) -> list[str]:
    names = ["timeseries.parquet", "segments.csv"]
    if opts.report:
        names.append("report.html")
    annotate = opts.annotate if opts.annotate is not None else fmt in MESSAGE_FORMATS
    if annotate:
        names.append("annotated.mcap")
    return [*names, "summary.json"]


def run_analyze(
    log: Path, config: Path, out: Path, opts: AnalyzeOptions | None = None
) -> tuple[dict[str, Any], list[str]]:
    opts = opts or AnalyzeOptions()
    cfg = load_config(config)
    fmt = detect_format(log)
    names = output_names(fmt, opts)
    inputs = [log, config] + ([opts.gains] if opts.gains else [])
    check_result_folder(out, opts.force, inputs)
    gains = load_gains(opts.gains, cfg)[0] if opts.gains else None
    with opts.stage(f"reading {log.name}"):
        # the true states are only read when the observer runs (they cost memory on long logs)
        raw = read_log(log, cfg.signals, with_states=gains is not None)
        policy = cfg.signals.u_interpolation or ("linear" if raw.fmt == "csv" else "hold")
        sig = to_grid(raw, cfg.signals.sample_time, cfg.signals.max_gap, policy)
    result = analyze(cfg, sig, gains, opts.stage, offline=opts.offline)
    summary = build_summary(result, str(log))
    summary["outputs"] = names
    with opts.stage("writing the results"), staged_folder(out) as folder:
        targets = {name: folder / name for name in names}
        write_with(
            targets["timeseries.parquet"],
            lambda p: timeseries(result).write_parquet(p, compression="lz4"),
        )
        write_text(targets["segments.csv"], segments_csv(summary))
        if "report.html" in targets:
            from slpv_cli.report.html_report import render_report

            write_text(targets["report.html"], render_report(result, summary))
        if "annotated.mcap" in targets:
            from slpv_cli.report.annotate import write_annotated

            write_with(targets["annotated.mcap"], lambda p: write_annotated(p, result))
        write_text(targets["summary.json"], json.dumps(summary, indent=2) + "\n")
    return summary, [str(out / name) for name in names]


def expand_logs(logs: list[Path]) -> list[Path]:
    """The logs given, with glob patterns the shell left alone (quoted) expanded."""
    out: list[Path] = []
    for p in logs:
        if not p.exists() and glob.has_magic(str(p)):
            found = sorted(Path(m) for m in glob.glob(str(p)))  # noqa: PTH207 - absolute patterns
            if not found:
                raise LogError(f"{p}: no log matches this pattern")
            out += found
        else:
            out.append(p)
    return out


def log_bytes(logs: list[Path]) -> int:
    """Total size of the logs (a bag folder: its files)."""
    total = 0
    for p in logs:
        if p.is_dir():
            total += sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
        elif p.exists():
            total += p.stat().st_size
    return total


def folder_names(logs: list[Path]) -> list[str]:
    """One distinct output folder name per log (its name, made unique)."""
    names: list[str] = []
    for p in logs:
        base = p.name.replace(".", "_") or "log"
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


def run_many(
    logs: list[Path], config: Path, out: Path, opts: AnalyzeOptions
) -> tuple[dict[str, Any], list[str]]:
    """Analyze each log into out/<name>/ and write out/index.json and out/index.html."""
    from slpv_cli.report.index import index_document, render_index

    names = ["index.json", "index.html"]
    check_result_folder(out, opts.force, [*logs, config])
    entries: list[dict[str, Any]] = []
    with staged_folder(out) as folder:
        for log, name in zip(logs, folder_names(logs), strict=True):
            try:
                summary, _ = run_analyze(log, config, folder / name, opts)
            except SlpvError as err:
                entries.append({"log": str(log), "folder": name, "ok": False, "error": str(err)})
                continue
            entries.append({"log": str(log), "folder": name, "ok": True, "summary": summary})
        doc = index_document(entries, str(config))
        write_text(folder / names[0], json.dumps(doc, indent=2) + "\n")
        write_text(folder / names[1], render_index(doc))
    return doc, [str(out / n) for n in names]

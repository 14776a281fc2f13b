"""`slpv analyze` end to end: read config and log, run the pipeline, write the outputs."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from slpv_cli.config import load_config
from slpv_cli.errors import LogError
from slpv_cli.io.atomic import check_writable, write_text, write_with
from slpv_cli.io.grid import to_grid
from slpv_cli.io.read_log import read_log
from slpv_cli.observer.gains_file import load_gains
from slpv_cli.pipeline import analyze
from slpv_cli.report.summary import build_summary, timeseries

OUTPUTS = ("timeseries.parquet", "segments.csv", "summary.json")


def segments_csv(summary: dict[str, Any]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "mode", "start", "end", "duration"])
    for i, s in enumerate(summary["segments"]):
        w.writerow([i, s["mode"], repr(s["start"]), repr(s["end"]), repr(s["end"] - s["start"])])
    return buf.getvalue()


def run_analyze(
    log: Path, config: Path, out: Path, force: bool, gains_path: Path | None = None
) -> tuple[dict[str, Any], list[str]]:
    cfg = load_config(config)
    targets = [out / name for name in OUTPUTS]
    if out.exists() and not out.is_dir():
        raise LogError(f"{out}: exists and is not a folder")
    inputs = [log, config] + ([gains_path] if gains_path else [])
    check_writable(targets, force, inputs)
    gains = load_gains(gains_path, cfg)[0] if gains_path else None
    # the true states are only read when the observer runs (they cost memory on long logs)
    raw = read_log(log, cfg.signals, with_states=gains is not None)
    policy = cfg.signals.u_interpolation or ("linear" if raw.fmt == "csv" else "hold")
    sig = to_grid(raw, cfg.signals.sample_time, cfg.signals.max_gap, policy)
    result = analyze(cfg, sig, gains)
    summary = build_summary(result, str(log))
    out.mkdir(parents=True, exist_ok=True)
    # summary.json last: its presence marks a complete result
    write_with(targets[0], lambda p: timeseries(result).write_parquet(p, compression="lz4"))
    write_text(targets[1], segments_csv(summary))
    write_text(targets[2], json.dumps(summary, indent=2) + "\n")
    return summary, [str(t) for t in targets]

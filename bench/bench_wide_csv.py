"""Benchmark `slpv inspect` (table and --json) and `slpv analyze` of a CSV with a wide header
(20,000 columns by default; issue 12). Not a test.

    python bench/bench_wide_csv.py [--columns 20000] [--rows 5,2000]

analyze reads only the columns the config names (t, u, y), inspect reads them all.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "sample_logs" / "paper_example.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--columns", type=int, default=20_000)
    ap.add_argument("--rows", default="5,2000", help="comma-separated row counts")
    args = ap.parse_args()
    for rows in [int(r) for r in args.rows.split(",")]:
        run(args.columns, rows)


def run(columns: int, rows: int) -> None:
    slpv = str(Path(sys.executable).parent / "slpv")
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "wide.toml"
        text = CONFIG.read_text(encoding="utf-8")
        keep = [ln for ln in text.splitlines() if not ln.startswith(("truth", "[simulation]"))]
        config.write_text("\n".join(keep[: keep.index("[observer]")]) + "\n", encoding="utf-8")
        log = Path(tmp) / "wide.csv"
        t = np.arange(rows) * 1e-2
        cols = {"t": t, "u": np.sin(t), "y": np.cos(t)}
        extra = np.random.default_rng(0).normal(size=(rows, columns - 3))
        with log.open("w") as fh:
            fh.write(",".join([*cols, *(f"c{i}" for i in range(columns - 3))]) + "\n")
            block = np.column_stack([t, np.sin(t), np.cos(t), extra])
            np.savetxt(fh, block, delimiter=",", fmt="%.6g")
        print(f"{log.stat().st_size / 1e6:.1f} MB, {columns} columns, {rows} rows")
        for label, cmd in [
            ("inspect (table)", [slpv, "inspect", str(log)]),
            ("inspect --json", [slpv, "inspect", str(log), "--json"]),
            ("analyze", [slpv, "analyze", str(log), "-c", str(config), "-o", f"{tmp}/out"]),
        ]:
            t0 = time.perf_counter()
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
            print(f"{label:16s} {time.perf_counter() - t0:6.2f} s  (exit {res.returncode})")


if __name__ == "__main__":
    main()

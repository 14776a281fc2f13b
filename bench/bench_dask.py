"""Benchmark several logs: `slpv analyze LOGS…` in one process against `--workers N` (a local
Dask cluster, its start-up included), on a batch of one-hour, 1 kHz logs of the paper's system.

Prints the wall time and CPU time of each command (a subprocess, as a user runs it), alternating
the two over `--repeat` rounds (which goes first alternates too), with the machine's load average
(1 min) before and after each, the speed-up, and checks that both give the same files. Not a
test: the machine may be shared, so read the load beside each figure.

    python bench/bench_dask.py [--logs 4] [--hours 1.0] [--workers 2] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "bench" / "out" / "dask"
CONFIG = ROOT / "sample_logs" / "paper_example.toml"


def make_logs(count: int, hours: float) -> tuple[list[Path], Path]:
    """`count` simulated logs (seeds 1…count, a switch every 60 s) as CSV, and their config."""
    import polars as pl

    from slpv_cli.sim.simulate import simulate, spec_from_config

    OUT.mkdir(parents=True, exist_ok=True)
    text = CONFIG.read_text()
    doc = tomllib.loads(text)
    duration = 3600.0 * hours
    logs = []
    for k in range(1, count + 1):
        log = OUT / f"paper_{hours:g}h_seed{k}.csv"
        logs.append(log)
        if log.exists():
            continue
        sim = dict(doc["simulation"])
        sim |= {"duration": duration, "seed": k}
        sim["schedule"] = [
            {"start": float(j * 60.0), "mode": "1" if j % 2 == 0 else "2"}
            for j in range(int(duration // 60.0))
        ]
        cols = simulate(spec_from_config(sim, 3, 0))
        keep = ["t", "u", "y", "sigma", "rho", "x0", "x1", "x2"]
        pl.DataFrame({c: cols[c] for c in keep}).write_csv(log, float_precision=6)
        print(f"wrote {log.name}: {log.stat().st_size / 1e6:.0f} MB", flush=True)
    cfg = OUT / "paper.toml"
    cfg.write_text(text.split("[simulation]")[0])  # the analysis part of the sample config
    return logs, cfg


def _child_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)  # includes the (waited-for) workers
    return ru.ru_utime + ru.ru_stime


def run(logs: list[Path], cfg: Path, out: Path, extra: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + sys, all processes) of `slpv analyze LOGS… EXTRA`."""
    cmd = [str(Path(sys.executable).with_name("slpv")), "analyze", *map(str, logs)]
    cmd += ["--config", str(cfg), "--out", str(out), "--force", "--quiet", *extra]
    c0, t0 = _child_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{proc.stderr}")
    return wall, _child_cpu() - c0


def _vm_hwm_mb() -> float:
    """This process's peak resident memory (MB)."""
    import re

    status = Path("/proc/self/status").read_text(encoding="utf-8")
    match = re.search(r"VmHWM:\s+(\d+) kB", status)
    return int(match.group(1)) / 1024 if match else float("nan")


def worker_peaks(logs: list[Path], cfg: Path, workers: int) -> list[float]:
    """Peak RSS (MB) of each worker of a local cluster after the batch (through the API)."""
    from slpv_cli import api
    from slpv_cli.cluster import dask_client

    with dask_client(None, workers) as client:
        api.analyze_many(logs, cfg, OUT / "memory", overwrite=True, scheduler=client)
        return sorted(client.run(_vm_hwm_mb).values())


def same_results(a: Path, b: Path, logs: list[Path]) -> bool:
    import json

    import polars as pl

    from slpv_cli.batch import folder_names

    if json.loads((a / "index.json").read_text()) != json.loads((b / "index.json").read_text()):
        return False
    for name in folder_names(logs):
        for f in ("summary.json", "segments.csv", "report.html"):
            if (a / name / f).read_bytes() != (b / name / f).read_bytes():
                return False
        ta = pl.read_parquet(a / name / "timeseries.parquet")
        if not ta.equals(pl.read_parquet(b / name / "timeseries.parquet")):
            return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--logs", type=int, default=4)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    logs, cfg = make_logs(args.logs, args.hours)
    # warm-up: numba's compile cache and the page cache, so neither side pays for them
    run(logs[:1], cfg, OUT / "warm", [])
    seq, par = [], []
    sides = {
        "sequential": (OUT / "sequential", []),
        f"--workers {args.workers}": (OUT / "workers", ["--workers", str(args.workers)]),
    }
    for r in range(args.repeat):
        order = list(sides) if r % 2 == 0 else list(sides)[::-1]
        times: dict[str, tuple[float, float]] = {}
        for name in order:
            before = os.getloadavg()[0]  # other jobs on the machine take cores from both sides
            times[name] = run(logs, cfg, *sides[name])
            wall, cpu = times[name]
            print(
                f"round {r + 1}: {name}: {wall:.1f} s ({cpu:.0f} CPU s); load average "
                f"{before:.1f} → {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores",
                flush=True,
            )
        ws, wp = times["sequential"][0], times[f"--workers {args.workers}"][0]
        seq.append(ws)
        par.append(wp)
        print(f"round {r + 1}: {ws / wp:.2f}×", flush=True)
    s, p = statistics.median(seq), statistics.median(par)
    print(
        f"{args.logs} logs of {args.hours:g} h: sequential {s:.1f} s, --workers {args.workers} "
        f"{p:.1f} s (cluster start-up included): {s / p:.2f}× faster (median of {args.repeat})"
    )
    print("results identical:", same_results(OUT / "sequential", OUT / "workers", logs))
    peaks = worker_peaks(logs, cfg, args.workers)
    print("peak RSS per worker: " + ", ".join(f"{p:.0f} MB" for p in peaks))


if __name__ == "__main__":
    main()

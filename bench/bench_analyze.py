"""Benchmark `slpv analyze` on a 1-hour, 1 kHz log of the paper's system (3.6 M samples).

Prints wall time and peak memory of the whole command (a subprocess, as a user runs it), the time
of each stage in-process, and a slow per-window baseline on a slice for scale. Not a test.

    python bench/bench_analyze.py [--hours 1.0] [--keep]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "bench" / "out"
CONFIG = ROOT / "sample_logs" / "paper_example.toml"


def make_log(hours: float) -> tuple[Path, Path]:
    """Simulate the paper's system for `hours` with a switch every 60 s; write CSV + config."""
    import polars as pl

    from slpv_cli.sim.simulate import simulate, spec_from_config

    OUT.mkdir(parents=True, exist_ok=True)
    log = OUT / f"paper_{hours:g}h.csv"
    cfg_path = OUT / f"paper_{hours:g}h.toml"
    text = CONFIG.read_text()
    doc = tomllib.loads(text)
    duration = 3600.0 * hours
    sim = dict(doc["simulation"])
    sim["duration"] = duration
    sim["schedule"] = [
        {"start": float(k * 60.0), "mode": "1" if k % 2 == 0 else "2"}
        for k in range(int(duration // 60.0))
    ]
    if not log.exists():
        import slpv_cli.limits

        t0 = time.perf_counter()
        # one simulation of the whole duration (the plant's state continuous): the simulator's
        # memory budget (half the free memory at ≈ 1.2 kB per sample) refuses more than a few
        # hours at 1 kHz, so this benchmark lifts it; an 8-hour log takes ≈ 8 GB to make
        budget = slpv_cli.limits.available_memory
        slpv_cli.limits.available_memory = lambda: 1 << 50
        try:
            cols = simulate(spec_from_config(sim, 3, 0))
        finally:
            slpv_cli.limits.available_memory = budget
        t1 = time.perf_counter()
        keep = ["t", "u", "y", "sigma", "rho", "x0", "x1", "x2"]
        pl.DataFrame({k: cols[k] for k in keep}).write_csv(log, float_precision=6)
        print(
            f"simulated {cols['t'].size} samples in {t1 - t0:.2f} s, "
            f"wrote {log.stat().st_size / 1e6:.0f} MB CSV in {time.perf_counter() - t1:.2f} s"
        )
    # the analysis part of the sample config (the [simulation] table is not needed)
    cfg_path.write_text(text.split("[simulation]")[0])
    return log, cfg_path


def timed(args: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB, measured inside the process) of `slpv ARGS`."""
    peak_file = OUT / "peak.txt"
    peak_file.unlink(missing_ok=True)
    cmd = [sys.executable, str(ROOT / "bench" / "_peak.py"), *args]
    t0 = time.perf_counter()
    proc = subprocess.run(
        cmd, capture_output=True, env={**os.environ, "SLPV_PEAK_FILE": str(peak_file)}
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{proc.stderr.decode()}")
    return wall, float(peak_file.read_text().split()[-1])


def run_cli(
    log: Path, cfg: Path, gains: Path | None = None, extra: tuple[str, ...] = ()
) -> tuple[float, float]:
    """`slpv analyze` as a user runs it, after one warm-up run (numba cache, page cache)."""
    cmd = ["analyze", str(log), "--config", str(cfg)]
    cmd += ["--out", str(OUT / "analyze_out"), "--force", "--json"]
    if gains is not None:
        cmd += ["--gains", str(gains)]
    cmd += list(extra)
    timed(cmd)
    return timed(cmd)


def stages(log: Path, cfg_path: Path) -> None:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as `slpv analyze` runs (analyze_run)
        _stages(log, cfg_path)


def _stages(log: Path, cfg_path: Path) -> None:
    from slpv_cli.config import load_config
    from slpv_cli.io.csv_reader import read_csv
    from slpv_cli.pipeline import analyze
    from slpv_cli.report.summary import build_summary, timeseries
    from slpv_cli.signal.grid import to_grid

    cfg = load_config(cfg_path)
    t = [time.perf_counter()]
    raw = read_csv(log, cfg.signals)
    t.append(time.perf_counter())
    sig = to_grid(raw, cfg.signals.sample_time, cfg.signals.max_gap)
    t.append(time.perf_counter())
    analyze(cfg, sig, offline=False)
    t.append(time.perf_counter())
    a = analyze(cfg, sig)
    t.append(time.perf_counter())
    build_summary(a, str(log))
    timeseries(a).write_parquet(OUT / "ts.parquet")
    t.append(time.perf_counter())
    names = [
        "read CSV",
        "grid",
        "filter+LS+delta+Algorithm 1 (causal)",
        "the same + offline estimate",
        "summary+parquet",
    ]
    for name, a0, a1 in zip(names, t[:-1], t[1:], strict=True):
        print(f"  {name:<30s} {a1 - a0:6.2f} s")
    causal, both = t[3] - t[2], t[4] - t[3]
    print(
        f"  offline estimate adds {both - causal:.2f} s = {(both - causal) / causal:.2f}x the "
        "causal analysis"
    )
    if a.accuracy is not None:
        print(f"  causal accuracy outside settle: {100 * a.accuracy.accuracy:.3f} %")
    if a.offline_truth is not None:
        sw = a.offline_truth.switches
        print(
            f"  offline accuracy (all samples outside gaps): "
            f"{100 * a.offline_truth.accuracy:.3f} %, switch location error mean "
            f"{sw.mean_abs_error:.3f} s, max {sw.max_abs_error:.3f} s"
        )


def slow_baseline(log: Path, cfg_path: Path, seconds: float = 20.0) -> None:
    """Per-window numpy solve (a Python loop over windows) on a slice, extrapolated."""
    from slpv_cli.config import load_config
    from slpv_cli.ident.svf import discretize, filtered_regressor
    from slpv_cli.io.csv_reader import read_csv
    from slpv_cli.pipeline import filter_info
    from slpv_cli.signal.grid import to_grid

    cfg = load_config(cfg_path)
    sig = to_grid(read_csv(log, cfg.signals), None, None)
    fi = filter_info(cfg, float(np.median(np.diff(read_csv(log, cfg.signals).t[:1000]))))
    h = sig.h
    n_slice = int(seconds / h)
    Y, psi = filtered_regressor(
        sig.y[:n_slice],
        sig.u[:n_slice],
        fi.lambdas,
        3,
        0,
        discretize(fi.lambdas, h, fi.discretization),
    )
    W = round(cfg.window / h)
    t0 = time.perf_counter()
    for k in range(W, n_slice):
        P = psi[k - W + 1 : k + 1]
        A = P.T @ P
        np.linalg.solve(A, P.T @ Y[k - W + 1 : k + 1])
        np.linalg.eigvalsh(A)
    dt = time.perf_counter() - t0
    per = dt / (n_slice - W)
    print(
        f"  slow per-window baseline: {per * 1e6:.1f} µs/window -> "
        f"{per * sig.t.size:.0f} s for the whole log"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0)
    args = ap.parse_args()
    log, cfg = make_log(args.hours)
    wall_c, peak_c = run_cli(log, cfg, extra=("--no-report", "--no-offline"))
    print(
        f"slpv analyze --no-report --no-offline, {args.hours:g} h at 1 kHz: {wall_c:.2f} s "
        f"wall, peak RSS {peak_c:.0f} MB"
    )
    wall, peak = run_cli(log, cfg, extra=("--no-report",))
    print(
        f"slpv analyze --no-report (with the offline estimate): {wall:.2f} s wall "
        f"(+{wall - wall_c:.2f} s), peak RSS {peak:.0f} MB"
    )
    wall_r, peak_r = run_cli(log, cfg)
    print(
        f"slpv analyze (with report.html): {wall_r:.2f} s wall (+{wall_r - wall:.2f} s), "
        f"peak RSS {peak_r:.0f} MB"
    )
    gains = OUT / "gains.json"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "slpv_cli.cli",
            "synth",
            "--config",
            str(CONFIG),
            "--out",
            str(gains),
            "--force",
            "--json",
        ],
        check=True,
        capture_output=True,
    )
    wall_g, peak_g = run_cli(log, cfg, gains)
    print(
        f"slpv analyze --gains (hybrid observer, true states read for the RMSE): "
        f"{wall_g:.2f} s wall (+{wall_g - wall:.2f} s), peak RSS so far {peak_g:.0f} MB"
    )
    print("stages (in-process, warm):")
    stages(log, cfg)
    slow_baseline(log, cfg)


if __name__ == "__main__":
    main()

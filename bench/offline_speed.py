"""How much time does the offline estimate add to `analyze` on the 1-hour, 1 kHz log of the
paper's system (a switch every 60 s, the sample config's noise)? Not a test: in-process, the
log simulated in memory, each of `analyze(offline=False)` and `analyze(offline=True)` run
`--runs` times (after one warm-up of each, so numba's compilation is not counted); prints the
min and median wall time and the process CPU time of each, and the offline step's added time.
With `--profile`, a cProfile of one offline run, top 30 by own time. One BLAS thread, as
`slpv analyze` runs (analyze_run.py). The machine's load is printed too: timings on a shared
machine vary widely.

    python bench/offline_speed.py [--hours 1.0] [--runs 3] [--profile]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tomllib
from pathlib import Path

from threadpoolctl import threadpool_limits

from slpv_cli.config import parse_config
from slpv_cli.pipeline import analyze
from slpv_cli.signal.grid import to_grid
from slpv_cli.sim.simulate import simulate, spec_from_config
from slpv_cli.types import RawLog

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    with threadpool_limits(limits=1, user_api="blas"):  # as analyze_run does
        _main()


def _main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    doc = tomllib.loads((ROOT / "sample_logs" / "paper_example.toml").read_text())
    sim = dict(doc.pop("simulation"))
    doc.pop("observer", None)
    duration = 3600.0 * args.hours
    sim["duration"] = duration
    sim["schedule"] = [
        {"start": float(k * 60.0), "mode": "1" if k % 2 == 0 else "2"}
        for k in range(int(duration // 60.0))
    ]
    cols = simulate(spec_from_config(sim, 3, 0))
    raw = RawLog("sim", "csv", cols["t"], cols["u"], cols["y"], truth=cols["sigma"])
    sig = to_grid(raw, None, None)
    cfg = parse_config(doc, Path("p.toml"))
    analyze(cfg, sig, offline=False)  # warm-up (compilation, caches)
    a = analyze(cfg, sig, offline=True)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    wall: dict[bool, list[float]] = {False: [], True: []}
    cpu: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(args.runs):  # a few repetitions
        for offline in (False, True):
            t0, c0 = time.perf_counter(), time.process_time()
            a = analyze(cfg, sig, offline=offline)
            wall[offline].append(time.perf_counter() - t0)
            cpu[offline].append(time.process_time() - c0)
    for offline in (False, True):
        w, c = wall[offline], cpu[offline]
        name = "with offline" if offline else "causal only "
        print(
            f"{name}: wall min {min(w):.2f} median {statistics.median(w):.2f} s, "
            f"CPU min {min(c):.2f} median {statistics.median(c):.2f} s"
        )
    print(
        f"offline adds: wall {min(wall[True]) - min(wall[False]):.2f} s (min − min), "
        f"CPU {min(cpu[True]) - min(cpu[False]):.2f} s; ratio to causal "
        f"{(min(wall[True]) - min(wall[False])) / min(wall[False]):.2f}"
    )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    truth = a.offline_truth
    if truth is not None:
        sw = truth.switches
        print(f"offline accuracy {truth.accuracy:.6f}, switch error mean {sw.mean_abs_error:.4f}")
        print(f"max {sw.max_abs_error:.4f} s, {len(sw.matched)} matched")
    if args.profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        analyze(cfg, sig, offline=True)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(30)


if __name__ == "__main__":
    main()

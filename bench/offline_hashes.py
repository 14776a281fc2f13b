"""Hashes of the offline outputs (summary.json's `offline` section, the sigma_offline column and
the raw Offline arrays: switches, θ, stderr, slope, σ) on the 1-hour log and simulated logs, to
check that a speed change leaves every offline result bit-identical. Not a test.

    python bench/offline_hashes.py [--skip-hour]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from offline_accuracy import simulated  # noqa: E402

from slpv_cli.config import parse_config  # noqa: E402
from slpv_cli.pipeline import analyze  # noqa: E402
from slpv_cli.report.summary import build_summary, timeseries  # noqa: E402
from slpv_cli.signal.grid import to_grid  # noqa: E402
from slpv_cli.sim.simulate import simulate, spec_from_config  # noqa: E402
from slpv_cli.types import RawLog  # noqa: E402


def digest(a: Any) -> dict[str, str]:
    off = a.offline
    h_raw = hashlib.sha256()
    h_raw.update(off.sigma.tobytes())
    for sw in off.switches:
        h_raw.update(repr((sw.index, sw.lo, sw.hi, sw.old, sw.new, sw.method)).encode())
    for s in off.segments:
        h_raw.update(repr((s.mode, s.start, s.end, s.samples)).encode())
        for x in (s.theta, s.stderr, s.slope):
            h_raw.update(b"N" if x is None else np.ascontiguousarray(x).tobytes())
    summ = build_summary(a, "log")["offline"]
    h_sum = hashlib.sha256(json.dumps(summ, sort_keys=True).encode()).hexdigest()
    col = timeseries(a)["sigma_offline"].to_list()
    h_col = hashlib.sha256(repr(col).encode()).hexdigest()
    return {"raw": h_raw.hexdigest()[:16], "summary": h_sum[:16], "column": h_col[:16]}


def hour() -> Any:
    doc = tomllib.loads((ROOT / "sample_logs" / "paper_example.toml").read_text())
    sim = dict(doc.pop("simulation"))
    doc.pop("observer", None)
    sim["duration"] = 3600.0
    sim["schedule"] = [
        {"start": float(k * 60.0), "mode": "1" if k % 2 == 0 else "2"} for k in range(60)
    ]
    cols = simulate(spec_from_config(sim, 3, 0))
    raw = RawLog("sim", "csv", cols["t"], cols["u"], cols["y"], truth=cols["sigma"])
    return analyze(parse_config(doc, Path("p.toml")), to_grid(raw, None, None), offline=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-hour", action="store_true")
    args = ap.parse_args()
    with threadpool_limits(limits=1, user_api="blas"):
        for kind in ("paper", "jitter", "n2m1"):
            for seed in (0, 1):
                print(f"{kind:<6s} seed {seed}: {digest(simulated(kind, seed).a)}", flush=True)
        if not args.skip_hour:
            print(f"hour         : {digest(hour())}", flush=True)


if __name__ == "__main__":
    main()

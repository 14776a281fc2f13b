"""Is the default discretization right at the paper's noise and where ZOH breaks? (issue table)

1. The paper's system over an hour at 1 kHz with the paper's noise (input and output variance
   0.003), switching every 10–25 s: causal σ̂ accuracy outside the T + ξ + ζ after each switch,
   for euler / zoh / foh / auto at ωc = 6, 9, 12 rad/s (δ fixed at 2, inside the range where
   the modes are right).
2. An n = p = 4 system at h = 5 ms, noise-free and at a small noise (bench/discretization.py's
   case): the same accuracy.

    python bench/noise_defaults.py [--duration 3600]
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from slpv_cli.config import parse_config
from slpv_cli.pipeline import analyze, filter_info
from slpv_cli.signal.grid import to_grid
from slpv_cli.sim.simulate import simulate, spec_from_config
from slpv_cli.types import RawLog, Signals

ROOT = Path(__file__).resolve().parent.parent
DISCS = ("euler", "zoh", "foh", "auto")


def _signals(sim: dict[str, Any], n: int, m: int) -> Signals:
    cols = simulate(spec_from_config(sim, n, m))
    return to_grid(
        RawLog("sim", "csv", cols["t"], cols["u"], cols["y"], truth=cols["sigma"]), None, None
    )


def _accuracy(doc: dict[str, Any], sig: Signals, cutoff: float, disc: str) -> tuple[float, str]:
    d = copy.deepcopy(doc)
    d["filter"] = {"cutoff": cutoff, "discretization": disc}
    cfg = parse_config(d, Path("bench.toml"))
    a = analyze(cfg, sig, offline=False)
    assert a.accuracy is not None
    return a.accuracy.accuracy, filter_info(cfg, sig.h).discretization


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=3600.0)
    args = ap.parse_args()
    paper = tomllib.loads((ROOT / "sample_logs" / "paper_example.toml").read_text())
    sim = dict(paper.pop("simulation"))
    paper.pop("observer", None)
    paper["signals"] = {"time": "t", "u": "u", "y": "y", "truth": "sigma"}
    paper["bound"] = {"method": "fixed", "delta": 2.0}
    rng = np.random.default_rng(2026)
    sched, t, k = [{"start": 0.0, "mode": "1"}], 0.0, 0
    while t < args.duration - 25:
        t += float(rng.uniform(10, 25))
        k += 1
        sched.append({"start": t, "mode": "12"[k % 2]})
    sim |= {"duration": args.duration, "output_noise_std": 0.05477, "schedule": sched, "seed": 9}
    t0 = time.perf_counter()
    sig = _signals(sim, 3, 0)
    print(
        f"paper's system, {args.duration:g} s at 1 kHz, noise variance 0.003 on u and y "
        f"({len(sched) - 1} switches; simulated in {time.perf_counter() - t0:.1f} s)"
    )
    print(f"{'cut-off':>10s} " + " ".join(f"{d:>12s}" for d in DISCS))
    for cutoff in (6.0, 9.0, 12.0):
        row = [_accuracy(paper, sig, cutoff, d) for d in DISCS]
        cells = [
            f"{acc:.4f}" + (f" ({used})" if d == "auto" else "")
            for (acc, used), d in zip(row, DISCS, strict=True)
        ]
        print(f"{cutoff:>7g} rad/s " + " ".join(f"{c:>12s}" for c in cells))
    spec = importlib.util.spec_from_file_location("disc", ROOT / "bench" / "discretization.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    fourth = tomllib.loads(mod.FOURTH)
    fsim = dict(fourth.pop("simulation"))
    fourth["signals"] = {"time": "t", "u": "u", "y": "y", "truth": "sigma"}
    for noise in (0.0, 0.001):
        s4 = _signals(fsim | {"output_noise_std": noise}, 4, 2)
        row = [_accuracy(fourth, s4, 12.0, d) for d in DISCS]
        cells = [
            f"{acc:.4f}" + (f" ({used})" if d == "auto" else "")
            for (acc, used), d in zip(row, DISCS, strict=True)
        ]
        print(
            f"n = p = 4, h = 5 ms, output noise {noise:g}: " + " ".join(f"{c:>12s}" for c in cells)
        )


if __name__ == "__main__":
    main()

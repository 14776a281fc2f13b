"""The memory issue's yardstick: a plain numpy pipeline that does only the causal part of the
method (polars read, SVF by scipy's lfilter, windowed least squares by cumulative sums, Algorithm
1 vectorized), timed beside `slpv analyze` with its defaults (report, offline estimate) on the
same one-hour 1 kHz CSV, in the same run. Not a test: prints wall time, peak RSS and the ratio,
and how often the two causal σ̂ agree (a check that the baseline does the same job).

    python bench/numpy_baseline.py [--hours 1.0] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from bench_analyze import OUT, make_log, run_cli  # noqa: E402

F64 = npt.NDArray[np.float64]


def svf(w: F64, lambdas: list[float], order: int, h: float) -> F64:
    """s^order / Λ(s) w, Λ(s) = 1 + λ1 s + … + λp s^p, zero-order hold (scipy)."""
    from scipy.signal import cont2discrete, lfilter

    den = np.array([*lambdas[::-1], 1.0])  # highest power first
    num = np.zeros(den.size)
    num[den.size - 1 - order] = 1.0
    b, a, _ = cont2discrete((num, den), h, method="zoh")
    return np.asarray(lfilter(np.ravel(b), np.ravel(a), w), dtype=np.float64)


def baseline(csv: Path, cfg_doc: dict, delta: float) -> tuple[F64, float]:
    """σ̂ (int8: mode index, -1 undecided) of the plain pipeline, and its time (s)."""
    import polars as pl

    t0 = time.perf_counter()
    sig = cfg_doc["signals"]
    df = pl.read_csv(csv, columns=[sig["time"], sig["u"], sig["y"]])
    t, u, y = (df[c].to_numpy() for c in (sig["time"], sig["u"], sig["y"]))
    h = float(t[1] - t[0])
    n, m = int(cfg_doc["model"]["n"]), int(cfg_doc["model"]["m"])
    wc = float(cfg_doc["filter"]["cutoff"])
    lambdas = [2.0 / wc, 2.0 / wc**2, 1.0 / wc**3][:n]  # the (s/ωc + 1)(s²/ωc² + s/ωc + 1) SVF
    psi = [svf(y, lambdas, i, h) for i in range(n)] + [svf(u, lambdas, j, h) for j in range(m + 1)]
    Y = svf(y, lambdas, n, h)
    r = len(psi)
    W = round(float(cfg_doc["identification"]["window"]) / h)
    pairs = [(i, j) for i in range(r) for j in range(i, r)]
    sums = np.empty((y.size + 1, len(pairs) + r))
    sums[0] = 0.0
    for c, (i, j) in enumerate(pairs):
        np.cumsum(psi[i] * psi[j], out=sums[1:, c])
    for i in range(r):
        np.cumsum(psi[i] * Y, out=sums[1:, len(pairs) + i])
    win = sums[W:] - sums[:-W]  # windows (k - W, k], k = W … N
    del sums
    G = np.empty((win.shape[0], r, r))
    for c, (i, j) in enumerate(pairs):
        G[:, i, j] = G[:, j, i] = win[:, c]
    rhs = win[:, len(pairs) :]
    theta = np.full((y.size, r), np.nan)  # the first W - 1 samples have no full window
    theta[W - 1 :] = np.linalg.solve(G, rhs[..., None])[..., 0]
    modes = cfg_doc["modes"]
    names = [f"a{i}" for i in range(n)] + [f"b{j}" for j in range(m + 1)]
    lo = np.array([[md[p][0] for p in names] for md in modes]) - delta
    hi = np.array([[md[p][1] for p in names] for md in modes]) + delta
    inside = np.all((theta[:, None, :] >= lo) & (theta[:, None, :] <= hi), axis=2)  # (N, q)
    count = inside.sum(axis=1)
    cand = np.where(count == 1, np.argmax(inside, axis=1), -1)  # -1: no box or ambiguous
    valid = np.all(np.isfinite(theta), axis=1)
    cand[~valid] = -3
    # Algorithm 1: a candidate becomes σ̂ after `confirm` equal samples in a row; an invalid
    # window drops the decision; otherwise the last decision holds
    confirm = int(cfg_doc.get("classification", {}).get("confirm_samples", 2))
    change = np.r_[True, cand[1:] != cand[:-1]]
    run_start = np.maximum.accumulate(np.where(change, np.arange(cand.size), 0))
    run = np.arange(cand.size) - run_start + 1
    decide = ((cand >= 0) & (run >= confirm)) | (cand == -3)
    last = np.maximum.accumulate(np.where(decide, np.arange(cand.size), -1))
    sigma = np.where(last >= 0, cand[np.maximum(last, 0)], -1)
    sigma[sigma == -3] = -1
    return sigma.astype(np.int8), time.perf_counter() - t0


def child(csv: Path, cfg: Path, delta: float) -> None:
    doc = tomllib.loads(cfg.read_text())
    sigma, took = baseline(csv, doc, delta)
    np.save(OUT / "baseline_sigma.npy", sigma)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"seconds": took, "peak_mb": peak}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(Path(args.child[0]), Path(args.child[1]), float(args.child[2]))
        return
    import polars as pl

    csv, cfg = make_log(args.hours)
    slpv_runs, base_runs = [], []
    for _ in range(args.repeat):  # alternated, in the same run
        slpv_runs.append(run_cli(csv, cfg))
        summary = json.loads((OUT / "analyze_out" / "summary.json").read_text())
        delta = float(summary["delta"])
        cmd = [sys.executable, __file__, "--child", str(csv), str(cfg), repr(delta)]
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
        got = json.loads(out.stdout.strip().splitlines()[-1])
        base_runs.append((wall, got["seconds"], got["peak_mb"]))
    ts = pl.read_parquet(OUT / "analyze_out" / "timeseries.parquet", columns=["sigma_hat"])
    names = [md["name"] for md in tomllib.loads(cfg.read_text())["modes"]]
    mine = ts["sigma_hat"].replace_strict(names, list(range(len(names))), default=-1).to_numpy()
    theirs = np.load(OUT / "baseline_sigma.npy")
    agree = float(np.mean(mine == theirs[: mine.size]))
    for (ws, ps), (wb, inner, pb) in zip(slpv_runs, base_runs, strict=True):
        print(
            f"slpv analyze (defaults): {ws:.2f} s, peak {ps:.0f} MB; numpy baseline: {wb:.2f} s "
            f"as a process ({inner:.2f} s inside), peak {pb:.0f} MB; ratio {ws / wb:.2f}×"
        )
    print(f"causal σ̂ of the two agree on {100 * agree:.2f} % of the samples")


if __name__ == "__main__":
    main()

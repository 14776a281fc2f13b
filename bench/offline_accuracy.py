"""How well does the offline estimate (past and future) tell the modes, the switch times and the
per-segment θ, against simulated truth? Not a test: prints the figures the README quotes.

Logs (each for several seeds, none of them tuned to):
- paper: the paper's system over 200 s, 11 switches at irregular times, the paper's noise
  (input and output variance 0.003 at 1 kHz);
- n2m1: an n = 2, m = 1 system with three modes, 120 s, 9 switches;
- jitter: the paper's system with jittered stamps, 0.5 % dropped samples and two short gaps.
- gapnear (beyond the issue): the same, with a gap of 26 or 61 ms within −2 … +2.5 s of every
  switch instead of the two.

    python bench/offline_accuracy.py [--seeds 3] [--first-seed 0] [--disc zoh]

Ends with, per case, the logs that miss one of the issue's limits (location mean / max,
σ_offline accuracy, a missed or invented switch, segment θ); the 70 logs quoted in the README:
`--seeds 30` (paper, jitter) and `--cases n2m1 --seeds 10`.
"""

from __future__ import annotations

import argparse
import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slpv_cli.analysis import Analysis
from slpv_cli.config import Config, parse_config
from slpv_cli.pipeline import analyze
from slpv_cli.signal.grid import to_grid
from slpv_cli.sim.simulate import simulate, spec_from_config
from slpv_cli.types import RawLog, Signals

ROOT = Path(__file__).resolve().parent.parent

N2M1 = {
    "model": {"n": 2, "m": 1},
    "filter": {"cutoff": 9.0},
    "identification": {"window": 4.0},
    "modes": [
        {"name": "slow", "a0": [-5, -3], "a1": [-3, -2], "b0": [1, 3], "b1": [0.5, 1.5]},
        {"name": "mid", "a0": [-11, -9], "a1": [-5, -4], "b0": [5, 7], "b1": [2.5, 3.5]},
        {"name": "fast", "a0": [-17, -15], "a1": [-7, -6], "b0": [9, 11], "b1": [4.5, 5.5]},
    ],
}
N2M1_SIM = {
    "duration": 120.0,
    "sample_time": 0.001,
    "input_noise_std": 0.05477,
    "output_noise_std": 0.05477,
    "rho": {"amplitude": 1.0, "omega": 0.2},
    "input": {"amplitudes": [2, 2, 2, 2], "omegas": [7, 2.3, 0.7, 0.13]},
    "modes": [
        {"name": "slow", "a0": [-4, 0.6], "a1": [-2.5, 0.3], "b0": [2, 0.6], "b1": [1, 0.3]},
        {"name": "mid", "a0": [-10, 0.6], "a1": [-4.5, 0.3], "b0": [6, 0.6], "b1": [3, 0.3]},
        {"name": "fast", "a0": [-16, 0.6], "a1": [-6.5, 0.3], "b0": [10, 0.6], "b1": [5, 0.3]},
    ],
}


def schedule(
    duration: float, modes: list[str], rng: np.random.Generator, lo: float, hi: float
) -> list[dict[str, Any]]:
    """Irregular dwell times in [lo, hi], each switch to another mode."""
    out = [{"start": 0.0, "mode": modes[0]}]
    t, cur = 0.0, 0
    while True:
        t += float(rng.uniform(lo, hi))
        if t > duration - lo / 2:
            return out
        cur = (cur + 1 + int(rng.integers(len(modes) - 1))) % len(modes)
        out.append({"start": t, "mode": modes[cur]})


# beyond the systems (none tuned to): first order with three modes, second order with
# four, and bench/discretization.py's n = 4, m = 2 system at h = 5 ms, noise-free ("n4m2") and
# at input and output noise of standard deviation 0.001 ("n4m2n"; at 0.003 the causal reading
# itself is wrong on 8 % of the samples outside transients)
N1Q3 = {
    "model": {"n": 1, "m": 0},
    "filter": {"cutoff": 9.0},
    "identification": {"window": 3.0},
    "bound": {"method": "separable"},
    "modes": [
        {"name": "A", "a0": [-3, -2], "b0": [1, 2]},
        {"name": "B", "a0": [-7, -5], "b0": [3, 4]},
        {"name": "C", "a0": [-12, -9], "b0": [5, 6]},
    ],
}
N1Q3_SIM = {
    "modes": [
        {"name": "A", "a0": [-2.5, 0.3], "b0": [1.5, 0.3]},
        {"name": "B", "a0": [-6, 0.5], "b0": [3.5, 0.3]},
        {"name": "C", "a0": [-10.5, 1], "b0": [5.5, 0.3]},
    ]
}
N2Q4 = {
    "model": {"n": 2, "m": 0},
    "filter": {"cutoff": 9.0},
    "identification": {"window": 4.0},
    "bound": {"method": "separable"},
    "modes": [
        {
            "name": f"M{i}",
            "a0": [-3 - 5 * i, -1 - 5 * i],
            "a1": [-3 - i, -2 - i],
            "b0": [1 + 3 * i, 3 + 3 * i],
        }
        for i in range(4)
    ],
}
N2Q4_SIM = {
    "modes": [
        {"name": f"M{i}", "a0": [-2 - 5 * i, 0.6], "a1": [-2.5 - i, 0.3], "b0": [2 + 3 * i, 0.6]}
        for i in range(4)
    ]
}
BEYOND = {"n1q3": (120.0, 6.0, 15.0), "n2q4": (150.0, 8.0, 18.0), "n4m2": (200.0, 10.0, 25.0)}


def beyond(kind: str, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The systems beyond the issue's: the config and the [simulation] table of seed `seed`."""
    rng = np.random.default_rng(5000 + seed)
    sim: dict[str, Any] = {
        "sample_time": 0.001,
        "input_noise_std": 0.05477,
        "output_noise_std": 0.05477,
        "seed": seed,
        "rho": {"amplitude": 1.0, "omega": 0.15},
        "input": {"amplitudes": [2, 2, 2, 2], "omegas": [7, 2.3, 0.7, 0.13]},
    }
    if kind[:4] == "n1q3":
        doc, extra = copy.deepcopy(N1Q3), copy.deepcopy(N1Q3_SIM)
    elif kind[:4] == "n2q4":
        doc, extra = copy.deepcopy(N2Q4), copy.deepcopy(N2Q4_SIM)
    else:
        from discretization import FOURTH  # bench/discretization.py's n = 4 system

        doc = tomllib.loads(FOURTH)
        extra = doc.pop("simulation")
        extra.pop("schedule")
        extra.pop("seed")
        doc.pop("signals")
        noise = 0.001 if kind.startswith("n4m2n") else 0.0
        extra |= {"input_noise_std": noise, "output_noise_std": noise}
    sim |= extra
    duration, lo, hi = BEYOND[kind[:4]]
    sim["duration"] = duration
    if kind.endswith("j"):  # jittered stamps, 0.5 % dropped, gaps of 26 and 61 samples
        h = sim["sample_time"]
        sim |= {"jitter_std": 0.2 * h, "drop_fraction": 0.005}
        sim["gaps"] = [[0.3 * duration, 0.3 * duration + 26 * h]]
        sim["gaps"].append([0.65 * duration, 0.65 * duration + 61 * h])
    sim["schedule"] = schedule(duration, [m["name"] for m in doc["modes"]], rng, lo, hi)
    return doc, sim


def case(kind: str, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    if kind[:4] in BEYOND:
        return beyond(kind, seed)
    rng = np.random.default_rng(1000 + seed)
    if kind == "n2m1":
        doc = copy.deepcopy(N2M1)
        sim = copy.deepcopy(N2M1_SIM)
        sim["seed"] = seed
        sim["schedule"] = schedule(120.0, ["slow", "mid", "fast"], rng, 8.0, 18.0)
        return doc, sim
    paper = tomllib.loads((ROOT / "sample_logs" / "paper_example.toml").read_text())
    sim = dict(paper.pop("simulation"))
    paper.pop("observer", None)
    sim["seed"] = seed
    sim["duration"] = 200.0
    sim["output_noise_std"] = 0.05477
    sim["schedule"] = schedule(200.0, ["1", "2"], rng, 10.0, 25.0)
    if kind in ("jitter", "gapnear"):
        sim["jitter_std"] = 0.0002
        sim["drop_fraction"] = 0.005
    if kind == "jitter":
        sim["gaps"] = [[61.0, 61.026], [133.0, 133.061]]
    if kind == "gapnear":  # a gap of 26 or 61 ms within −2 … +2.5 s of every switch
        near = np.random.default_rng(5000 + seed)
        starts = [row["start"] for row in sim["schedule"]][1:]
        sim["gaps"] = []
        for k, t0 in enumerate(starts):  # loop over switches
            at = t0 + near.uniform(-2.0, 2.5)
            sim["gaps"].append([at, at + (0.026 if k % 2 == 0 else 0.061)])
    return paper, sim


DELTAS = {"paper": 2.0, "n2m1": 1.0, "jitter": 2.0, "gapnear": 2.0}  # δ where causal σ̂ is right
BEYOND_CASES = ("n1q3", "n2q4", "n4m2", "n4m2n")  # and each with "j": jittered, drops, gaps
DELTAS |= dict.fromkeys(BEYOND_CASES + tuple(c + "j" for c in BEYOND_CASES), None)  # separable


@dataclass(frozen=True)
class Simulated:
    """One simulated log analyzed as a user would (with its truth column), and what made it."""

    sim: dict[str, Any]  # the [simulation] table
    cols: dict[str, Any]  # the simulator's columns (t, u, y, sigma, theta_*, x*)
    sig: Signals
    cfg: Config
    a: Analysis


def simulated(
    kind: str, seed: int, disc: str | None = None, delta: float | None = None
) -> Simulated:
    """`case(kind, seed)` simulated, put on its grid and analyzed with the offline estimate
    (δ fixed: `delta`, else DELTAS[kind] where it has one; `disc` overrides the discretization)."""
    doc, sim = case(kind, seed)
    cols = simulate(spec_from_config(sim, doc["model"]["n"], doc["model"]["m"]))
    raw = RawLog("sim", "csv", cols["t"], cols["u"], cols["y"], truth=cols["sigma"])
    sig = to_grid(raw, None, None)
    doc = copy.deepcopy(doc)
    doc["signals"] = {"time": "t", "u": "u", "y": "y", "truth": "sigma"}
    if delta is not None or DELTAS[kind] is not None:
        doc["bound"] = {"method": "fixed", "delta": DELTAS[kind] if delta is None else delta}
    if disc:
        doc["filter"] = {**doc["filter"], "discretization": disc}
    cfg = parse_config(doc, Path(f"{kind}.toml"))
    return Simulated(sim, cols, sig, cfg, analyze(cfg, sig, offline=True))


def true_theta(s: Simulated) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true θ per grid sample (the simulator's row nearest to it), those rows, and the
    constant a-offset the simulator adds to the true a's (`a_delta`)."""
    cols, names, n = s.cols, s.cfg.names, s.cfg.n
    rows_f = np.interp(s.sig.t, cols["t"], np.arange(cols["t"].size))  # row index on the grid
    rows = np.clip(np.round(rows_f).astype(int), 0, cols["t"].size - 1)
    tt = np.column_stack([cols[f"theta_{p}"] for p in names])[rows]
    a_delta = np.zeros(len(names))
    a_delta[:n] = s.sim.get("a_delta", [0.0] * n)
    return tt, rows, a_delta


def run(kind: str, seed: int, disc: str | None, delta: float | None) -> dict[str, Any]:
    s = simulated(kind, seed, disc, delta)
    a = s.a
    assert a.offline is not None and a.offline_truth is not None and a.accuracy is not None
    tt, _, a_delta = true_theta(s)
    sw = a.offline_truth.switches
    seg_err = seg_err_ls = 0.0
    for seg in a.offline.segments:
        if seg.theta is None:
            continue
        true = tt[seg.start : seg.end].mean(axis=0) + a_delta
        seg_err = max(seg_err, float(np.max(np.abs(seg.theta - true))))
        ls = seg.theta if seg.theta_ls is None else seg.theta_ls
        seg_err_ls = max(seg_err_ls, float(np.max(np.abs(ls - true))))
    cover = [r.inside_interval for r in sw.matched]
    return {
        "causal_all": a.accuracy.accuracy_all,
        "causal_steady": a.accuracy.accuracy,
        "offline": a.offline_truth.accuracy,
        "mean_err": sw.mean_abs_error,
        "max_err": sw.max_abs_error,
        "missed": len(sw.missed),
        "invented": len(sw.invented),
        "switches": len(sw.matched) + len(sw.missed),
        "coverage": float(np.mean(cover)) if cover else float("nan"),
        "segment_theta_max_err": seg_err,
        "segment_theta_ls_max_err": seg_err_ls,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0, help="held-out seeds: start further on")
    ap.add_argument("--disc", default=None, help="override the discretization (default: config)")
    ap.add_argument(
        "--cases",
        default="paper,n2m1,jitter",
        help="also gapnear (a gap beside every switch) and n1q3, n2q4, n4m2, n4m2n, each with j",
    )
    args = ap.parse_args()
    over: dict[str, list[int]] = {}
    for kind in args.cases.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            r = run(kind, seed, args.disc, DELTAS[kind])
            if limits_missed(kind, r):
                over.setdefault(kind, []).append(seed)
            mean_err = r["mean_err"] if r["mean_err"] is not None else float("nan")
            max_err = r["max_err"] if r["max_err"] is not None else float("nan")
            print(
                f"{kind:<7s} seed {seed}: causal {r['causal_all']:.4f}"
                f" (steady {r['causal_steady']:.4f})"
                f"  offline {r['offline']:.4f}  switches {r['switches']:2d} "
                f"located err mean {mean_err:.3f} max {max_err:.3f} s"
                f"  in interval {r['coverage']:.2f}  missed {r['missed']} invented {r['invented']}"
                f"  segment θ max err {r['segment_theta_max_err']:.2f}"
                f" (least squares {r['segment_theta_ls_max_err']:.2f})"
            )

    for kind in args.cases.split(","):
        seeds = over.get(kind, [])
        print(f"{kind:<7s}: {len(seeds)} of {args.seeds} logs miss a limit of the issue {seeds}")


# the limits: location mean / max (s), σ_offline accuracy, segment θ (paper / n = 2)
LIMITS = {"paper": (0.15, 0.4, 0.99, 3.0), "jitter": (0.25, 0.5, 0.985, 3.0)}
LIMITS["gapnear"] = LIMITS["jitter"]  # beyond the issue: a gap beside every switch
LIMITS["n2m1"] = (0.15, 0.4, 0.99, 1.0)
for _c in BEYOND_CASES:  # beyond the issue: its n = 2 limits for n ≤ 2, the paper's for n = 4
    LIMITS[_c] = LIMITS["n2m1"] if _c[:2] in ("n1", "n2") else LIMITS["paper"]
    LIMITS[_c + "j"] = LIMITS["jitter"][:3] + LIMITS[_c][3:]


def limits_missed(kind: str, r: dict[str, Any]) -> list[str]:
    """Which of the issue's limits the log of `run` misses (empty: it meets them all)."""
    mean_max, max_max, acc_min, theta_max = LIMITS[kind]
    checks = {
        "mean location error": r["mean_err"] is None or r["mean_err"] > mean_max,
        "max location error": r["max_err"] is None or r["max_err"] > max_max,
        "accuracy": r["offline"] < acc_min,
        "missed or invented": r["missed"] > 0 or r["invented"] > 0,
        "segment theta": r["segment_theta_max_err"] > theta_max,
    }
    return [name for name, bad in checks.items() if bad]


if __name__ == "__main__":
    main()

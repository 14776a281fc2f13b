"""Which discretization of the state-variable filter identifies θ best? (method.md §2)

Simulates several systems (the paper's n = 3 example, an n = 2, m = 1 system, an n = 4, m = 2
system at h = 5 ms) at two output-noise levels each, and for each cut-off and discretization
prints the bias and RMS of θ̂ − θ over the valid windows that are T + ξ away from a switch, and
the mode accuracy. Not a test.

    python bench/discretization.py
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from slpv_cli.config import parse_config
from slpv_cli.pipeline import analyze
from slpv_cli.signal.grid import to_grid
from slpv_cli.sim.simulate import simulate, spec_from_config
from slpv_cli.types import RawLog

ROOT = Path(__file__).resolve().parent.parent
SECOND = """
[model]
n = 2
m = 1
[signals]
time = "t"
u = "u"
y = "y"
[filter]
cutoff = 9.0
[identification]
window = 4.0
[bound]
method = "separable"
[[modes]]
name = "A"
a0 = [-5, -3]
a1 = [-3, -2]
b0 = [1, 2]
b1 = [0.5, 1.5]
[[modes]]
name = "B"
a0 = [-11, -9]
a1 = [-5, -4]
b0 = [4, 5]
b1 = [2.5, 3.5]
[simulation]
duration = 60.0
sample_time = 0.001
seed = 7
input_noise_std = 0.05
output_noise_std = 0.01
[simulation.rho]
amplitude = 1.0
omega = 0.2
[simulation.input]
amplitudes = [2, 2, 2]
omegas = [7, 1.3, 0.3]
[[simulation.modes]]
name = "A"
a0 = [-4, 0.8]
a1 = [-2.5, 0.4]
b0 = [1.5, 0.4]
b1 = [1, 0.4]
[[simulation.modes]]
name = "B"
a0 = [-10, 0.8]
a1 = [-4.5, 0.4]
b0 = [4.5, 0.4]
b1 = [3, 0.4]
[[simulation.schedule]]
start = 0.0
mode = "A"
[[simulation.schedule]]
start = 20.0
mode = "B"
[[simulation.schedule]]
start = 40.0
mode = "A"
"""


FOURTH = """
[model]
n = 4
m = 2
[signals]
time = "t"
u = "u"
y = "y"
[filter]
cutoff = 12.0
[identification]
window = 6.0
[bound]
method = "separable"
[[modes]]
name = "slow"
a0 = [-3, -1]
a1 = [-9, -7]
a2 = [-10, -8]
a3 = [-5, -3]
b0 = [1, 3]
b1 = [0, 1]
b2 = [0, 0.5]
[[modes]]
name = "fast"
a0 = [-30, -20]
a1 = [-60, -45]
a2 = [-40, -30]
a3 = [-10, -8]
b0 = [20, 30]
b1 = [5, 8]
b2 = [1, 2]
[simulation]
duration = 60.0
sample_time = 0.005
seed = 3
[simulation.rho]
amplitude = 1.0
omega = 0.02
[simulation.input]
amplitudes = [2, 2, 2, 2, 2, 2]
omegas = [13, 7, 5, 3, 1.7, 0.5]
[[simulation.modes]]
name = "slow"
a0 = [-2, 0.5]
a1 = [-8, 0.5]
a2 = [-9, 0.5]
a3 = [-4, 0.5]
b0 = [2, 0.5]
b1 = [0.5, 0.2]
b2 = [0.25, 0.1]
[[simulation.modes]]
name = "fast"
a0 = [-25, 2]
a1 = [-52, 3]
a2 = [-35, 2]
a3 = [-9, 0.5]
b0 = [25, 2]
b1 = [6.5, 1]
b2 = [1.5, 0.3]
[[simulation.schedule]]
start = 0.0
mode = "slow"
[[simulation.schedule]]
start = 20.0
mode = "fast"
[[simulation.schedule]]
start = 40.0
mode = "slow"
"""


def run(doc: dict[str, Any], label: str, noise: float) -> None:
    sim = dict(doc["simulation"])
    sim["output_noise_std"] = noise
    n, m = doc["model"]["n"], doc["model"]["m"]
    cols = simulate(spec_from_config(sim, n, m))
    raw = RawLog("sim", "csv", cols["t"], cols["u"], cols["y"], truth=cols["sigma"])
    sig = to_grid(raw, None, None)
    base = parse_config({k: v for k, v in doc.items() if k != "simulation"}, Path(label))
    names = base.names
    truth = np.column_stack([cols[f"theta_{p}"] for p in names])
    sw = np.flatnonzero(cols["sigma"][1:] != cols["sigma"][:-1]) + 1
    for cutoff in (6.0, 9.0, 12.0):
        for disc in ("euler", "zoh", "foh"):
            # rebuild through the config parser: λ and ξ are resolved (and checked) there
            analysis = {k: v for k, v in doc.items() if k != "simulation"}
            analysis["filter"] = {"cutoff": cutoff, "discretization": disc}
            cfg = parse_config(analysis, Path(label))
            a = analyze(cfg, sig)
            settle = a.window_samples + a.transient_samples
            keep = a.ls.valid.copy()
            for s in sw:
                keep[s : s + settle] = False
            err = a.ls.theta[keep] - truth[keep]
            bias = np.mean(err, axis=0)
            rms = np.sqrt(np.mean(err**2, axis=0))
            acc = a.accuracy.accuracy if a.accuracy else float("nan")
            print(
                f"{label:<6s} noise {noise:<6g} wc {cutoff:4.0f} {disc:<5s} "
                f"max|bias| {np.max(np.abs(bias)):6.3f}  max rms {np.max(rms):6.3f}  "
                f"mean rms {np.mean(rms):6.3f}  accuracy {100 * acc:6.2f} %"
            )


def main() -> None:
    paper = tomllib.loads((ROOT / "sample_logs" / "paper_example.toml").read_text())
    paper["signals"] = {"time": "t", "u": "u", "y": "y"}
    paper["bound"] = {"method": "fixed", "delta": 2.0}
    second = tomllib.loads(SECOND)
    for noise in (0.01, 0.05477):
        run(paper, "paper", noise)
        run(second, "n2m1", noise)
    fourth = tomllib.loads(FOURTH)  # n = p = 4 at h = 5 ms: where ZOH's eq. (9) breaks down
    for noise in (0.0, 0.001):
        run(fourth, "n4m2", noise)


if __name__ == "__main__":
    main()

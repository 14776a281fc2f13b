"""Which discretization of the state-variable filter a log gets by default (`auto`).

Exact zero-order hold holds each sample over the next interval, so its filter states lag the
continuous ones by about h/2. When n < p, Y = yf_n is a filter state too: Y and Ψ share the lag
and eq. (5) still holds. When n = p, Y comes from eq. (9), Y = (y - Σ λ_i yf_i) / λp, which mixes
the undelayed sample y_k with the lagging states; the relative error this puts into Y is about
(h/2) λ_(p-1) / λ_p (for the Butterworth filter of order 3, h ωc). Exact first-order hold has no
such lag, but its states carry the current sample (x_k includes B1 y_k), so white output noise
enters Ψ and Y together and biases the least squares (errors in variables).

Measured (bench/discretization.py, bench/noise_defaults.py): at the paper's noise (variance
0.003 at 1 kHz) FOH misreads the paper's system at ωc = 6, 9, 12 rad/s (95 %, 97 %, 83 % right),
ZOH reads it right (≥ 99.9 %); noise-free, ZOH fails an n = p = 4 system at h = 5 ms (its lag
error 8 %), FOH reads it right. So `auto` takes ZOH unless n = p and ZOH's lag error exceeds
2 %, and then FOH.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

ZOH_LAG_LIMIT = 0.02  # relative error of Y in eq. (9) above which ZOH is not used


def zoh_lag_error(lambdas: F64, h: float) -> float:
    """(h/2) λ_(p-1) / λ_p: the relative error ZOH's half-sample lag puts into Y of eq. (9)."""
    lam = np.concatenate([[1.0], np.asarray(lambdas, dtype=np.float64)])
    p = lam.size - 1
    return float(0.5 * h * lam[p - 1] / lam[p])


def choose_discretization(lambdas: F64, h: float, n: int) -> tuple[str, str]:
    """(method, reason) for `filter.discretization = "auto"` (see the module docstring)."""
    p = len(lambdas)
    if n < p:
        return "zoh", f"auto: n = {n} < p = {p}, Y is a filter state and shares ZOH's lag"
    err = zoh_lag_error(lambdas, h)
    if err > ZOH_LAG_LIMIT:
        return "foh", (
            f"auto: ZOH's lag error in eq. (9), (h/2) λ{p - 1}/λ{p} = {err:.3g}, exceeds "
            f"{ZOH_LAG_LIMIT:g}"
        )
    return "zoh", (
        f"auto: ZOH's lag error in eq. (9), (h/2) λ{p - 1}/λ{p} = {err:.3g} ≤ {ZOH_LAG_LIMIT:g}"
        " (ZOH keeps the current output sample out of Ψ)"
    )

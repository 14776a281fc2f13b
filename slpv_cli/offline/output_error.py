"""Refining a located switch by output error: y against the two modes' simulated outputs.

The equation error of eq. (5) carries the output noise with gain ≈ 1/λp (eq. 9), and the
filter smooths the switch's onset, so near the switch its cost is flat. Around the first
estimate, y itself is compared with the response of the old mode's model before a candidate τ
and of the new mode's after it, each from a free initial state (the n free responses of the
model's output, anchored at the start of its part): the residual is the white output noise,
whose variance the log gives (ident/noise.py), so the interval is a likelihood-ratio interval:
the τ whose cost is within χ²₁(0.95) σ² of the minimum.

A switch whose onset is a jump J in y⁽ⁿ⁾ shows in y as J (t - s)ⁿ / n!; with white noise of
variance σ² at step h no method can place it much better than (n!² (2n+1) h σ² / J²)^(1/(2n+1)),
about 0.1–0.25 s on the paper's system at its noise: the interval says so.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.svf import filter_signal, first_order_hold
from slpv_cli.observer.realization import betas, companion
from slpv_cli.offline.freeresp import free_response_basis
from slpv_cli.offline.locate import CHI2_1_95, residual_split_costs

F64 = npt.NDArray[np.float64]


def model_response(theta: F64, n: int, m: int, u: F64, h: float) -> tuple[F64, F64] | None:
    """The model's output from zero state for the input u (exact first-order hold of u) and its
    n output free responses e_0ᵀ Ad^j e_l (unit peak); None when they do not stay finite."""
    A = companion(np.asarray(theta[:n], dtype=np.float64))
    model = first_order_hold(A, betas(np.asarray(theta, dtype=np.float64), n, m), h)
    out = filter_signal(u, model)[:, 0]
    free = free_response_basis(model, u.size)
    peak = np.max(np.abs(free), axis=0)
    if not (np.all(np.isfinite(out)) and np.all(np.isfinite(peak)) and np.all(peak <= 1e12)):
        return None
    free = free / np.where(peak > 0, peak, 1.0)
    return np.ascontiguousarray(out), np.ascontiguousarray(free)


def refine_switch(
    y: F64,
    u: F64,
    h: float,
    n: int,
    m: int,
    lo: int,
    hi: int,
    start: int,
    end: int,
    theta_old: F64,
    theta_new: F64,
    noise_var: float,
) -> tuple[int, int, int] | None:
    """(τ, interval lo, interval hi) for τ in [lo, hi], the parts being [start, τ) and [τ, end);
    None when a model's response does not stay finite."""
    old = model_response(theta_old, n, m, u[start:end], h)
    new = model_response(theta_new, n, m, u[start:end], h)
    if old is None or new is None:
        return None
    seg = y[start:end]
    left, right = residual_split_costs(
        seg - old[0], seg - new[0], old[1], new[1], lo - start, hi - start
    )
    cost = left + right
    best = int(np.argmin(cost))
    dof = max(1, end - start - 2 * n)
    var = max(noise_var, float(cost[best]) / dof, 1e-30)
    ok = cost - cost[best] <= CHI2_1_95 * var
    out_l = np.flatnonzero(~ok[:best])
    out_r = np.flatnonzero(~ok[best:])
    a = int(out_l[-1]) + 1 if out_l.size else 0
    b = best + int(out_r[0]) - 1 if out_r.size else cost.size - 1
    return lo + best, lo + a, lo + b

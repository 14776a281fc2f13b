"""θ beside a switch held in its mode's box.

The method assumes θ(ρ(t)) ∈ Ωσ while mode σ is active (Definition 1, eq. (3)). A side's least
squares beside a switch (refit.py) errs most along the directions its few seconds of data
excite poorly (on the paper's system a0, a2 and b0 together), and extrapolated to the switch
with its drift it can land far outside Ωσ; the likelihood of y then places the switch where the
wrong model fits best (measured: a switch 0.9 s early with the old side's θ at the switch 4
outside its box in a0, a2 and b0). The side is moved to the point of the box nearest in the
fit's own metric (the Σ⁻¹-projection of θ at the switch), its drift kept. Measured on the 70
logs of bench/offline_accuracy.py (README): logs over one of the issue's limits 13 → 7.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from slpv_cli.offline.refit import SegmentFit

F64 = npt.NDArray[np.float64]

Box = tuple[F64, F64]  # (lo, hi) of one mode, (r,) each

# how far beyond its box, in parts of each parameter's interval width, a fit may lie before the
# box is doubted: the segments' warning (box_prior.py) and the sides' hold (estimate.py)
OUTSIDE_WIDTH = 0.25


def widths_outside(theta: F64, lo: F64, hi: F64) -> F64:
    """How far each parameter of θ lies beyond [lo, hi], in parts of the interval's width
    (≤ 0 inside)."""
    width = np.maximum(hi - lo, np.finfo(float).tiny)
    return np.asarray(np.maximum(lo - theta, theta - hi) / width, dtype=np.float64)


def box_projection(theta: F64, P: F64, lo: F64, hi: F64) -> F64:
    """argmin over lo ≤ x ≤ hi of (x − θ)ᵀ P (x − θ), P positive definite: the primal
    active-set method (Nocedal & Wright, Algorithm 16.3, with bounds), which ends in at most a
    few steps per coordinate; a loop over the r parameters, not over samples."""
    r = theta.size
    x = np.clip(theta, lo, hi)
    at = np.where(theta < lo, -1, np.where(theta > hi, 1, 0))  # −1 / +1: held at lo / hi
    scale = 1.0 + float(np.max(np.abs(theta)))
    for _ in range(8 * r + 8):  # a few active-set steps per coordinate
        g = P @ (x - theta)
        free = at == 0
        p = np.zeros(r)
        if free.any():
            p[free] = np.linalg.solve(P[np.ix_(free, free)], -g[free])
        if np.max(np.abs(p)) <= 1e-13 * scale:  # the minimum with these bounds held
            lam = np.where(at == -1, g, np.where(at == 1, -g, np.inf))
            j = int(np.argmin(lam))
            if lam[j] >= -1e-12 * (1.0 + float(np.max(np.abs(g)))):
                break  # every held bound pushes outwards: the optimum
            at[j] = 0  # release the bound that pulls inwards most
            continue
        alpha, block = 1.0, -1
        for i in np.flatnonzero(free & (p != 0.0)).tolist():  # the nearest bound on the way
            room = (hi[i] - x[i]) / p[i] if p[i] > 0 else (lo[i] - x[i]) / p[i]
            if room < alpha:
                alpha, block = max(room, 0.0), i
        x = x + alpha * p
        if block >= 0:
            at[block] = 1 if p[block] > 0 else -1
            x[block] = hi[block] if p[block] > 0 else lo[block]
    return np.clip(x, lo, hi)


def into_box(fit: SegmentFit, k: float, box: Box | None) -> Callable[[F64], F64]:
    """θ(·) of `fit` shifted so that θ(k) lies in `box`: by the Σ⁻¹-projection of θ(k), Σ the
    covariance of θ(k) up to its scale (the fit's normal matrix); unchanged without a box,
    inside it, or without the normal matrix."""
    if box is None or fit.normal is None:
        return fit.at
    lo, hi = box
    th = fit.at(np.array([float(k)]))[0]
    if np.all(th >= lo) and np.all(th <= hi):
        return fit.at
    r = th.size
    if fit.coef is None:
        L = np.eye(r)
    else:  # θ(k) = Σ_j coef_j τ^j: its rows of the coefficients' covariance
        tau = (k - (fit.centre or 0.0)) / fit.half
        L = np.kron(tau ** np.arange(fit.coef.shape[0])[None, :], np.eye(r))
    try:
        cov = L @ np.linalg.solve(fit.normal, L.T)
        P = np.linalg.inv(0.5 * (cov + cov.T))
        P = 0.5 * (P + P.T)
        np.linalg.cholesky(P)  # positive definite (a bias-compensated normal matrix may not be)
    except np.linalg.LinAlgError:
        return fit.at
    shift = box_projection(th, P, lo, hi) - th

    def at(kk: F64) -> F64:
        return np.asarray(fit.at(kk) + shift[None, :], dtype=np.float64)

    return at

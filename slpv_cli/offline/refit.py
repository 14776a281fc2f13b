"""θ per segment: eq. (5) fitted by least squares on all the samples between two located
switches, with the filter's free responses (freeresp.py) anchored at the start of every gap-free
piece of the segment, so neither the previous mode nor a gap leaks into θ; optionally with a
linear drift of θ over the segment.

The nuisance coefficients are eliminated piece by piece (Schur complement), so the normal
matrix of θ is r × r whatever the segment's length. Standard errors: σ̂² κ (Ψᵀ P Ψ)⁻¹, with κ the
residuals' long-run variance factor (the residuals are filtered noise, not white).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.offline.locate import long_run_factor

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SegmentFit:
    theta: F64  # (r,) the segment's average θ
    stderr: F64  # (r,)
    samples: int
    slope: F64 | None = None  # (r,) dθ/dt per sample, with `trend`
    centre: float | None = None  # the sample θ refers to, with `trend`


def refit_segment(
    Z: F64,
    g: F64,
    spans: list[tuple[int, int]],
    max_lag: int,
    trend: bool = False,
    noise: tuple[F64, F64] | None = None,
) -> SegmentFit | None:
    """θ over the gap-free spans [a, b) of a segment (Z = [Ψ, Y]); None when the spans hold too
    few samples or do not excite every regressor.

    With `trend`, θ(t) = θ̄ + θ' (t - t̄) (t̄ the mean time of the samples used): the parameters
    of an LPV system drift with ρ along a segment, and a constant θ fitted to a drifting one can
    land far outside the range it drifted over (measured: a2 off by 8 on a 20 s segment of the
    paper's system, noise-free); θ̄ is then the segment's average θ."""
    r = Z.shape[1] - 1
    p = g.shape[1]
    total = sum(b - a for a, b in spans)
    q = 2 * r if trend else r
    if total < 4 * (q + p):
        return None
    idx = np.concatenate([np.arange(a, b) for a, b in spans]).astype(np.float64)
    centre = float(idx.mean())
    half = max(1.0, float(np.max(np.abs(idx - centre))))
    N_th = np.zeros((q, q))
    rhs = np.zeros(q)
    if noise is not None:  # bias compensation (ident/noise.py): the noise's share of the Gram
        S_pp, s_py = noise
        tau_all = (idx - centre) / half
        w = [float(idx.size), float(tau_all.sum()), float((tau_all**2).sum())]
        if trend:
            N_th -= np.block([[w[0] * S_pp, w[1] * S_pp], [w[1] * S_pp, w[2] * S_pp]])
            rhs -= np.concatenate([w[0] * s_py, w[1] * s_py])
        else:
            N_th -= w[0] * S_pp
            rhs -= w[0] * s_py
    parts = []
    for a, b in spans:  # loop over pieces of a segment, not samples
        z = Z[a:b]
        if trend:
            tau = ((np.arange(a, b) - centre) / half)[:, None]
            X = np.column_stack([z[:, :r], z[:, :r] * tau, z[:, r]])
        else:
            X = z
        k = min(b - a, g.shape[0])  # the free responses have decayed beyond g's length
        gl = g[:k]
        Ggg = gl.T @ gl
        C = gl.T @ X[:k]  # (p, q+1)
        S = X.T @ X
        try:
            Ginv_C = np.linalg.solve(Ggg + 1e-12 * np.trace(Ggg) * np.eye(p), C)
        except np.linalg.LinAlgError:
            return None
        red = S - C.T @ Ginv_C  # the Gram with the free responses projected out
        N_th += red[:q, :q]
        rhs += red[:q, q]
        parts.append((X, gl, Ginv_C))
    try:
        coef = np.linalg.solve(N_th, rhs)
        cov = np.linalg.inv(N_th)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(coef)):
        return None
    res = []
    for X, gl, Ginv_C in parts:
        c_free = Ginv_C[:, q] - Ginv_C[:, :q] @ coef
        e_part = X[:, q] - X[:, :q] @ coef
        e_part[: gl.shape[0]] -= gl @ c_free
        res.append(e_part)
    e = np.concatenate(res)
    dof = max(1, e.size - q - p * len(spans))
    var = float(e @ e) / dof
    kappa = long_run_factor(e, max_lag)
    stderr = np.sqrt(np.maximum(np.diag(cov)[:r], 0.0) * var * kappa)
    slope = coef[r:] / half if trend else None
    return SegmentFit(
        theta=coef[:r],
        stderr=stderr,
        samples=int(e.size),
        slope=slope,
        centre=centre if trend else None,
    )

"""θ per segment: eq. (5) fitted by least squares on all the samples between two located
switches, with the filter's free responses (freeresp.py) anchored at the start of every gap-free
piece of the segment, so neither the previous mode nor a gap leaks into θ.

The nuisance coefficients are eliminated piece by piece (Schur complement), so the normal
matrix of θ is r × r whatever the segment's length. Standard errors: σ̂² κ (Ψᵀ P Ψ)⁻¹, with κ the
residuals' long-run variance factor (the residuals are filtered noise, not white).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.noise import RegressorNoise
from slpv_cli.offline.locate import long_run_factor

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SegmentFit:
    theta: F64  # (r,)
    stderr: F64  # (r,)
    samples: int


def refit_segment(
    Z: F64,
    g: F64,
    spans: list[tuple[int, int]],
    max_lag: int,
    noise: RegressorNoise | None = None,
) -> SegmentFit | None:
    """One θ over the gap-free spans [a, b) of a segment (Z = [Ψ, Y]); None when the spans hold
    too few samples or do not excite every regressor. With `noise`, its covariances are removed
    from the normal equations (bias-compensated least squares, ident/noise.py)."""
    r = Z.shape[1] - 1
    p = g.shape[1]
    total = sum(b - a for a, b in spans)
    if total < 4 * (r + p):
        return None
    N_th = np.zeros((r, r))
    rhs = np.zeros(r)
    parts = []
    for a, b in spans:  # loop over pieces of a segment, not samples
        z = Z[a:b]
        k = min(b - a, g.shape[0])  # the free responses have decayed beyond g's length
        gl = g[:k]
        Ggg = gl.T @ gl
        C = gl.T @ z[:k]  # (p, r+1)
        S = z.T @ z
        try:
            Ginv_C = np.linalg.solve(Ggg + 1e-12 * np.trace(Ggg) * np.eye(p), C)
        except np.linalg.LinAlgError:
            return None
        red = S - C.T @ Ginv_C  # Z's Gram with the free responses projected out
        N_th += red[:r, :r]
        rhs += red[:r, r]
        parts.append((a, b, gl, Ginv_C))
    if noise is not None:
        N_th = N_th - total * noise.psi_psi
        rhs = rhs - total * noise.psi_y
        if np.linalg.eigvalsh(N_th)[0] <= 0:
            return None
    try:
        theta = np.linalg.solve(N_th, rhs)
        cov = np.linalg.inv(N_th)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(theta)):
        return None
    res = []
    for a, b, gl, Ginv_C in parts:
        z = Z[a:b]
        coef = Ginv_C[:, r] - Ginv_C[:, :r] @ theta
        e_part = z[:, r] - z[:, :r] @ theta
        e_part[: gl.shape[0]] -= gl @ coef
        res.append(e_part)
    e = np.concatenate(res)
    dof = max(1, e.size - r - p * len(spans))
    var = float(e @ e) / dof
    kappa = long_run_factor(e, max_lag)
    stderr = np.sqrt(np.maximum(np.diag(cov), 0.0) * var * kappa)
    return SegmentFit(theta=theta, stderr=stderr, samples=int(e.size))

"""Measurement noise and the bias it puts into the windowed least squares (method.md §2–3).

White measurement noise on y reaches both sides of eq. (5): Y carries it with gain ≈ 1/λp (from
eq. 9 when n = p) and Ψ carries it through the filter, so Σ Ψ Ψᵀ / W overstates Υ by the noise's
covariance and Σ Ψ Y / W is shifted by their cross-covariance — the least squares is biased
(errors in variables). For white noise of variance σ² through the known discrete filter both are
exact stationary covariances, so the bias is removed by subtracting them (bias-compensated least
squares):

    θ̂ = (Υ/W − Σ_ΨΨ)⁻¹ (Σ Ψ Y / W − Σ_ΨY).

The noise variances are estimated from the log itself: the k-th difference of white noise has
variance C(2k, k) σ², while a signal sampled well above its band contributes (ωh)^k of its
amplitude. The estimate is robust (median absolute deviation), so a few spikes or switches do not
inflate it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from slpv_cli.ident.svf import DiscreteFilter
from slpv_cli.ident.windowed_ls import sliding_clean

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

DIFF_ORDER = 3  # Δ³ of white noise has variance 20 σ²
MAD_TO_STD = 1.482602218505602  # 1 / Φ⁻¹(3/4)


def noise_variance(x: F64, missing: B8 | None = None, order: int = DIFF_ORDER) -> float:
    """σ² of white noise on x from its `order`-th differences (robust: MAD); differences that
    touch a missing sample are left out."""
    d = np.diff(np.asarray(x, dtype=np.float64), n=order)
    keep = np.isfinite(d)
    if missing is not None and missing.any():
        keep &= sliding_clean(missing, order + 1)[order:]  # d[i] reads x[i … i + order]
    d = d[keep]  # in place from here: an 8-hour log's differences are 230 MB each
    if d.size < 16:
        return 0.0
    d -= np.median(d)
    np.abs(d, out=d)
    mad = float(np.median(d, overwrite_input=True))
    return (MAD_TO_STD * mad) ** 2 / math.comb(2 * order, order)


@dataclass(frozen=True)
class RegressorNoise:
    """Stationary noise covariances of Ψ (r × r) and of Ψ with Y (r,), to subtract per window."""

    psi_psi: F64
    psi_y: F64
    var_y: float
    var_u: float


def _state_cov(filt: DiscreteFilter, var: float) -> tuple[F64, F64]:
    """(Cov x_k, B1) for x_{k+1} = Ad x_k + B0 w_k + B1 w_{k+1} driven by white w of variance var.

    x_k = z_k + B1 w_k with z_{k+1} = Ad z_k + (Ad B1 + B0) w_k, z_k independent of w_k."""
    g = filt.Ad @ filt.B1 + filt.B0
    P = scipy.linalg.solve_discrete_lyapunov(filt.Ad, var * np.outer(g, g))
    return P + var * np.outer(filt.B1, filt.B1), P


def regressor_noise(
    filt: DiscreteFilter, lambdas: F64, n: int, m: int, var_y: float, var_u: float
) -> RegressorNoise:
    """Σ_ΨΨ and Σ_ΨY for white noise of variance var_y on y and var_u on u (eqs. 5, 9)."""
    p = len(lambdas)
    r = n + m + 1
    cov_y, P_y = _state_cov(filt, var_y)
    cov_u, _ = _state_cov(filt, var_u)
    psi_psi = np.zeros((r, r))
    psi_psi[:n, :n] = cov_y[:n, :n]
    psi_psi[n:, n:] = cov_u[: m + 1, : m + 1]
    psi_y = np.zeros(r)
    if n < p:
        psi_y[:n] = cov_y[:n, n]
    else:  # Y = c0 y + cᵀ x (eq. 9): c0 = 1/λp, c = -[1, λ1 … λ_{p-1}] / λp
        lam = np.concatenate([[1.0], lambdas])
        c0 = 1.0 / lam[p]
        c = -lam[:p] / lam[p]
        B1 = filt.B1
        psi_y[:n] = (P_y @ c + var_y * B1 * (c0 + c @ B1))[:n]
    return RegressorNoise(psi_psi=psi_psi, psi_y=psi_y, var_y=var_y, var_u=var_u)

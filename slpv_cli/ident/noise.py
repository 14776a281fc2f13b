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
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from slpv_cli.ident.svf import DiscreteFilter
from slpv_cli.ident.windowed_ls import sliding_clean
from slpv_cli.signal import blockwise as bw
from slpv_cli.spill import release

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

DIFF_ORDER = 3  # Δ³ of white noise has variance 20 σ²
KAPPA_SAMPLES = 1 << 20  # noise_kappa reads at most this many samples,
KAPPA_BLOCK = 1 << 12  # in blocks of this many, spread over the log
DIFF_BLOCK = 1 << 18  # noise_variance's differences are made this many at a time
SELECT_SAMPLES = 1 << 20  # longer: its medians selected by blocks (bounded memory)
MAD_TO_STD = 1.482602218505602  # 1 / Φ⁻¹(3/4)


def _differences(x: F64, missing: B8 | None, order: int) -> tuple[F64, B8]:
    """x's `order`-th differences, and which of them touch no missing sample and are finite."""
    d = np.diff(np.asarray(x, dtype=np.float64), n=order)
    keep = np.isfinite(d)
    if missing is not None and missing.any():
        keep &= sliding_clean(missing, order + 1)[order:]  # d[i] reads x[i … i + order]
    return d, keep


def _kept_blocks(x: F64, missing: B8 | None, order: int) -> Iterator[F64]:
    """`_differences` of x where kept, block by block (DIFF_BLOCK differences at a time)."""
    n = max(0, x.size - order)
    for k0 in range(0, n, DIFF_BLOCK):  # blocks of the log, not samples
        k1 = min(n, k0 + DIFF_BLOCK) + order  # d[i] reads x[i … i + order]
        d, keep = _differences(x[k0:k1], None if missing is None else missing[k0:k1], order)
        yield d[keep]


def _kept_differences(x: F64, missing: B8 | None, order: int) -> F64:
    """`_differences` of x where kept, made block by block into one array."""
    parts = list(_kept_blocks(x, missing, order))
    return np.concatenate(parts) if parts else np.zeros(0)


def _robust_variance(d: F64) -> float:
    """The variance of d from its median absolute deviation; d is overwritten."""
    d -= np.median(d)
    np.abs(d, out=d)
    return (MAD_TO_STD * float(np.median(d, overwrite_input=True))) ** 2


def _robust_variance_by_blocks(
    blocks: Callable[[], Iterator[F64]], n: int, after_block: Callable[[], None] | None = None
) -> float:
    """`_robust_variance` of the n values `blocks()` yields, by exact selections over them (a
    block in memory, not the values' array and np.median's copy of it: 460 MB on 8 hours)."""
    centre = bw.median(blocks, n, after_block)
    mad = bw.median(lambda: (np.abs(d - centre) for d in blocks()), n, after_block)
    return (MAD_TO_STD * mad) ** 2


def noise_variance(x: F64, missing: B8 | None = None, order: int = DIFF_ORDER) -> float:
    """σ² of white noise on x from its `order`-th differences (robust: MAD); differences that
    touch a missing sample are left out. Beyond SELECT_SAMPLES the medians are selected over
    blocks of differences made afresh on each pass (the same value)."""
    x = np.asarray(x, dtype=np.float64)
    if x.size > SELECT_SAMPLES:
        n = 0
        sources = (x,) if missing is None else (x, missing)
        for d in _kept_blocks(x, missing, order):
            n += int(d.size)
            release(*sources)  # a spilled x: a block's pages at a time
        if n < 16:
            return 0.0
        blocks = lambda: _kept_blocks(x, missing, order)  # noqa: E731
        variance = _robust_variance_by_blocks(blocks, n, lambda: release(*sources))
        return variance / math.comb(2 * order, order)
    d = _kept_differences(x, missing, order)
    if d.size < 16:
        return 0.0
    return _robust_variance(d) / math.comb(2 * order, order)


def _spread_differences(x: F64, missing: B8 | None, order: int) -> tuple[F64, B8]:
    """`_differences` of x, or of KAPPA_SAMPLES of it in blocks spread evenly over a longer x
    (a few MB whatever the log's length); no consecutive pair spans two blocks."""
    if x.size <= KAPPA_SAMPLES:
        return _differences(x, missing, order)
    starts = np.linspace(0, x.size - KAPPA_BLOCK, KAPPA_SAMPLES // KAPPA_BLOCK).astype(int)
    ds, keeps = [], []
    for a in starts.tolist():  # a few hundred blocks, not samples
        b = a + KAPPA_BLOCK
        d, keep = _differences(x[a:b], None if missing is None else missing[a:b], order)
        keep[-1] = False  # its pair with the next block's first is not consecutive
        ds.append(d)
        keeps.append(keep)
    return np.concatenate(ds), np.concatenate(keeps)


def noise_kappa(x: F64, missing: B8 | None = None, order: int = DIFF_ORDER) -> float:
    """κ ≥ 1: how much a white-noise likelihood with `noise_variance` overstates the evidence
    of x's noise — the ratio of the noise's long-run variance γ₀ + 2γ₁ to that estimate.

    A log put on the grid by interpolating jittered stamps (or resampled before it was logged)
    averages neighbouring samples' noise: each grid sample's variance γ₀ is lower and
    neighbours are correlated (γ₁ > 0), while the slow content the models fit keeps the raw
    noise's density. Under an MA(1) model of the noise, the variances of d = Δᵏx and of
    d_i ± d_{i+1} (robust, as `noise_variance`) give γ₀ and γ₁: var d = γ₀ S₀ + 2γ₁ S₁ and
    cov(d_i, d_{i+1}) = γ₀ S₁ + γ₁ (S₀ + S₂), S_j = Σ c_a c_{a+j} over Δᵏ's coefficients.
    White noise gives κ ≈ 1 (never below: the estimate's scatter is not read as evidence);
    a log of the paper's system with 0.2 ms stamp jitter at 1 kHz ≈ 1.7."""
    d, keep = _spread_differences(np.asarray(x, dtype=np.float64), missing, order)
    pair = keep[:-1] & keep[1:]
    if np.count_nonzero(pair) < 16:
        return 1.0
    v0 = _robust_variance(d[keep])
    v_sum = _robust_variance((d[:-1] + d[1:])[pair])
    v_dif = _robust_variance((d[:-1] - d[1:])[pair])
    c = np.array([(-1.0) ** (order - a) * math.comb(order, a) for a in range(order + 1)])
    s0, s1 = float(c @ c), float(c[:-1] @ c[1:])
    s2 = float(c[:-2] @ c[2:]) if order >= 2 else 0.0
    g0, g1 = np.linalg.solve([[s0, 2.0 * s1], [s1, s0 + s2]], [v0, (v_sum - v_dif) / 4.0])
    g1 = min(max(float(g1), -0.5 * float(g0)), 0.5 * float(g0))
    white = v0 / math.comb(2 * order, order)
    return max(1.0, (float(g0) + 2.0 * g1) / white) if white > 0 else 1.0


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

"""Locating a switch inside its bracket: the two modes' models fitted on either side of every
candidate instant, with the filter's memory modelled (freeresp.py).

For a candidate τ, the left span [τ - L_l, τ) and the right span [τ, τ + L_r) each get their own
least-squares fit of eq. (5), θ and the p free-response coefficients anchored at the span's start,
so what the filter carries across τ (the old mode's data, a gap) is absorbed and not read as the
new mode. The cost RSS_l(τ) + RSS_r(τ) is smallest where neither span mixes two modes; every
candidate is evaluated at once (sliding sums and FFT correlations), never in a loop over τ.

The interval is the set of τ whose cost is within χ²₁(0.95) · σ̂² · κ of the minimum, σ̂² the
residual variance at the minimum and κ the residuals' long-run variance factor (they are
filtered noise, not white).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.signal

F64 = npt.NDArray[np.float64]

CHI2_1_95 = 3.841458820694124


def _projected(e2: F64, c: F64, G: F64) -> F64:
    """Σ e² - cᵀ G⁻¹ c for every candidate: the residual left after the free responses."""
    p = G.shape[-1]
    d = 1.0 / np.sqrt(np.maximum(np.einsum("kii->ki", G), 1e-300))
    Gn = G * d[:, :, None] * d[:, None, :] + 1e-12 * np.eye(p)
    sol = np.linalg.solve(Gn, (c * d)[..., None])[..., 0] * d
    return np.asarray(e2 - np.einsum("ki,ki->k", c, sol), dtype=np.float64)


def residual_split_costs(
    e_old: F64, e_new: F64, g_left: F64, g_right: F64, first: int, last: int
) -> tuple[F64, F64]:
    """For every split i in [first, last] of a span of M samples: Σ e_old² over [0, i) with the
    free responses g_left (anchored at 0) projected out, and Σ e_new² over [i, M) with g_right
    anchored at i projected out."""
    M = e_old.size
    p_l, p_r = g_left.shape[1], g_right.shape[1]
    gl = np.zeros((M, p_l))
    gl[: min(M, g_left.shape[0])] = g_left[:M]
    gr = np.zeros((M, p_r))
    gr[: min(M, g_right.shape[0])] = g_right[:M]
    i = np.arange(first, last + 1)
    c2_old = np.concatenate([[0.0], np.cumsum(e_old**2)])
    c2_new = np.concatenate([[0.0], np.cumsum(e_new**2)])
    cge = np.concatenate([np.zeros((1, p_l)), np.cumsum(gl * e_old[:, None], axis=0)])
    cgg_l = np.concatenate([np.zeros((1, p_l, p_l)), np.cumsum(gl[:, :, None] * gl[:, None, :], 0)])
    cgg_r = np.concatenate([np.zeros((1, p_r, p_r)), np.cumsum(gr[:, :, None] * gr[:, None, :], 0)])
    left = _projected(c2_old[i], cge[i], cgg_l[i])
    padded = np.concatenate([e_new, np.zeros(M)])
    corr = scipy.signal.fftconvolve(padded[None, :], gr.T[:, ::-1], mode="valid", axes=1)
    right = _projected(c2_new[M] - c2_new[i], corr[:, i].T, cgg_r[M - i])
    return left, right


def split_costs(
    Z: F64, g: F64, start: int, lo: int, hi: int, end: int, theta_old: F64, theta_new: F64
) -> tuple[F64, F64, F64]:
    """Equation error (eq. 5): for every split τ in [lo, hi] of [start, end), the residual sums
    of squares with the old mode's θ on [start, τ) (the filter's free responses anchored at
    start) and the new mode's θ on [τ, end) (anchored at τ: what the filter carries across τ).
    Returns (left, right, taus)."""
    seg = Z[start:end]
    r = Z.shape[1] - 1
    e_old = seg[:, r] - seg[:, :r] @ theta_old
    e_new = seg[:, r] - seg[:, :r] @ theta_new
    left, right = residual_split_costs(e_old, e_new, g, g, lo - start, hi - start)
    return left, right, np.arange(lo, hi + 1).astype(np.float64)


def _fit_rss(S: F64, C: F64, Ggg: F64) -> tuple[F64, F64]:
    """Least squares of Y on [Ψ, g] for every candidate from its Gram blocks: S (K, r+1, r+1) of
    Z = [Ψ, Y], C (K, p, r+1) of the free responses with Z, Ggg (K, p, p). Returns (rss, θ)."""
    r = S.shape[1] - 1
    p = C.shape[1]
    K = S.shape[0]
    G = np.empty((K, r + p, r + p))
    G[:, :r, :r] = S[:, :r, :r]
    G[:, :r, r:] = np.swapaxes(C[:, :, :r], 1, 2)
    G[:, r:, :r] = C[:, :, :r]
    G[:, r:, r:] = Ggg
    rhs = np.concatenate([S[:, :r, r], C[:, :, r]], axis=1)
    d = 1.0 / np.sqrt(np.maximum(np.einsum("kii->ki", G), 1e-300))
    Gn = G * d[:, :, None] * d[:, None, :] + 1e-12 * np.eye(r + p)
    sol = np.linalg.solve(Gn, (rhs * d)[..., None])[..., 0] * d
    rss = S[:, r, r] - np.einsum("ki,ki->k", rhs, sol)
    return np.asarray(rss, dtype=np.float64), np.asarray(sol[:, :r], dtype=np.float64)


def free_split_costs(
    Z: F64, g: F64, start: int, lo: int, hi: int, end: int
) -> tuple[F64, F64, F64, F64]:
    """For every split τ in [lo, hi] of [start, end): eq. (5) fitted freely (θ and the free
    responses) on [start, τ) and on [τ, end) — the change-point likelihood, which needs no prior
    θ of either mode. Returns (cost, θ_left, θ_right, taus)."""
    seg = np.ascontiguousarray(Z[start:end])
    M = seg.shape[0]
    r = Z.shape[1] - 1
    p = g.shape[1]
    gl = np.zeros((M, p))
    k = min(M, g.shape[0])
    gl[:k] = g[:k]
    i = np.arange(lo, hi + 1) - start
    cs = np.concatenate(
        [np.zeros((1, r + 1, r + 1)), np.cumsum(seg[:, :, None] * seg[:, None, :], 0)]
    )
    cg = np.concatenate([np.zeros((1, p, r + 1)), np.cumsum(gl[:, :, None] * seg[:, None, :], 0)])
    cgg = np.concatenate([np.zeros((1, p, p)), np.cumsum(gl[:, :, None] * gl[:, None, :], 0)])
    padded = np.concatenate([seg, np.zeros((M, r + 1))])
    corr = scipy.signal.fftconvolve(padded[None, :, :], gl.T[:, ::-1, None], mode="valid", axes=1)
    left, th_l = _fit_rss(cs[i], cg[i], cgg[i])
    right, th_r = _fit_rss(cs[M] - cs[i], np.moveaxis(corr[:, i, :], 0, 1), cgg[M - i])
    return left + right, th_l, th_r, np.arange(lo, hi + 1).astype(np.float64)


def long_run_factor(e: F64, max_lag: int) -> float:
    """κ = 1 + 2 Σ_{l=1}^{L} (1 - l/(L+1)) ρ(l) (Bartlett weights), at least 1."""
    e = e - e.mean()
    n = e.size
    if n < 4:
        return 1.0
    L = int(min(max_lag, n // 4))
    spec = np.fft.rfft(e, 2 * n)
    acov = np.fft.irfft(spec * np.conj(spec))[: L + 1] / n
    if acov[0] <= 0:
        return 1.0
    rho = acov[1:] / acov[0]
    w = 1.0 - np.arange(1, L + 1) / (L + 1)
    return float(max(1.0, 1.0 + 2.0 * np.sum(w * rho)))


@dataclass(frozen=True)
class Located:
    index: int  # first sample of the new mode
    lo: int  # interval, samples (inclusive)
    hi: int
    method: str  # "fit" | "bracket"


def locate_switch(
    Z: F64,
    g: F64,
    lo: int,
    hi: int,
    left_limit: int,
    right_limit: int,
    width: int,
    min_len: int,
    max_lag: int,
    theta_old: F64,
    theta_new: F64,
) -> Located:
    """The switch in [lo, hi] (candidate first samples of the new mode): the split of the span
    [lo - W, hi + W) (kept inside [left_limit, right_limit)) where the old mode's model before
    and the new mode's after leave the smallest residual, with its interval."""
    lo = max(lo, left_limit + min_len)
    hi = min(hi, right_limit - min_len)
    if hi < lo:
        mid = (lo + hi) // 2
        return Located(mid, min(lo, hi), max(lo, hi), "bracket")
    start = max(left_limit, lo - width)
    end = min(right_limit, hi + width)
    left, right, taus = split_costs(Z, g, start, lo, hi, end, theta_old, theta_new)
    cost = left + right
    best = int(np.argmin(cost))
    r = Z.shape[1] - 1
    p = g.shape[1]
    dof = max(1, end - start - 2 * (r + p))
    var = float(cost[best]) / dof
    # the residuals are filtered noise: scale by their long-run variance factor, measured on the
    # residual over the left part (the same noise)
    e = _residual(Z, g, start, int(taus[best]), theta_old)
    kappa = long_run_factor(e, max_lag) if e.size > 8 else 1.0
    ok = cost - cost[best] <= CHI2_1_95 * var * kappa
    out_l = np.flatnonzero(~ok[:best])
    out_r = np.flatnonzero(~ok[best:])
    a = int(out_l[-1]) + 1 if out_l.size else 0
    b = best + int(out_r[0]) - 1 if out_r.size else cost.size - 1
    return Located(int(taus[best]), int(taus[a]), int(taus[b]), "fit")


def _residual(Z: F64, g: F64, start: int, end: int, theta: F64) -> F64:
    """Residual of eq. (5) with θ on [start, end), the free responses anchored at start removed."""
    z = Z[start:end]
    r = Z.shape[1] - 1
    e = z[:, r] - z[:, :r] @ theta
    k = min(e.size, g.shape[0])
    coef, *_ = np.linalg.lstsq(g[:k], e[:k], rcond=None)
    e = e.copy()
    e[:k] -= g[:k] @ coef
    return np.asarray(e, dtype=np.float64)

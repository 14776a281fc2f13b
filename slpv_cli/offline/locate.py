"""Locating a switch inside its bracket: the two modes' models fitted on either side of every
candidate instant, with the filter's memory modelled (freeresp.py).

For a candidate τ of a fixed span [start, end), the part [start, τ) and the part [τ, end) each
get a least-squares fit of eq. (5) with the p free-response coefficients anchored at the part's
start, so what the filter carries across τ (the old mode's data, a gap) is absorbed and not read
as the new mode; θ is free on both parts (the change-point likelihood; residual_split_costs
takes the residuals of fixed models instead, for output error). The cost is smallest where
neither part mixes two modes; every candidate is evaluated at once (cumulative sums and FFT
correlations), never in a loop over τ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.ident.kernels import reverse_correlation
from slpv_cli.offline import lapack

F64 = npt.NDArray[np.float64]

CHI2_1_95 = 3.841458820694124


def _projected(e2: F64, c: F64, G: F64) -> F64:
    """Σ e² - cᵀ G⁻¹ c for every candidate: the residual left after the free responses."""
    p = G.shape[-1]
    d = 1.0 / np.sqrt(np.maximum(np.einsum("kii->ki", G), 1e-300))
    Gn = G * d[:, :, None] * d[:, None, :] + 1e-12 * np.eye(p)
    sol = lapack.solve(Gn, (c * d)[..., None])[..., 0] * d
    return np.asarray(e2 - np.einsum("ki,ki->k", c, sol), dtype=np.float64)


def residual_split_costs(
    e_old: F64,
    e_new: F64,
    g_left: F64,
    g_right: F64,
    first: int,
    last: int,
    Ad_right: F64 | None = None,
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
    corr = _right_corr(e_new, gr, i, Ad_right)[:, :, 0]
    right = _projected(c2_new[M] - c2_new[i], corr, cgg_r[M - i])
    return left, right


def _right_corr(seg: F64, gl: F64, i: npt.NDArray[np.intp], Ad: F64 | None) -> F64:
    """C(i) = Σ_{j < M - i} g(j) seg(i + j)ᵀ at the offsets i, (K, p, k): by the free responses'
    backward recursion when their Ad is given (g must be that basis), else by FFT."""
    z = seg if seg.ndim == 2 else seg[:, None]
    if Ad is not None:
        return np.asarray(reverse_correlation(Ad, z)[i], dtype=np.float64)
    import scipy.signal  # only on this fallback path: it costs ≈ 2 s to import

    padded = np.concatenate([z, np.zeros_like(z)])
    corr = scipy.signal.fftconvolve(padded[None, :, :], gl.T[:, ::-1, None], mode="valid", axes=1)
    return np.asarray(np.moveaxis(corr[:, i, :], 0, 1), dtype=np.float64)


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
    sol = lapack.solve(Gn, (rhs * d)[..., None])[..., 0] * d
    rss = S[:, r, r] - np.einsum("ki,ki->k", rhs, sol)
    return np.asarray(rss, dtype=np.float64), np.asarray(sol[:, :r], dtype=np.float64)


def free_split_costs(
    Z: Any, g: F64, start: int, lo: int, hi: int, end: int, step: int = 1, Ad: F64 | None = None
) -> tuple[F64, F64, F64, F64]:
    """For every `step`-th split τ in [lo, hi] of [start, end): eq. (5) fitted freely (θ and the
    free responses) on [start, τ) and on [τ, end) — the change-point likelihood, which needs no
    prior θ of either mode. Returns (cost, θ_left, θ_right, taus)."""
    seg = np.ascontiguousarray(Z[start:end])
    M = seg.shape[0]
    p = g.shape[1]
    gl = np.zeros((M, p))
    k = min(M, g.shape[0])
    gl[:k] = g[:k]
    i = np.arange(lo, hi + 1, step) - start
    at = np.concatenate([i, [M]])
    cs = _grams_upto(seg, seg, at)  # Σ_{j<i} z_j z_jᵀ at the candidates and at M
    cg = _grams_upto(gl, seg, at[:-1])
    # the right part's free responses are anchored at i: Σ_{j<M-i} g_j g_jᵀ
    cgg_l = _grams_upto(gl, gl, at[:-1])
    cgg_r = _grams_upto(gl, gl, np.ascontiguousarray((M - i)[::-1]))[::-1]
    left, th_l = _fit_rss(cs[:-1], cg, cgg_l)
    right, th_r = _fit_rss(cs[-1] - cs[:-1], _right_corr(seg, gl, i, Ad), cgg_r)
    return left + right, th_l, th_r, (i + start).astype(np.float64)


@njit(cache=True, nogil=True)
def _grams_upto(A: F64, B: F64, at: npt.NDArray[np.int64]) -> F64:  # pragma: no cover
    """Σ_{j < at[k]} A_j B_jᵀ for every k (`at` non-decreasing): one pass over the rows, no
    per-row outer products kept."""
    K = at.size
    a, b = A.shape[1], B.shape[1]
    out = np.empty((K, a, b))
    acc = np.zeros((a, b))
    j = 0
    for k in range(K):
        while j < at[k]:
            for x in range(a):
                ax = A[j, x]
                for c in range(b):
                    acc[x, c] += ax * B[j, c]
            j += 1
        out[k] = acc
    return out


def long_run_factor(e: F64, max_lag: int) -> float:
    """κ = 1 + 2 Σ_{l=1}^{L} (1 - l/(L+1)) ρ(l) (Bartlett weights), at least 1."""
    e = e - e.mean()
    n = e.size
    if n < 4:
        return 1.0
    L = int(min(max_lag, n // 4))
    size = fast_len(n + L + 1)
    spec = np.fft.rfft(e, size)
    acov = np.fft.irfft(spec * np.conj(spec), size)[: L + 1] / n
    if acov[0] <= 0:
        return 1.0
    rho = acov[1:] / acov[0]
    w = 1.0 - np.arange(1, L + 1) / (L + 1)
    return float(max(1.0, 1.0 + 2.0 * np.sum(w * rho)))


def fast_len(target: int) -> int:
    """The smallest 2^a 3^b 5^c ≥ target (scipy.fft.next_fast_len(target, real=True), without
    importing scipy.fft: ≈ 0.35 s of every `slpv analyze` process that estimates offline)."""
    if target <= 6:
        return max(target, 0)
    best = 1 << (target - 1).bit_length()  # the next power of two
    f5 = 1
    while f5 < best:  # a few dozen products, not a loop over samples
        f35 = f5
        while f35 < best:
            x = f35
            while x < target:
                x *= 2
            best = min(best, x)
            f35 *= 3
        f5 *= 5
    return best


@dataclass(frozen=True)
class Located:
    index: int  # first sample of the new mode
    lo: int  # interval, samples (inclusive)
    hi: int
    method: str  # "fit" | "bracket"

"""Compiled kernels for the sequential recursions (numba): the LTI filter of eqs. (7)–(8), the
windowed least squares of eq. (6) (causal and future windows) and the free-response
correlations. Algorithm 1's kernels are in modes/kernels.py (`box_candidates` re-exported here
for the offline code)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit, prange

from slpv_cli.modes.kernels import box_candidates as box_candidates

F64 = npt.NDArray[np.float64]


@njit(cache=True, fastmath=False)
def _lti_states(Ad: F64, B0: F64, B1: F64, w: F64) -> F64:  # pragma: no cover - compiled
    N = w.shape[0]
    p = Ad.shape[0]
    out = np.empty((N, p))
    x = np.zeros(p)
    nxt = np.empty(p)
    for k in range(N):
        for i in range(p):
            out[k, i] = x[i]
        if k + 1 < N:
            w0 = w[k]
            w1 = w[k + 1]
            for i in range(p):
                acc = B0[i] * w0 + B1[i] * w1
                for j in range(p):
                    acc += Ad[i, j] * x[j]
                nxt[i] = acc
            for i in range(p):
                x[i] = nxt[i]
    return out


@njit(cache=True, nogil=True)
def _svf_regressor(
    Ad: F64, B0: F64, B1: F64, lam: F64, y: F64, u: F64, n: int, m: int, xy: F64, xu: F64
) -> tuple[F64, F64]:  # pragma: no cover - compiled
    """xy, xu: the filter states at the first sample, advanced in place to the last one's."""
    N = y.shape[0]
    p = Ad.shape[0]
    Y = np.empty(N)
    psi = np.empty((N, n + m + 1))
    ny = np.empty(p)
    nu = np.empty(p)
    for k in range(N):
        for i in range(n):
            psi[k, i] = xy[i]
        for j in range(m + 1):
            psi[k, n + j] = xu[j]
        if n < p:
            Y[k] = xy[n]
        else:
            acc = y[k]
            for i in range(p):
                acc -= lam[i] * xy[i]
            Y[k] = acc / lam[p]
        if k + 1 < N:
            for i in range(p):
                ay = B0[i] * y[k] + B1[i] * y[k + 1]
                au = B0[i] * u[k] + B1[i] * u[k + 1]
                for j in range(p):
                    ay += Ad[i, j] * xy[j]
                    au += Ad[i, j] * xu[j]
                ny[i] = ay
                nu[i] = au
            for i in range(p):
                xy[i] = ny[i]
                xu[i] = nu[i]
    return Y, psi


def svf_regressor(
    Ad: F64,
    B0: F64,
    B1: F64,
    lam: F64,
    y: F64,
    u: F64,
    n: int,
    m: int,
    state: tuple[F64, F64] | None = None,
) -> tuple[F64, F64]:
    """(Y, Ψ) of eq. (5) in one pass over y and u: the filter states of eqs. (7)–(8) from zero
    (or from `state` = (x_y, x_u) at the first sample, which is advanced in place to the last
    sample's: a long log filtered block by block, the last sample shared); Y = yf_n, from
    eq. (9) when n = p (lam = [1, λ1 … λp])."""
    p = Ad.shape[0]
    xy, xu = state if state is not None else (np.zeros(p), np.zeros(p))
    result: tuple[F64, F64] = _svf_regressor(
        np.ascontiguousarray(Ad),
        np.ascontiguousarray(B0),
        np.ascontiguousarray(B1),
        np.ascontiguousarray(lam, dtype=np.float64),
        np.ascontiguousarray(y, dtype=np.float64),
        np.ascontiguousarray(u, dtype=np.float64),
        int(n),
        int(m),
        xy,
        xu,
    )
    return result


def lti_states(Ad: F64, B0: F64, B1: F64, w: F64) -> F64:
    """States x_k of x_{k+1} = Ad x_k + B0 w_k + B1 w_{k+1}, x_0 = 0; shape (N, p)."""
    result: F64 = _lti_states(
        np.ascontiguousarray(Ad), np.ascontiguousarray(B0), np.ascontiguousarray(B1), w
    )
    return result


@njit(cache=True)
def _jacobi(a: F64) -> None:  # pragma: no cover - compiled
    """Cyclic Jacobi: a (symmetric, overwritten) → its eigenvalues on the diagonal."""
    r = a.shape[0]
    for _sweep in range(50):
        off = 0.0
        diag = 0.0
        for i in range(r):
            diag += a[i, i] * a[i, i]
            for j in range(i + 1, r):
                off += a[i, j] * a[i, j]
        if off <= 1e-24 * diag or off == 0.0:
            return
        for p in range(r - 1):
            for q in range(p + 1, r):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(r):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(r):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk


@njit(cache=True)
def _cholesky(a: F64, L: F64, inv: F64) -> bool:  # pragma: no cover - compiled
    """a = L Lᵀ; inv holds 1 / L[j, j] (so the solve needs no division)."""
    return _cholesky_n(a, L, inv, a.shape[0])


@njit(cache=True, inline="always")
def _cholesky_n(a: F64, L: F64, inv: F64, r: int) -> bool:  # pragma: no cover - compiled
    """`_cholesky` of the leading r × r block, r given: a caller compiled for a fixed r (the
    offline passes, offline/kalman.py) has its loops unrolled."""
    for j in range(r):
        d = a[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        inv[j] = 1.0 / L[j, j]
        for i in range(j + 1, r):
            s = a[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s * inv[j]
    return True


@njit(cache=True)
def _chol_solve(L: F64, inv: F64, b: F64, x: F64) -> None:  # pragma: no cover - compiled
    r = L.shape[0]
    for i in range(r):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s * inv[i]
    for i in range(r - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, r):
            s -= L[k, i] * x[k]
        x[i] = s * inv[i]


@njit(cache=True)
def _extreme_eigenvalues(a: F64, work: F64) -> tuple[float, float]:  # pragma: no cover
    """(smallest, largest) eigenvalue of the symmetric a, by Jacobi on the scratch `work`."""
    r = a.shape[0]
    for i in range(r):
        for c in range(r):
            work[i, c] = a[i, c]
    _jacobi(work)
    e1 = work[0, 0]
    e2 = work[0, 0]
    for i in range(1, r):
        e1 = min(e1, work[i, i])
        e2 = max(e2, work[i, i])
    return e1, e2


@njit(cache=True, parallel=True)
def _windowed_ls(
    Y: F64,
    psi: F64,
    width: int,
    usable: npt.NDArray[np.bool_],
    block: int,
    stride: int,
    theta: F64,
    eta: F64,
    start: int,
) -> None:  # pragma: no cover - compiled
    N, r = psi.shape
    nt = r * (r + 1) // 2
    nblocks = (N - start + block - 1) // block
    for b in prange(nblocks):
        s0 = start + b * block
        s1 = min(N, s0 + block)
        has = False
        for k in range(s0, s1):
            if usable[k]:
                has = True
                break
        if not has:
            continue
        S = np.zeros(nt + r)  # upper triangle of Υ, then Σ Y Ψ
        # re-anchor: the window sum at s0, fresh
        for j in range(max(0, s0 - width), s0):
            idx = 0
            for i in range(r):
                for c in range(i, r):
                    S[idx] += psi[j, i] * psi[j, c]
                    idx += 1
            for i in range(r):
                S[nt + i] += psi[j, i] * Y[j]
        a = np.empty((r, r))
        work = np.empty((r, r))
        L = np.empty((r, r))
        rhs = np.empty(r)
        x = np.empty(r)
        inv = np.empty(r)
        inv_w = 1.0 / width
        last_eig = -1
        e1 = np.nan
        e2 = np.nan
        for k in range(s0, s1):
            idx = 0
            for i in range(r):
                for c in range(i, r):
                    S[idx] += psi[k, i] * psi[k, c]
                    idx += 1
            for i in range(r):
                S[nt + i] += psi[k, i] * Y[k]
            j = k - width
            if j >= 0:
                idx = 0
                for i in range(r):
                    for c in range(i, r):
                        S[idx] -= psi[j, i] * psi[j, c]
                        idx += 1
                for i in range(r):
                    S[nt + i] -= psi[j, i] * Y[j]
            if not usable[k]:
                continue
            idx = 0
            for i in range(r):
                for c in range(i, r):
                    a[i, c] = S[idx] * inv_w
                    a[c, i] = a[i, c]
                    idx += 1
            for i in range(r):
                rhs[i] = S[nt + i] * inv_w
            ok = _cholesky(a, L, inv)
            if last_eig < 0 or k - last_eig >= stride:
                e1, e2 = _extreme_eigenvalues(a, work)
                last_eig = k
            eta[k, 0] = e1
            eta[k, 1] = e2
            if ok:
                _chol_solve(L, inv, rhs, x)
                for i in range(r):
                    theta[k, i] = x[i]


def windowed_ls(
    Y: F64,
    psi: F64,
    width: int,
    usable: npt.NDArray[np.bool_],
    block: int,
    stride: int,
    start: int = 0,
) -> tuple[F64, F64]:
    """θ̂ (N, r) and [η1, η2] (N, 2) of every window of `width` samples ending at a usable row
    (NaN elsewhere; θ̂ NaN where Υ is not positive definite). Sums re-anchored every `block`
    samples from row `start` on (the rows before it are the windows' history only: their rows
    of the result are NaN); η evaluated exactly (Jacobi) every `stride` usable samples and held
    in between."""
    N, r = psi.shape
    theta = np.full((N, r), np.nan)
    eta = np.full((N, 2), np.nan)
    _windowed_ls(
        np.ascontiguousarray(Y, dtype=np.float64),
        np.ascontiguousarray(psi, dtype=np.float64),
        int(width),
        np.ascontiguousarray(usable, dtype=np.bool_),
        int(block),
        int(stride),
        theta,
        eta,
        int(start),
    )
    return theta, eta


@njit(cache=True, parallel=True)
def _future_ls(
    Y: F64,
    psi: F64,
    width: int,
    usable: npt.NDArray[np.bool_],
    block: int,
    stride: int,
    AdT: F64,
    AdT_W: F64,
    G_inv: F64,
    every: int,
    theta: F64,
    eta: F64,
) -> None:  # pragma: no cover - compiled
    N, r = psi.shape
    p = AdT.shape[0]
    nblocks = (N + block - 1) // block
    for bb in prange(nblocks):
        s0 = bb * block
        s1 = min(N, s0 + block)
        # the block's first and last solved starts: R is needed down to the first only, and
        # the slide stops after the last (the same values at the starts solved)
        first = -1
        last = -1
        for k in range(s0, s1):
            if usable[k] and k % every == 0:
                if first < 0:
                    first = k
                last = k
        if first < 0:
            continue
        e = min(N, s1 + width)
        # R(a) = e0 z(a)ᵀ + Adᵀ R(a + 1), from R(e) = 0 backwards, z = [Ψ, Y]
        R = np.zeros((e - s0 + 1, p, r + 1))
        for a in range(e - 1, first - 1, -1):
            i = a - s0
            for li in range(p):
                for c in range(r + 1):
                    acc = 0.0
                    for q in range(p):
                        acc += AdT[li, q] * R[i + 1, q, c]
                    R[i, li, c] = acc
            for c in range(r):
                R[i, 0, c] += psi[a, c]
            R[i, 0, r] += Y[a]
        S = np.zeros((r + 1, r + 1))
        for j in range(s0, min(N, s0 + width)):
            for i in range(r):
                for c in range(r):
                    S[i, c] += psi[j, i] * psi[j, c]
                S[i, r] += psi[j, i] * Y[j]
        C = np.empty((p, r + 1))
        GC = np.empty((p, r + 1))
        a_m = np.empty((r, r))
        work = np.empty((r, r))
        L = np.empty((r, r))
        rhs = np.empty(r)
        x = np.empty(r)
        inv = np.empty(r)
        inv_w = 1.0 / width
        last_eig = -1
        e1 = np.nan
        e2 = np.nan
        for a in range(s0, last + 1):
            if a > s0:  # slide [a-1, a-1+W) → [a, a+W)
                j_out = a - 1
                for i in range(r):
                    for c in range(r):
                        S[i, c] -= psi[j_out, i] * psi[j_out, c]
                    S[i, r] -= psi[j_out, i] * Y[j_out]
                j_in = a + width - 1
                if j_in < N:
                    for i in range(r):
                        for c in range(r):
                            S[i, c] += psi[j_in, i] * psi[j_in, c]
                        S[i, r] += psi[j_in, i] * Y[j_in]
            if not usable[a] or a % every != 0:
                continue
            i0 = a - s0
            iw = a + width - s0
            for li in range(p):
                for c in range(r + 1):
                    acc = R[i0, li, c]
                    if iw < R.shape[0]:
                        for q in range(p):
                            acc -= AdT_W[li, q] * R[iw, q, c]
                    C[li, c] = acc
            for li in range(p):
                for c in range(r + 1):
                    acc = 0.0
                    for q in range(p):
                        acc += G_inv[li, q] * C[q, c]
                    GC[li, c] = acc
            for i in range(r):
                for c in range(r):
                    acc = S[i, c]
                    for li in range(p):
                        acc -= C[li, i] * GC[li, c]
                    a_m[i, c] = acc * inv_w
                acc = S[i, r]
                for li in range(p):
                    acc -= C[li, i] * GC[li, r]
                rhs[i] = acc * inv_w
            for i in range(r):  # symmetrize (rounding)
                for c in range(i + 1, r):
                    v = 0.5 * (a_m[i, c] + a_m[c, i])
                    a_m[i, c] = v
                    a_m[c, i] = v
            ok = _cholesky(a_m, L, inv)
            if last_eig < 0 or a - last_eig >= stride:
                e1, e2 = _extreme_eigenvalues(a_m, work)
                last_eig = a
            row = a // every
            eta[row, 0] = e1
            eta[row, 1] = e2
            if ok:
                _chol_solve(L, inv, rhs, x)
                for i in range(r):
                    theta[row, i] = x[i]


def future_ls(
    Y: F64,
    psi: F64,
    width: int,
    usable: npt.NDArray[np.bool_],
    block: int,
    stride: int,
    Ad: F64,
    every: int = 1,
) -> tuple[F64, F64]:
    """θ̂ (N, r) and [η1, η2] (N, 2) of every window [a, a + width) starting at a usable row, with
    the filter's p free responses e_0ᵀ Ad^j e_l anchored at a eliminated (Schur complement), so
    θ̂(a) depends on the data from a on only. The free-response correlations come from the
    backward recursion R(a) = e_0 z(a)ᵀ + Adᵀ R(a + 1): C(a) = R(a) - (Adᵀ)^W R(a + W).
    With `every` > 1 only the starts a ≡ 0 (mod every) are solved, and the rows returned are
    those starts (row a // every); NaN where a start is not usable."""
    N, r = psi.shape
    p = Ad.shape[0]
    AdT = np.ascontiguousarray(Ad.T)
    AdT_W = np.ascontiguousarray(np.linalg.matrix_power(AdT, int(width)))
    g = np.empty((int(width), p))  # g[j] = (Adᵀ)^j e_0
    v = np.zeros(p)
    v[0] = 1.0
    powers = np.linalg.matrix_power
    # g[j] by repeated multiplication in chunks of matrix powers (no loop over samples)
    chunk = 64
    base = np.stack([powers(AdT, j) @ v for j in range(min(chunk, width))])
    jump = powers(AdT, chunk)
    blocks_ = []
    cur = base
    for _ in range((int(width) + chunk - 1) // chunk):
        blocks_.append(cur)
        cur = cur @ jump.T
    g = np.concatenate(blocks_)[: int(width)]
    G = g.T @ g
    d = 1.0 / np.sqrt(np.diag(G))  # the free responses differ in scale by powers of h
    G_inv = np.ascontiguousarray(d[:, None] * np.linalg.inv(d[:, None] * G * d[None, :]) * d)
    rows = (N + int(every) - 1) // int(every)
    theta = np.full((rows, r), np.nan)
    eta = np.full((rows, 2), np.nan)
    _future_ls(
        np.ascontiguousarray(Y, dtype=np.float64),
        np.ascontiguousarray(psi, dtype=np.float64),
        int(width),
        np.ascontiguousarray(usable, dtype=np.bool_),
        int(block),
        int(stride),
        AdT,
        AdT_W,
        G_inv,
        int(every),
        theta,
        eta,
    )
    return theta, eta


@njit(cache=True, nogil=True)
def _reverse_correlation(AdT: F64, z: F64) -> F64:  # pragma: no cover - compiled
    M, k = z.shape
    p = AdT.shape[0]
    R = np.zeros((M + 1, p, k))
    for i in range(M - 1, -1, -1):
        for li in range(p):
            for c in range(k):
                acc = 0.0
                for q in range(p):
                    acc += AdT[li, q] * R[i + 1, q, c]
                R[i, li, c] = acc
        for c in range(k):
            R[i, 0, c] += z[i, c]
    return R[:M]


def reverse_correlation(Ad: F64, z: F64) -> F64:
    """C(i) = Σ_{j < M - i} g(j) z(i + j)ᵀ for every i, g(j) = (Adᵀ)^j e_0 (the filter's free
    responses, component l = e_0ᵀ Ad^j e_l): by C(i) = e_0 z(i)ᵀ + Adᵀ C(i + 1). (M, p, k)."""
    zz = np.ascontiguousarray(z if z.ndim == 2 else z[:, None], dtype=np.float64)
    result: F64 = _reverse_correlation(np.ascontiguousarray(Ad.T), zz)
    return result

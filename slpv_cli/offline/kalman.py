"""The compiled passes of the two-filter split (innovation.py): the Kalman filter forward, the
backward information filter and their Gaussian join, each compiled for one state dimension n.

The state is tiny (n ≤ 4 or so) and the loops over it run millions of times per log: compiled
with n a constant (`kernels(n)`), LLVM unrolls them, which halves the time per sample
(measured on the paper's system, n = 3: the forward pass 100 → 50 ns per sample). The
arithmetic is the same, operation for operation, as the generic build (`kernels(0)`, n taken
from the arrays' shapes), so the results are identical to the last bit (tests/
test_innovation_fast.py). One build per n, cached on disk by numba like the other kernels.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from numba import njit

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

LOG_2PI = math.log(2.0 * math.pi)


class Kernels(NamedTuple):
    """The three passes (signatures as in innovation.split_loglik's calls)."""

    forward: Callable[..., None]
    backward: Callable[..., bool]
    join: Callable[..., None]


@functools.cache
def kernels(n: int) -> Kernels:
    """The passes compiled for state dimension n (0: the generic build, n read from the
    arrays)."""
    return _build(n)


@njit(cache=True, inline="always")
def _cholesky(a: F64, L: F64, inv: F64, r: int) -> bool:  # pragma: no cover - compiled
    """a = L Lᵀ (r × r); inv holds 1 / L[j, j] — ident.kernels._cholesky with r given."""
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


@njit(cache=True, inline="always")
def _absorb(
    Lam: F64,
    eta: F64,
    L: F64,
    V: F64,
    S: F64,
    C: F64,
    inv: F64,
    X: F64,
    z: F64,
    Lt: F64,
    et: F64,
    n: int,
) -> tuple[float, float, bool]:  # pragma: no cover - compiled
    """For a Gaussian N(μ, LLᵀ) integrated against exp(−½xᵀΛx + ηᵀx): Λ̃ = Λ(I + LLᵀΛ)⁻¹ (Lt),
    η̃ = (I + ΛLLᵀ)⁻¹η (et), and (ηᵀLLᵀ(I + ΛLLᵀ)⁻¹η, log det(I + LᵀΛL)), by Woodbury with
    S = I + LᵀΛL (symmetric positive definite): Λ̃ = Λ − V S⁻¹ Vᵀ, V = ΛL. V, S, C (S's
    Cholesky factor, its upper triangle zero), inv (1 / C's diagonal), X, z are work arrays."""
    for i in range(n):  # V = Λ L
        for j in range(n):
            acc = 0.0
            for l_ in range(n):
                acc += Lam[i, l_] * L[l_, j]
            V[i, j] = acc
    for i in range(n):
        for j in range(n):
            v = 1.0 if i == j else 0.0
            for k in range(n):
                v += L[k, i] * V[k, j]
            S[i, j] = v
    for i in range(n):
        for j in range(i):
            S[i, j] = S[j, i] = 0.5 * (S[i, j] + S[j, i])
    if not _cholesky(S, C, inv, n):
        return 0.0, 0.0, False
    logdet = 0.0
    for i in range(n):
        logdet += 2.0 * math.log(C[i, i])
    # X = C⁻¹ Vᵀ (columns: the rows of V), z = C⁻¹ Lᵀη
    for c in range(n):
        for i in range(n):
            v = V[c, i]
            for k in range(i):
                v -= C[i, k] * X[k, c]
            X[i, c] = v * inv[i]
    for i in range(n):
        v = 0.0
        for k in range(n):
            v += L[k, i] * eta[k]
        for k in range(i):
            v -= C[i, k] * z[k]
        z[i] = v * inv[i]
    quad = 0.0
    for i in range(n):
        quad += z[i] * z[i]
    for i in range(n):
        v = eta[i]
        for k in range(n):
            v -= X[k, i] * z[k]
        et[i] = v
        for j in range(n):
            w = Lam[i, j]
            for k in range(n):
                w -= X[k, i] * X[k, j]
            Lt[i, j] = w
    return quad, logdet, True


def _build(NN: int) -> Kernels:
    """The three passes with the state dimension NN a compile-time constant (0: generic)."""

    @njit(cache=True)
    def forward(
        F3: F64,
        G03: F64,
        G13: F64,
        Q3: F64,
        blk: npt.NDArray[np.int64],
        R: float,
        y: F64,
        u: F64,
        ok: B8,
        P0: F64,
        lo: int,
        hi: int,
        ll: F64,
        a: F64,
        A: F64,
    ) -> None:  # pragma: no cover - compiled
        """Kalman filter from sample 0: for every k in [lo, hi], ll[k-lo] = log p(y_{<k}) and
        (a, A)[k-lo] the predicted mean and covariance of x_k given y_{<k}."""
        n = NN if NN > 0 else F3.shape[1]
        x = np.zeros(n)
        x[0] = y[0] if ok[0] else 0.0
        P = P0.copy()
        acc = 0.0
        tmp = np.zeros((n, n))
        xn = np.zeros(n)
        b = 0
        F, G0, G1, Q = F3[0], G03[0], G13[0], Q3[0]
        for k in range(hi + 1):
            if k >= lo:
                ll[k - lo] = acc
                for i in range(n):
                    a[k - lo, i] = x[i]
                    for j in range(n):
                        A[k - lo, i, j] = P[i, j]
            if k == hi:
                break
            if ok[k]:
                S = P[0, 0] + R
                v = y[k] - x[0]
                acc += -0.5 * (LOG_2PI + math.log(S) + v * v / S)
                for i in range(n):
                    x[i] += P[i, 0] * v / S
                # P − P e₀ e₀ᵀ P / S: symmetric as P is (the same products either side)
                for i in range(n):
                    for j in range(n):
                        tmp[i, j] = P[i, j] - P[i, 0] * P[0, j] / S
                for i in range(n):
                    for j in range(n):
                        P[i, j] = tmp[i, j]
            if blk[k] != b:  # the next block's matrices
                b = blk[k]
                F, G0, G1, Q = F3[b], G03[b], G13[b], Q3[b]
            for i in range(n):
                s = G0[i] * u[k] + G1[i] * u[k + 1]
                for j in range(n):
                    s += F[i, j] * x[j]
                xn[i] = s
            for i in range(n):
                x[i] = xn[i]
            for i in range(n):  # tmp = F P
                for j in range(n):
                    s = 0.0
                    for l_ in range(n):
                        s += F[i, l_] * P[l_, j]
                    tmp[i, j] = s
            for i in range(n):  # P = tmp Fᵀ + Q
                for j in range(i, n):
                    s = Q[i, j]
                    for l_ in range(n):
                        s += tmp[i, l_] * F[j, l_]
                    P[i, j] = s
                    P[j, i] = s

    @njit(cache=True)
    def backward(
        F3: F64,
        G03: F64,
        G13: F64,
        LQ3: F64,
        blk: npt.NDArray[np.int64],
        R: float,
        y: F64,
        u: F64,
        ok: B8,
        lo: int,
        hi: int,
        Lam_out: F64,
        eta_out: F64,
        gam_out: F64,
    ) -> bool:  # pragma: no cover - compiled
        """Backward information filter from the span's end: for k in [lo, hi], p(y_{≥k} | x_k)
        = exp(−½xᵀΛx + ηᵀx − γ) stored at k − lo. LQ3: the Cholesky factors of the process
        noise's covariance per block. False when a step is not positive definite."""
        n = NN if NN > 0 else F3.shape[1]
        M = y.size
        Lam = np.zeros((n, n))
        eta = np.zeros(n)
        gam = 0.0
        V = np.zeros((n, n))
        S = np.zeros((n, n))
        C = np.zeros((n, n))
        inv = np.zeros(n)
        X = np.zeros((n, n))
        z = np.zeros(n)
        Lt = np.zeros((n, n))
        et = np.zeros(n)
        g = np.zeros(n)
        LF = np.zeros((n, n))
        b_ = blk[M - 1]
        F, LQ = F3[b_], LQ3[b_]
        for k in range(M - 1, lo - 1, -1):
            if k < M - 1:
                # through the transition k → k+1: μ = F x + g
                if blk[k] != b_:
                    b_ = blk[k]
                    F, LQ = F3[b_], LQ3[b_]
                quad, logdet, good = _absorb(Lam, eta, LQ, V, S, C, inv, X, z, Lt, et, n)
                if not good:
                    return False
                for i in range(n):
                    g[i] = G03[b_, i] * u[k] + G13[b_, i] * u[k + 1]
                c = 0.5 * logdet - 0.5 * quad
                for i in range(n):
                    w = 0.0
                    for j in range(n):
                        w += Lt[i, j] * g[j]
                    c += 0.5 * g[i] * w - et[i] * g[i]
                    z[i] = et[i] - w  # η̃ − Λ̃g
                gam += c
                for i in range(n):  # LF = Λ̃ F
                    for j in range(n):
                        w = 0.0
                        for l_ in range(n):
                            w += Lt[i, l_] * F[l_, j]
                        LF[i, j] = w
                for i in range(n):  # Λ = Fᵀ Λ̃ F, η = Fᵀ(η̃ − Λ̃g)
                    w = 0.0
                    for l_ in range(n):
                        w += F[l_, i] * z[l_]
                    eta[i] = w
                    for j in range(i, n):
                        w = 0.0
                        for l_ in range(n):
                            w += F[l_, i] * LF[l_, j]
                        Lam[i, j] = w
                        Lam[j, i] = w
            if ok[k]:
                Lam[0, 0] += 1.0 / R
                eta[0] += y[k] / R
                gam += 0.5 * y[k] * y[k] / R + 0.5 * (LOG_2PI + math.log(R))
            if k <= hi:
                for i in range(n):
                    eta_out[k - lo, i] = eta[i]
                    for j in range(n):
                        Lam_out[k - lo, i, j] = Lam[i, j]
                gam_out[k - lo] = gam
        return True

    @njit(cache=True)
    def join(
        ll: F64, a: F64, A: F64, Lam: F64, eta: F64, gam: F64, out: F64
    ) -> None:  # pragma: no cover - compiled
        """out = ll + log ∫ N(x; a, A) exp(−½xᵀΛx + ηᵀx − γ) dx, per candidate (−inf where A
        is not positive definite)."""
        K = a.shape[0]
        n = NN if NN > 0 else a.shape[1]
        L = np.zeros((n, n))  # A[k]'s Cholesky factor (the upper triangle stays zero)
        inv_l = np.zeros(n)
        V = np.zeros((n, n))
        S = np.zeros((n, n))
        C = np.zeros((n, n))
        inv = np.zeros(n)
        X = np.zeros((n, n))
        z = np.zeros(n)
        Lt = np.zeros((n, n))
        et = np.zeros(n)
        for k in range(K):
            if not _cholesky(A[k], L, inv_l, n):
                out[k] = -np.inf
                continue
            quad, logdet, good = _absorb(Lam[k], eta[k], L, V, S, C, inv, X, z, Lt, et, n)
            if not good:
                out[k] = -np.inf
                continue
            v = -0.5 * logdet + 0.5 * quad - gam[k]
            for i in range(n):
                w = 0.0
                for j in range(n):
                    w += Lt[i, j] * a[k, j]
                v += -0.5 * a[k, i] * w + et[i] * a[k, i]
            out[k] = ll[k] + v

    return Kernels(forward, backward, join)

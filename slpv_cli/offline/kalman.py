"""The compiled passes of the two-filter split (innovation.py, method.md §6): the Kalman filter
forward, the backward information filter and their Gaussian join, each compiled for one state
dimension n.

The state is tiny (n ≤ 4 or so) and the loops over it run millions of times per log: compiled
with n a constant (`kernels(n)`), LLVM unrolls them, which halves the time per sample
(measured on the paper's system, n = 3: the forward pass 100 → 50 ns per sample). The
arithmetic is the same, operation for operation, as the generic build (`kernels(0)`, n taken
from the arrays' shapes), so the results are identical to the last bit (tests/
test_innovation_fast.py). One build per n, cached on disk by numba like the other kernels.

Steady state: the forward pass's covariance P and the backward pass's information Λ do not
depend on y, and with one block's model they converge; once a step gives back exactly the
same bits (P_{k+1} = P_k, or Λ_k = Λ_{k+1}, with the same block and a valid sample), every
further step with the same block and valid samples does too (the same map of the same
input), so those steps are skipped (and the backward step's matrices, which depend on Λ
only, kept) until the block changes or a sample is missing; the join reuses a candidate's
factorizations when A and Λ are those of the candidate before. Only exact repeats are
taken, so the results do not change at all. Measured on the 1-hour log: 19 % of the forward
passes' samples reach such a fixed point (a relative tolerance of 1e-14 would add only 5 %:
from the wide prior, P converges at the closed loop's rate, ≈ 0.994 a sample at q = 0.1,
so thousands of samples), the split likelihoods 18 % faster.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.ident.kernels import _cholesky_n

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

LOG_2PI = math.log(2.0 * math.pi)


class Kernels(NamedTuple):
    """The three passes (signatures as in innovation.split_loglik's calls)."""

    forward: Callable[..., None]
    backward: Callable[..., bool]
    join: Callable[..., None]


@functools.cache
def kernels(n: int, steady: bool = True) -> Kernels:
    """The passes compiled for state dimension n (0: the generic build, n read from the
    arrays); `steady`: with the fixed-point shortcut (False: the full recursion at every
    sample, the reference the tests compare with)."""
    return _build(n, steady)


@njit(cache=True, inline="always")
def _absorb_workspace(
    n: int,
) -> tuple[F64, F64, F64, F64, F64, F64, F64, F64]:  # pragma: no cover - compiled
    """The work arrays of `_absorb` (V, S, C, inv, X, z, Lt, et), zeroed."""
    return (
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros(n),
        np.zeros((n, n)),
        np.zeros(n),
        np.zeros((n, n)),
        np.zeros(n),
    )


@njit(cache=True, inline="always")
def _absorb_matrix(
    Lam: F64, L: F64, V: F64, S: F64, C: F64, inv: F64, X: F64, Lt: F64, n: int
) -> tuple[float, bool]:  # pragma: no cover - compiled
    """The part of `_absorb` that does not depend on η: V = ΛL, S = I + LᵀΛL, its Cholesky
    factor C (inv: 1 / C's diagonal), X = C⁻¹Vᵀ, Λ̃ = Λ − XᵀX (Lt); (log det S, good)."""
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
    if not _cholesky_n(S, C, inv, n):
        return 0.0, False
    logdet = 0.0
    for i in range(n):
        logdet += 2.0 * math.log(C[i, i])
    # X = C⁻¹ Vᵀ (columns: the rows of V)
    for c in range(n):
        for i in range(n):
            v = V[c, i]
            for k in range(i):
                v -= C[i, k] * X[k, c]
            X[i, c] = v * inv[i]
    for i in range(n):
        for j in range(n):
            w = Lam[i, j]
            for k in range(n):
                w -= X[k, i] * X[k, j]
            Lt[i, j] = w
    return logdet, True


@njit(cache=True, inline="always")
def _absorb_vector(
    eta: F64, L: F64, C: F64, inv: F64, X: F64, z: F64, et: F64, n: int
) -> float:  # pragma: no cover - compiled
    """The part of `_absorb` that depends on η (after `_absorb_matrix`): z = C⁻¹Lᵀη,
    η̃ = η − Xᵀz (et); returns zᵀz."""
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
    return quad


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
    Cholesky factor, its upper triangle zero), inv (1 / C's diagonal), X, z are work arrays.
    Each element is computed by the same operations whether the two parts run together or
    the matrix part is reused (`_absorb_matrix`, `_absorb_vector`)."""
    logdet, good = _absorb_matrix(Lam, L, V, S, C, inv, X, Lt, n)
    if not good:
        return 0.0, 0.0, False
    quad = _absorb_vector(eta, L, C, inv, X, z, et, n)
    return quad, logdet, True


def _build(NN: int, STEADY: bool) -> Kernels:
    """The three passes with the state dimension NN a compile-time constant (0: generic) and,
    with STEADY, the fixed-point shortcut (see the module docstring)."""

    @njit(cache=True, nogil=True)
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
        prior = np.zeros((n, n))  # P at the step's start (the fixed-point test)
        xn = np.zeros(n)
        b = 0
        F, G0, G1, Q = F3[0], G03[0], G13[0], Q3[0]
        steady = False  # P repeats itself exactly: the covariance steps are skipped
        for k in range(hi + 1):
            if k >= lo:
                ll[k - lo] = acc
                for i in range(n):
                    a[k - lo, i] = x[i]
                    for j in range(n):
                        A[k - lo, i, j] = P[i, j]
            if k == hi:
                break
            if steady and not (ok[k] and blk[k] == b):
                steady = False  # another step's map: the full recursion again
            if STEADY and not steady:
                for i in range(n):
                    for j in range(n):
                        prior[i, j] = P[i, j]
            if ok[k]:
                S = P[0, 0] + R
                v = y[k] - x[0]
                acc += -0.5 * (LOG_2PI + math.log(S) + v * v / S)
                for i in range(n):
                    x[i] += P[i, 0] * v / S
                if not steady:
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
            if steady:
                continue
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
            if STEADY and ok[k]:  # a fixed point of this step's map, to the last bit
                same = True
                for i in range(n):
                    for j in range(n):
                        same = same and P[i, j] == prior[i, j]
                steady = same

    @njit(cache=True, nogil=True)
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
        V, S, C, inv, X, z, Lt, et = _absorb_workspace(n)
        g = np.zeros(n)
        LF = np.zeros((n, n))
        before = np.zeros((n, n))  # Λ at the step's start (the fixed-point test)
        if M == 0:
            return True
        b_ = blk[M - 1]
        F, LQ = F3[b_], LQ3[b_]
        logdet = 0.0
        steady = False  # Λ repeats itself exactly: its steps (and absorb's matrices) skipped
        for k in range(M - 1, lo - 1, -1):
            if k < M - 1:
                # through the transition k → k+1: μ = F x + g
                if steady and not (ok[k] and ok[k + 1] and blk[k] == b_):
                    steady = False
                if blk[k] != b_:
                    b_ = blk[k]
                    F, LQ = F3[b_], LQ3[b_]
                if STEADY and not steady:
                    for i in range(n):
                        for j in range(n):
                            before[i, j] = Lam[i, j]
                if not steady:
                    logdet, good = _absorb_matrix(Lam, LQ, V, S, C, inv, X, Lt, n)
                    if not good:
                        return False
                quad = _absorb_vector(eta, LQ, C, inv, X, z, et, n)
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
                if not steady:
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
                    if steady:
                        continue
                    for j in range(i, n):
                        w = 0.0
                        for l_ in range(n):
                            w += F[l_, i] * LF[l_, j]
                        Lam[i, j] = w
                        Lam[j, i] = w
            if ok[k]:
                if not steady:
                    Lam[0, 0] += 1.0 / R
                eta[0] += y[k] / R
                gam += 0.5 * y[k] * y[k] / R + 0.5 * (LOG_2PI + math.log(R))
            if STEADY and k < M - 1 and not steady and ok[k] and ok[k + 1]:
                same = True  # a fixed point of this step's map, to the last bit
                for i in range(n):
                    for j in range(n):
                        same = same and Lam[i, j] == before[i, j]
                steady = same
            if k <= hi:
                for i in range(n):
                    eta_out[k - lo, i] = eta[i]
                    for j in range(n):
                        Lam_out[k - lo, i, j] = Lam[i, j]
                gam_out[k - lo] = gam
        return True

    @njit(cache=True, nogil=True)
    def join(
        ll: F64, a: F64, A: F64, Lam: F64, eta: F64, gam: F64, out: F64
    ) -> None:  # pragma: no cover - compiled
        """out = ll + log ∫ N(x; a, A) exp(−½xᵀΛx + ηᵀx − γ) dx, per candidate (−inf where A
        is not positive definite)."""
        K = a.shape[0]
        n = NN if NN > 0 else a.shape[1]
        L = np.zeros((n, n))  # A[k]'s Cholesky factor (the upper triangle stays zero)
        inv_l = np.zeros(n)
        V, S, C, inv, X, z, Lt, et = _absorb_workspace(n)
        logdet = 0.0
        reuse = False  # the previous candidate's matrices hold (A and Λ the same bits)
        for k in range(K):
            if STEADY and reuse:
                for i in range(n):
                    for j in range(n):
                        reuse = reuse and A[k, i, j] == A[k - 1, i, j]
                        reuse = reuse and Lam[k, i, j] == Lam[k - 1, i, j]
            if not reuse:
                if not _cholesky_n(A[k], L, inv_l, n):
                    out[k] = -np.inf
                    continue
                logdet, good = _absorb_matrix(Lam[k], L, V, S, C, inv, X, Lt, n)
                if not good:
                    out[k] = -np.inf
                    continue
            quad = _absorb_vector(eta[k], L, C, inv, X, z, et, n)
            reuse = STEADY
            v = -0.5 * logdet + 0.5 * quad - gam[k]
            for i in range(n):
                w = 0.0
                for j in range(n):
                    w += Lt[i, j] * a[k, j]
                v += -0.5 * a[k, i] * w + et[i] * a[k, i]
            out[k] = ll[k] + v

    return Kernels(forward, backward, join)

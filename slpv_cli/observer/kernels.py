"""Compiled kernel of the hybrid observer (16)–(17): trapezoidal (A-stable) integration."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

F64 = npt.NDArray[np.float64]


@njit(cache=True, inline="always")
def _system(
    theta: F64, L: F64, n: int, m: int, F: F64, beta: F64, full: F64
) -> None:  # pragma: no cover - compiled
    """F = A(θ) − L C and β(θ) (see realization.py); `full` is scratch of length n + 1."""
    for i in range(n):
        for j in range(n):
            F[i, j] = 0.0
    for i in range(n - 1):
        F[i, i + 1] = 1.0
    for j in range(n):
        F[n - 1, j] = theta[j]
    for i in range(n):
        F[i, 0] -= L[i]
    full[0] = 0.0
    for p in range(n - 1, -1, -1):
        acc = theta[n + p] if p <= m else 0.0
        for i in range(p + 1, n):
            acc += theta[i] * full[i - p]
        full[n - p] = acc
    for k in range(n):
        beta[k] = full[k + 1]


@njit(cache=True, inline="always")
def _solve(M: F64, b: F64, x: F64) -> None:  # pragma: no cover - compiled
    """x = M⁻¹ b by Gaussian elimination with partial pivoting (M, b overwritten)."""
    n = M.shape[0]
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[piv, c]):
                piv = i
        if piv != c:
            for j in range(n):
                tmp = M[c, j]
                M[c, j] = M[piv, j]
                M[piv, j] = tmp
            tmp = b[c]
            b[c] = b[piv]
            b[piv] = tmp
        inv = 1.0 / M[c, c]
        for i in range(c + 1, n):
            f = M[i, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    M[i, j] -= f * M[c, j]
                b[i] -= f * b[c]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]


@njit(cache=True, nogil=True)
def _observe_into(
    theta: F64,
    theta_idx: npt.NDArray[np.int64],
    gain_idx: npt.NDArray[np.int16],
    gains: F64,
    ud: F64,
    ybar: F64,
    h: float,
    n: int,
    m: int,
    derivatives: bool,
    start: int,
    z: F64,
    x: F64,
    F0: F64,
    b0: F64,
    flag: npt.NDArray[np.int64],
) -> None:  # pragma: no cover - compiled
    """Samples start … of the arrays into z (row k − start); the samples before `start` (one
    at most: the block before's last) are only read as the step's k − 1. The observer's state
    (x, F0, b0, flag[0] = running) is read and left for the next block."""
    N = ud.shape[0]
    full = np.empty(n + 1)
    F1 = np.empty((n, n))
    b1 = np.empty(n)
    M = np.empty((n, n))
    rhs = np.empty(n)
    running = flag[0] != 0
    for k in range(start, N):
        g = gain_idx[k]
        if g < 0:
            running = False
            for i in range(n):
                z[k - start, i] = np.nan
            continue
        L1 = gains[g]
        _system(theta[theta_idx[k]], L1, n, m, F1, b1, full)
        if not running:
            for i in range(n):
                x[i] = 0.0
            x[0] = ybar[k]
            running = True
        else:
            if m > 0:
                # β moved with θ̂: re-express z_{k-1} in the new coordinates so that the output
                # derivatives y^(i) = z_{i+1} + Σ β_j u^(i-j) stay continuous (realization.py)
                for i in range(1, n):
                    for j in range(1, i + 1):
                        d = i - j
                        if d < ud.shape[1]:
                            x[i] += (b0[j - 1] - b1[j - 1]) * ud[k - 1, d]
                for i in range(n):
                    b0[i] = b1[i]
            # (I − h/2 F_k) z_k = (I + h/2 F_{k-1}) z_{k-1} + h/2 (g_{k-1} + g_k)
            Lp = gains[gain_idx[k - 1]]
            for i in range(n):
                acc = x[i]
                for j in range(n):
                    acc += 0.5 * h * F0[i, j] * x[j]
                acc += 0.5 * h * (b0[i] * ud[k - 1, 0] + Lp[i] * ybar[k - 1])
                acc += 0.5 * h * (b1[i] * ud[k, 0] + L1[i] * ybar[k])
                rhs[i] = acc
                for j in range(n):
                    M[i, j] = -0.5 * h * F1[i, j]
                M[i, i] += 1.0
            _solve(M, rhs, x)
        for i in range(n):
            z[k - start, i] = x[i]
        if derivatives:  # y^(i) = z_{i+1} + Σ_{j=1}^{i} β_j u^(i-j)  (realization.py)
            for i in range(1, n):
                for j in range(1, i + 1):
                    d = i - j
                    if d < ud.shape[1]:
                        z[k - start, i] += b1[j - 1] * ud[k, d]
        for i in range(n):
            b0[i] = b1[i]
            for j in range(n):
                F0[i, j] = F1[i, j]
    flag[0] = 1 if running else 0


class ObserverState:
    """What the observer carries from one block to the next: ẑ, the last step's F and β, and
    whether it runs."""

    def __init__(self, n: int) -> None:
        self.x = np.zeros(n)
        self.F0 = np.empty((n, n))
        self.b0 = np.empty(n)
        self.flag = np.zeros(1, dtype=np.int64)


def observe_into(
    out: F64,
    state: ObserverState,
    theta: F64,
    theta_idx: npt.NDArray[np.int64],
    gain_idx: npt.NDArray[np.int16],
    gains: F64,
    ud: F64,
    ybar: F64,
    h: float,
    n: int,
    m: int,
    derivatives: bool,
    start: int,
) -> None:
    """`observe` of a block into `out` (its samples from `start` on; the one before, when
    start = 1, is the block before's last), `state` carried across blocks."""
    _observe_into(
        np.ascontiguousarray(theta, dtype=np.float64),
        np.ascontiguousarray(theta_idx, dtype=np.int64),
        np.ascontiguousarray(gain_idx, dtype=np.int16),
        np.ascontiguousarray(gains, dtype=np.float64),
        np.ascontiguousarray(ud, dtype=np.float64),
        np.ascontiguousarray(ybar, dtype=np.float64),
        float(h),
        int(n),
        int(m),
        derivatives,
        int(start),
        out,
        state.x,
        state.F0,
        state.b0,
        state.flag,
    )


def observe(
    theta: F64,
    gain_idx: npt.NDArray[np.int16],
    gains: F64,
    u: F64,
    ybar: F64,
    h: float,
    n: int,
    m: int,
    theta_idx: npt.NDArray[np.int64] | None = None,
    u_derivs: F64 | None = None,
) -> F64:
    """ẑ per sample of ẑ' = Â ẑ + β̂ u + L (ȳ − C ẑ), Â, β̂ from θ̂ (rows of `theta`), L =
    gains[gain_idx]; NaN where gain_idx < 0. A run (re)starts at ẑ = [ȳ, 0 … 0]. Trapezoidal
    rule: A-stable, so large gains (|eig(A − LC)| h ≫ 1) cannot make it diverge.

    θ̂ of sample k is theta[theta_idx[k]] (default: row k). With `u_derivs` (columns u, u', …,
    u^(m-1)) the output is converted to [y, y', …, y^(n-1)] (realization.py); without, ẑ."""
    N = np.asarray(u).shape[0]
    idx = np.arange(N, dtype=np.int64) if theta_idx is None else theta_idx
    ud = np.asarray(u, dtype=np.float64)[:, None] if u_derivs is None else u_derivs
    z: F64 = np.empty((N, int(n)))
    observe_into(
        z, ObserverState(int(n)), theta, idx, gain_idx, gains, ud, ybar, h, int(n), int(m),
        u_derivs is not None, 0,
    )  # fmt: skip
    return z

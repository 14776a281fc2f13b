"""State-space realization of the regressor model for the hybrid observer (eqs. 14–17).

For y⁽ⁿ⁾ = Σ aᵢ y⁽ⁱ⁾ + Σ bⱼ u⁽ʲ⁾ (plus sign, method.md §1) with input-derivative terms (m > 0),
use z₁ = y, z_{k+1} = z_k' − β_k u (method.md §6):

    z' = A z + β u,  y = C z,  A = companion (ones above the diagonal, last row [a0 … a_{n-1}]),
    β_{n-p} = b_p + Σ_{i=p+1}^{n-1} a_i β_{i-p}   for p = n-1, …, 0   (b_p = 0 for p > m),

so that y⁽ᵏ⁾ = z_{k+1} + Σ_{j=1}^{k} β_j u⁽ᵏ⁻ʲ⁾. For m = 0, β = [0 … 0, b0]: the paper's (16)–(17).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


def betas(theta: F64, n: int, m: int) -> F64:
    """β₁ … βₙ for every row of θ = [a0 … a_{n-1}, b0 … b_m]; shape (..., n)."""
    theta = np.asarray(theta, dtype=np.float64)
    a = theta[..., :n]
    b = np.zeros((*theta.shape[:-1], n))
    b[..., : m + 1] = theta[..., n : n + m + 1]
    beta = np.zeros((*theta.shape[:-1], n + 1))  # beta[..., k] = β_k, index 0 unused
    for p in range(n - 1, -1, -1):  # loops over the order, not over samples
        acc = b[..., p].copy()
        for i in range(p + 1, n):
            acc += a[..., i] * beta[..., i - p]
        beta[..., n - p] = acc
    return beta[..., 1:]


def companion(a: F64) -> F64:
    """A of z' = A z + β u for one parameter row a = [a0 … a_{n-1}]."""
    n = a.shape[-1]
    A = np.zeros((n, n))
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    A[-1, :] = a
    return A


def output_derivatives(z: F64, theta: F64, u_derivs: F64, n: int, m: int) -> F64:
    """[y, y', …, y⁽ⁿ⁻¹⁾] from z: y⁽ᵏ⁾ = z_{k+1} + Σ_{j=1}^{k} β_j u⁽ᵏ⁻ʲ⁾.

    `u_derivs[:, d]` is u⁽ᵈ⁾ (only orders < m are ever needed, since β_j = 0 for j < n - m).
    """
    beta = betas(theta, n, m)
    x = z.copy()
    for k in range(1, n):
        for j in range(1, k + 1):
            d = k - j
            if d < u_derivs.shape[1]:
                x[:, k] += beta[:, j - 1] * u_derivs[:, d]
    return x

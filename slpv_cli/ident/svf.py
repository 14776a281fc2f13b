"""State-variable filter, eqs. (7)–(9) (method.md §2); its design, eq. (4), is filter_design.py.

F(s) = 1 / (1 + λ1 s + … + λp s^p), realized in controllable canonical form so that the states
are yf_i = s^i F(s) y, i = 0 … p-1. Y = yf_n = s^n F(s) y (eq. 9 when n = p).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from slpv_cli.filter_design import filter_poles
from slpv_cli.ident.kernels import lti_states, svf_regressor

F64 = npt.NDArray[np.float64]


def filter_matrices(lambdas: F64) -> tuple[F64, F64]:
    """Controllable canonical form of eqs. (7)–(8): companion A with last row
    [-1/λp, -λ1/λp, …, -λ_{p-1}/λp] and b = [0 … 0, 1/λp]ᵀ."""
    p = len(lambdas)
    lam = np.concatenate([[1.0], lambdas])  # λ0 = 1
    A = np.zeros((p, p))
    A[np.arange(p - 1), np.arange(1, p)] = 1.0
    A[-1, :] = -lam[:p] / lam[p]
    b = np.zeros(p)
    b[-1] = 1.0 / lam[p]
    return A, b


def impulse_response(lambdas: F64, t: F64) -> F64:
    """f(t) = e0ᵀ exp(A t) b, the impulse response of F(s), on a uniform grid t (t[0] = 0).

    Stepped with the exact transition matrix exp(A Δt) (one compiled pass), so repeated poles —
    e.g. λ = [0.4, 0.04], (1 + s/5)² — need no eigen-decomposition."""
    A, b = filter_matrices(lambdas)
    p = len(lambdas)
    if t.size < 2:
        return np.asarray([float(b[0])] * t.size, dtype=np.float64)
    dt = float(t[1] - t[0])
    Phi = scipy.linalg.expm(A * dt)
    impulse = np.zeros(t.size)
    impulse[0] = 1.0
    # x_{k+1} = Φ x_k + b w_k with w = δ: x_{k+1} = Φ^k b = exp(A t_k) b
    states = lti_states(Phi, b, np.zeros(p), np.concatenate([impulse, [0.0]]))
    return np.ascontiguousarray(states[1:, 0])


def impulse_norms(lambdas: F64) -> tuple[float, float]:
    """(‖f‖1, sup|f|). For ωc = 9: ‖f‖1 ≈ 1.198 and sup|f| ≈ 3.6391 — the value the paper prints
    as ‖f‖1 (method.md §2, *checked*)."""
    slow = float(np.min(np.abs(filter_poles(lambdas).real)))
    fast = float(np.max(np.abs(filter_poles(lambdas))))
    horizon = 60.0 / slow  # exp(-60) of the slowest mode remains
    count = int(min(4_000_000, max(200_000, 200 * horizon * fast)))
    t = np.linspace(0.0, horizon, count)
    f = impulse_response(lambdas, t)
    absf = np.abs(f)
    l1 = float(np.sum((absf[1:] + absf[:-1]) * 0.5 * np.diff(t)))
    return l1, float(absf.max())


@dataclass(frozen=True)
class DiscreteFilter:
    """x_{k+1} = Ad x_k + B0 w_k + B1 w_{k+1} (B1 = 0 except for FOH)."""

    Ad: F64
    B0: F64
    B1: F64
    method: str


def discretize(lambdas: F64, h: float, method: str) -> DiscreteFilter:
    """Forward Euler (the paper's), exact zero-order hold, or exact first-order (triangle) hold."""
    A, b = filter_matrices(lambdas)
    p = len(lambdas)
    if method == "euler":
        return DiscreteFilter(np.eye(p) + h * A, h * b, np.zeros(p), method)
    if method == "zoh":
        M = np.zeros((p + 1, p + 1))
        M[:p, :p] = A
        M[:p, p] = b
        E = scipy.linalg.expm(M * h)
        return DiscreteFilter(E[:p, :p], E[:p, p].copy(), np.zeros(p), method)
    if method == "foh":
        return first_order_hold(A, b, h)
    raise ValueError(f"unknown discretization {method!r}")


def first_order_hold(A: F64, b: F64, h: float) -> DiscreteFilter:
    """Exact discretization of x' = A x + b w for w linear between samples (triangle hold)."""
    p = A.shape[0]
    M = np.zeros((p + 2, p + 2))
    M[:p, :p] = A * h
    M[:p, p] = b * h
    M[p, p + 1] = 1.0
    E = scipy.linalg.expm(M)
    phi, gam1, gam2 = E[:p, :p], E[:p, p], E[:p, p + 1]
    return DiscreteFilter(phi, gam1 - gam2, gam2.copy(), "foh")


def filter_signal(w: F64, filt: DiscreteFilter) -> F64:
    """States yf_0 … yf_{p-1} at every sample (zero initial state), shape (N, p)."""
    return lti_states(filt.Ad, filt.B0, filt.B1, np.ascontiguousarray(w, dtype=np.float64))


def filtered_regressor(
    y: F64, u: F64, lambdas: F64, n: int, m: int, filt: DiscreteFilter
) -> tuple[F64, F64]:
    """(Y, Ψ) of eq. (5): Y = yf_n, Ψ = [yf_0 … yf_{n-1}, uf_0 … uf_m], shape (N,), (N, r).

    When n = p, Y comes from eq. (9): yf_p = (y - yf_0 - λ1 yf_1 - … - λ_{p-1} yf_{p-1}) / λp.
    """
    lam = np.concatenate([[1.0], lambdas])
    return svf_regressor(filt.Ad, filt.B0, filt.B1, lam, y, u, n, m)

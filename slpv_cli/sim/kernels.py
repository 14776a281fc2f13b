"""Compiled integration kernel of the switched-LPV simulator (see :mod:`slpv_cli.sim.simulate`).

The plant, in output-derivative coordinates x = [y, y', …, y^(n-1)] and with the plus sign of
eq. (2) of the paper (method.md §1)::

    x_i' = x_{i+1}                                         (i < n - 1)
    x_{n-1}' = Σ_i (a_i(σ,ρ(t)) + aδ_i) x_i + Σ_j b_j(σ,ρ(t)) u^(j)(t) + b0(σ,ρ(t)) ν1_k

with θ_σ(ρ) = nominal[σ] + gain[σ]·ρ, ρ(t) = A_ρ sin(ω_ρ t + φ_ρ) and
u(t) = Σ_k A_k sin(ω_k t + φ_k) (so u^(j) is analytic). Over the sample interval [t_k, t_{k+1})
the mode σ_k and the actuator noise ν1_k are constant; classical RK4 runs ``substeps`` equal steps
per interval with ρ and u^(j) evaluated at the stage times. All discontinuities (switches, noise
steps) sit on step boundaries, so the scheme keeps its fourth order.

The sines at the stage times are advanced by exact rotations of (sin, cos) by ω·dt/2 from values
computed directly at every sample time t_k (at most 2·substeps - 1 rotations, error ~1e-15): it
costs a fraction of calling sin and cos at every stage and leaves the accuracy unchanged.

Only the sequential recursion lives here: numba-compiled, no Python loop per sample.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["integrate_companion"]


@njit(cache=True, inline="always")
def _signals(
    sin_f: NDArray[np.float64],
    cos_f: NDArray[np.float64],
    apw: NDArray[np.float64],
    rho_amp: float,
    m: int,
    out: NDArray[np.float64],
) -> None:
    """out = [ρ, u, u', …, u^(m)] from sin/cos of every frequency (index 0 is ρ)."""
    out[0] = rho_amp * sin_f[0]
    for j in range(m + 1):
        acc = 0.0
        q = j & 3  # d^j/dt^j sin(ω t + φ) = ω^j sin(ω t + φ + jπ/2): cycles s, c, -s, -c
        for f in range(1, sin_f.shape[0]):
            if q == 0:
                acc += apw[f, j] * sin_f[f]
            elif q == 1:
                acc += apw[f, j] * cos_f[f]
            elif q == 2:
                acc -= apw[f, j] * sin_f[f]
            else:
                acc -= apw[f, j] * cos_f[f]
        out[1 + j] = acc


@njit(cache=True)
def integrate_companion(
    times: NDArray[np.float64],
    mode_index: NDArray[np.int64],
    nominal: NDArray[np.float64],
    gain: NDArray[np.float64],
    a_delta: NDArray[np.float64],
    n: int,
    m: int,
    rho_amp: float,
    rho_omega: float,
    rho_phase: float,
    in_amp: NDArray[np.float64],
    in_omega: NDArray[np.float64],
    in_phase: NDArray[np.float64],
    nu1: NDArray[np.float64],
    substeps: int,
) -> NDArray[np.float64]:
    """Integrate the plant from x(times[0]) = 0; return X of shape (n, N), X[:, k] = x(times[k]).

    Parameters
    ----------
    times : (N,) strictly increasing sample times (s).
    mode_index : (N,) mode of the interval [times[k], times[k+1]) (row of ``nominal``/``gain``).
    nominal, gain : (q, n+m+1) θ_σ(ρ) = nominal[σ] + gain[σ] ρ, order [a0..a_{n-1}, b0..b_m].
    a_delta : (n,) constant uncertainty added to a_i in the plant.
    rho_amp, rho_omega, rho_phase : ρ(t) = rho_amp sin(rho_omega t + rho_phase).
    in_amp, in_omega, in_phase : (K,) u(t) = Σ in_amp sin(in_omega t + in_phase).
    nu1 : (N,) actuator noise, constant over [times[k], times[k+1]), enters as b0 ν1.
    substeps : RK4 steps per sample interval.
    """
    N = times.shape[0]
    K = in_amp.shape[0]
    F = K + 1  # frequency 0 is rho, 1..K the input
    X = np.zeros((n, N))
    if N == 0:
        return X

    omega = np.empty(F)
    phase = np.empty(F)
    omega[0] = rho_omega
    phase[0] = rho_phase
    # apw[f, j] = A_f ω_f^j: amplitude of u^(j) contributed by input frequency f
    apw = np.zeros((F, m + 1))
    for f in range(1, F):
        omega[f] = in_omega[f - 1]
        phase[f] = in_phase[f - 1]
        sc = in_amp[f - 1]
        for j in range(m + 1):
            apw[f, j] = sc
            sc *= omega[f]

    x = np.zeros(n)
    xs = np.zeros(n)
    k1 = np.zeros(n)
    k2 = np.zeros(n)
    k3 = np.zeros(n)
    k4 = np.zeros(n)
    row = np.zeros(n)
    nom = np.zeros(n + m + 1)
    gn = np.zeros(n + m + 1)
    sin_f = np.empty(F)  # running sin/cos of ω_f t + φ_f
    cos_f = np.empty(F)
    sin_next = np.empty(F)  # exact values at the end of the current interval
    cos_next = np.empty(F)
    cd = np.empty(F)  # rotation by ω_f dt / 2
    sd = np.empty(F)
    # signal vectors: [rho, u, u', ..., u^(m)] at the start, middle and end of a step
    sig_a = np.zeros(m + 2)
    sig_m = np.zeros(m + 2)
    sig_b = np.zeros(m + 2)

    for f in range(F):
        arg = omega[f] * times[0] + phase[f]
        sin_next[f] = math.sin(arg)
        cos_next[f] = math.cos(arg)
    _signals(sin_next, cos_next, apw, rho_amp, m, sig_a)

    dt_prev = -1.0
    last_mode = -1
    for k in range(N - 1):
        t1 = times[k + 1]
        dt = (t1 - times[k]) / substeps
        mode = mode_index[k]
        nu = nu1[k]
        if mode != last_mode:
            for p in range(n + m + 1):
                nom[p] = nominal[mode, p]
                gn[p] = gain[mode, p]
            last_mode = mode
        if abs(dt - dt_prev) > 1e-9 * dt:
            # (a stale dt moves a stage time by <= substeps * 1e-9 dt = 1e-9 h: nothing; the
            # sample times themselves are only known to ~1e-13 s after an hour)
            for f in range(F):
                cd[f] = math.cos(0.5 * dt * omega[f])
                sd[f] = math.sin(0.5 * dt * omega[f])
            dt_prev = dt
        for f in range(F):
            sin_f[f] = sin_next[f]
            cos_f[f] = cos_next[f]
            arg = omega[f] * t1 + phase[f]
            sin_next[f] = math.sin(arg)
            cos_next[f] = math.cos(arg)

        for s in range(substeps):
            # advance sin/cos to the middle of the step, then to its end (exact at the sample)
            for f in range(F):
                sv = sin_f[f]
                cv = cos_f[f]
                sin_f[f] = sv * cd[f] + cv * sd[f]
                cos_f[f] = cv * cd[f] - sv * sd[f]
            _signals(sin_f, cos_f, apw, rho_amp, m, sig_m)
            if s == substeps - 1:
                for f in range(F):
                    sin_f[f] = sin_next[f]
                    cos_f[f] = cos_next[f]
            else:
                for f in range(F):
                    sv = sin_f[f]
                    cv = cos_f[f]
                    sin_f[f] = sv * cd[f] + cv * sd[f]
                    cos_f[f] = cv * cd[f] - sv * sd[f]
            _signals(sin_f, cos_f, apw, rho_amp, m, sig_b)

            # stage 1 at the start of the step
            rho = sig_a[0]
            acc = (nom[n] + gn[n] * rho) * (sig_a[1] + nu)
            for j in range(1, m + 1):
                acc += (nom[n + j] + gn[n + j] * rho) * sig_a[1 + j]
            for i in range(n):
                acc += (nom[i] + gn[i] * rho + a_delta[i]) * x[i]
            for i in range(n - 1):
                k1[i] = x[i + 1]
            k1[n - 1] = acc
            # stages 2 and 3 at the middle
            rho = sig_m[0]
            g = (nom[n] + gn[n] * rho) * (sig_m[1] + nu)
            for j in range(1, m + 1):
                g += (nom[n + j] + gn[n + j] * rho) * sig_m[1 + j]
            for i in range(n):
                row[i] = nom[i] + gn[i] * rho + a_delta[i]
            acc = g
            for i in range(n):
                xs[i] = x[i] + 0.5 * dt * k1[i]
                acc += row[i] * xs[i]
            for i in range(n - 1):
                k2[i] = xs[i + 1]
            k2[n - 1] = acc
            acc = g
            for i in range(n):
                xs[i] = x[i] + 0.5 * dt * k2[i]
                acc += row[i] * xs[i]
            for i in range(n - 1):
                k3[i] = xs[i + 1]
            k3[n - 1] = acc
            # stage 4 at the end
            rho = sig_b[0]
            acc = (nom[n] + gn[n] * rho) * (sig_b[1] + nu)
            for j in range(1, m + 1):
                acc += (nom[n + j] + gn[n + j] * rho) * sig_b[1 + j]
            for i in range(n):
                xs[i] = x[i] + dt * k3[i]
                acc += (nom[i] + gn[i] * rho + a_delta[i]) * xs[i]
            for i in range(n - 1):
                k4[i] = xs[i + 1]
            k4[n - 1] = acc
            for i in range(n):
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            # the end of this step is the start of the next one
            for j in range(m + 2):
                sig_a[j] = sig_b[j]
        for i in range(n):
            X[i, k + 1] = x[i]
    return X

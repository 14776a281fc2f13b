"""Simulate a switched-LPV plant and produce a log with its ground truth.

The model (plus sign of eq. (2) of the paper, method.md §1)::

    y^(n) = Σ_{i<n} a_i(σ,ρ) y^(i) + Σ_{j≤m} b_j(σ,ρ) u^(j) + ε,
    θ_σ(ρ) = c0_σ + c1_σ·ρ  for every parameter θ = [a0 … a_{n-1}, b0 … b_m],
    ε = Σ_i aδ_i y^(i) + b0(σ,ρ)·ν1      (the paper's Section 5: aδ_i = 0.2),

with ρ(t) = A_ρ sin(ω_ρ t + φ_ρ) and u(t) = Σ_k A_k sin(ω_k t + φ_k).

Numerics
--------
The plant is integrated in output-derivative coordinates x = [y, y', …, y^(n-1)],
x' = A(t) x + e_n (Σ_j b_j u^(j)(t) + b0 ν1), A the companion matrix with last row
[a0 + aδ0, …, a_{n-1} + aδ_{n-1}], from x(0) = 0, by classical RK4 with ``substeps`` equal steps
per sample interval; ρ(t) and the input derivatives u^(j)(t) are analytic and evaluated at the
stage times. Over [t_k, t_{k+1}) the mode σ_k and the actuator noise ν1_k are constant, so every
discontinuity sits on a step boundary. The kernel is
:func:`slpv_cli.sim.kernels.integrate_companion` (numba). On the paper's example at h = 1 ms the
integration error is ≤ 4e-12 relative (substeps = 10, against DOP853 at rtol 1e-13; 10 and 40
substeps agree to 5e-14), far below the noise.

Time grid and schedule
----------------------
Samples t_k = k·h, k = 0 … N-1, N = ⌊duration / h⌋ (so t ∈ [0, duration)). A schedule entry
(start, mode) is rounded to the nearest sample k_s = round(start / h); the mode applies to the
intervals [t_k, t_{k+1}) for k ≥ k_s up to the next entry, and the logged ``sigma`` at sample k is
the mode of the interval that starts there (so ``sigma`` changes exactly at sample k_s). The first
entry must round to sample 0; entries must round to strictly increasing samples < N.

Noise and log imperfections
---------------------------
Random numbers come from ``np.random.default_rng(seed).spawn(4)``: independent streams for ν1, ν2,
the jitter and the drops, so switching one of them on or off leaves the others' realizations
unchanged.

- ν1 (``input_noise_std``): actuator noise, N(0, std²), one value per sample held over the sample
  interval; it enters the plant as b0·ν1 and is **not** in the logged ``u``.
- ν2 (``output_noise_std``): N(0, std²) added to the logged ``y`` only.
- ``jitter_std``: the samples are really taken at t_k + e_k (e_0 = 0, e_k ~ N(0, std²) clipped to
  ±0.45 h so the order is kept; std ≤ 0.25 h is required) and stamped with that time. The plant is
  integrated over the irregular intervals and *every* column (u, y, ρ, x, θ) is evaluated at the
  logged, jittered t: the rows stay exactly consistent.
- ``drop_fraction``: round(fraction·N) samples, chosen uniformly without replacement, are removed
  (each drop is a single sample; neighbours may both drop by chance).
- ``gaps``: rows with start ≤ t < end are removed (a logging outage). Drops and gaps only remove
  rows; the plant keeps running underneath.

Columns returned by :func:`simulate`
------------------------------------
``t`` (s), ``u`` (the clean input), ``y`` (x0 + ν2), ``sigma`` (mode names, numpy str array),
``sigma_index`` (int, index into ``spec.modes``), ``rho``, ``x0`` … ``x{n-1}`` (the true plant state
y, y', …, y^(n-1): it includes the response to ν1 and aδ, but not ν2), ``theta_a0`` …
``theta_a{n-1}``, ``theta_b0`` … ``theta_b{m}``: the true θ_σ(ρ) = nominal + rho_gain·ρ of the
active mode, **without** aδ (aδ is the uncertainty of the paper's ε, not part of the mode's θ; the
boxes Ωσ bound this θ).

The ``[simulation]`` table and its parsing (:func:`spec_from_config`, :class:`SimSpec`) are in
:mod:`slpv_cli.sim.spec`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from slpv_cli.errors import ConfigError
from slpv_cli.sim.kernels import integrate_companion
from slpv_cli.sim.spec import SimMode, SimSpec, parameter_names, spec_from_config

__all__ = ["SimMode", "SimSpec", "parameter_names", "simulate", "spec_from_config"]

_JITTER_CLIP = 0.45  # |e_k| <= _JITTER_CLIP * sample_time


def simulate(spec: SimSpec) -> dict[str, NDArray[Any]]:
    """Simulate ``spec`` and return the log columns with their ground truth.

    Returns
    -------
    dict of 1-D arrays of equal length, in this order: ``t``, ``u``, ``y``, ``sigma`` (str),
    ``sigma_index`` (int64), ``rho``, ``x0`` … ``x{n-1}``, ``theta_a0`` … ``theta_b{m}``. See the
    module docstring: x is the true state incl. ν1 and aδ, θ excludes aδ, y = x0 + ν2.

    Raises
    ------
    ConfigError
        if the simulated log would not fit in memory, if the plant diverges (non-finite state:
        a mode is unstable for these parameters), or if drops and gaps remove every sample.
    """
    spec.check_memory()
    n, m = spec.n, spec.m
    N = spec.num_samples
    h = spec.sample_time
    rng_nu1, rng_nu2, rng_jitter, rng_drop = np.random.default_rng(spec.seed).spawn(4)

    t = np.arange(N, dtype=np.float64) * h
    if spec.jitter_std > 0:
        e = rng_jitter.normal(0.0, spec.jitter_std, N)
        e[0] = 0.0
        t += np.clip(e, -_JITTER_CLIP * h, _JITTER_CLIP * h)

    names = [mode.name for mode in spec.modes]
    mode_of = {name: i for i, name in enumerate(names)}
    sigma_index = np.empty(N, dtype=np.int64)
    for k, (_, name) in zip(spec.switch_samples(), spec.schedule, strict=True):
        sigma_index[k:] = mode_of[name]

    nominal = np.ascontiguousarray(np.stack([mode.nominal for mode in spec.modes]))
    gain = np.ascontiguousarray(np.stack([mode.rho_gain for mode in spec.modes]))
    amp = np.asarray(spec.input_amplitudes, dtype=np.float64)
    omega = np.asarray(spec.input_omegas, dtype=np.float64)
    phase = np.asarray(spec.input_phases, dtype=np.float64)
    # (no draw when the std is 0: the streams are independent, nothing else shifts)
    nu1 = rng_nu1.normal(0.0, spec.input_noise_std, N) if spec.input_noise_std > 0 else np.zeros(N)

    X = integrate_companion(
        t,
        sigma_index,
        nominal,
        gain,
        np.ascontiguousarray(spec.a_delta, dtype=np.float64),
        n,
        m,
        float(spec.rho_amplitude),
        float(spec.rho_omega),
        float(spec.rho_phase),
        amp,
        omega,
        phase,
        nu1,
        int(spec.substeps),
    )
    bad = ~np.isfinite(X).all(axis=0)
    if bad.any():
        k_bad = int(np.argmax(bad))
        raise ConfigError(
            f"simulation.modes: the plant diverged (non-finite state at t = {t[k_bad]:.6g} s, "
            f"mode {names[sigma_index[k_bad]]!r}); the parameters give an unstable system"
        )

    rho = spec.rho_amplitude * np.sin(spec.rho_omega * t + spec.rho_phase)
    u = np.zeros(N)
    for a_k, w_k, p_k in zip(amp, omega, phase, strict=True):
        u += a_k * np.sin(w_k * t + p_k)
    y = X[0].copy()
    if spec.output_noise_std > 0:
        y += rng_nu2.normal(0.0, spec.output_noise_std, N)

    keep = np.ones(N, dtype=bool)
    n_drop = round(spec.drop_fraction * N)
    if n_drop > 0:
        keep[rng_drop.choice(N, size=n_drop, replace=False)] = False
    for t0, t1 in spec.gaps:
        keep &= ~((t >= t0) & (t < t1))
    if not keep.any():
        raise ConfigError("simulation.gaps: drops and gaps remove every sample")

    out: dict[str, NDArray[Any]] = {
        "t": t,
        "u": u,
        "y": y,
        "sigma": np.asarray(names, dtype=np.str_)[sigma_index],
        "sigma_index": sigma_index,
        "rho": rho,
    }
    for i in range(n):
        out[f"x{i}"] = X[i]
    for p, pname in enumerate(parameter_names(n, m)):
        out[f"theta_{pname}"] = nominal[sigma_index, p] + gain[sigma_index, p] * rho
    if not keep.all():
        out = {key: col[keep] for key, col in out.items()}
    return out

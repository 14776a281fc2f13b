"""The two-filter split likelihood (offline/innovation.py) against an independent slow
implementation: one plain Kalman filter per candidate split, run over the whole span with the
old mode's model before τ and the new mode's from τ on (the state carried across), and the
locator against simulated truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from slpv_cli.ident.svf import first_order_hold
from slpv_cli.observer.realization import betas, companion
from slpv_cli.offline.innovation import (
    expm_batch,
    locate_by_innovations,
    mode_model,
    posterior_median,
    split_loglik,
)
from slpv_cli.sim.simulate import simulate, spec_from_config


def _slow_split(y, u, theta_old, theta_new, n, m, h, q, R, tau, P0):
    """log p(y) for the switch at τ: a textbook Kalman filter, one model change at τ, the
    plant's y, y', … continuous across it (the realization's state shifted when m > 0)."""
    mats = []
    for th in (theta_old, theta_new):
        A = companion(np.asarray(th[:n]))
        beta = betas(np.asarray(th), n, m)
        d = first_order_hold(A, beta, h)
        Qc = np.zeros((n, n))
        Qc[-1, -1] = 1.0
        Qd = scipy.integrate.quad_vec(
            lambda s, A=A, Qc=Qc: scipy.linalg.expm(A * s) @ Qc @ scipy.linalg.expm(A.T * s), 0, h
        )[0]
        mats.append((d.Ad, d.B0, d.B1, q * Qd, beta))
    x = np.zeros(n)
    x[0] = y[0]
    P = P0.copy()
    ll = 0.0
    du = np.gradient(u, h)
    for k in range(y.size):
        if k == tau and m > 0:  # y⁽ʲ⁾ continuous: z_new = z_old + Σ (β_old − β_new) u⁽⁾
            d_beta = mats[0][4] - mats[1][4]
            derivs = [u, du]
            for i in range(1, n):
                for j in range(1, i + 1):
                    x[i] += d_beta[j - 1] * derivs[i - j][k]
        S = P[0, 0] + R
        v = y[k] - x[0]
        ll += -0.5 * (math.log(2 * math.pi * S) + v * v / S)
        K = P[:, 0] / S
        x = x + K * v
        P = P - np.outer(K, P[0, :])
        if k == y.size - 1:
            break
        F, G0, G1, Q, _ = mats[0] if k < tau else mats[1]
        x = F @ x + G0 * u[k] + G1 * u[k + 1]
        P = F @ P @ F.T + Q
    return ll


@pytest.mark.parametrize(
    ("n", "m", "theta_old", "theta_new"),
    [
        (3, 0, [-5.0, -2.0, -9.0, 4.0], [-11.0, -6.0, -17.0, 14.0]),
        (2, 1, [-4.0, -2.5, 2.0, 1.0], [-10.0, -4.5, 6.0, 3.0]),
    ],
)
def test_split_likelihood_equals_one_filter_per_split(n, m, theta_old, theta_new):
    rng = np.random.default_rng(3)
    h, M = 0.001, 600
    t = np.arange(M) * h
    u = np.sin(7 * t) + 0.5 * np.sin(23 * t)
    y = 0.3 * np.sin(3 * t) + 0.05 * rng.standard_normal(M)
    q, R = 0.05, 0.0025
    old = mode_model(np.array(theta_old), n, m, h, np.zeros(M, dtype=np.int64))
    new = mode_model(np.array(theta_new), n, m, h, np.zeros(M, dtype=np.int64))
    assert old is not None and new is not None
    lo, hi = 200, 420
    fast = split_loglik(y, u, np.ones(M, dtype=bool), old, new, q, q, R, lo, hi, h)
    sy = max(float(np.std(y)), math.sqrt(R))
    P0 = np.diag((100.0 * sy * old.scale) ** 2)
    for tau in (200, 271, 350, 420):
        slow = _slow_split(y, u, theta_old, theta_new, n, m, h, q, R, tau, P0)
        assert fast[tau - lo] == pytest.approx(slow, rel=1e-7, abs=1e-6)


def test_expm_batch_matches_scipy():
    rng = np.random.default_rng(0)
    for scale in (1e-3, 0.3, 40.0):
        M = rng.standard_normal((4, 5, 5)) * scale
        ref = np.stack([scipy.linalg.expm(x) for x in M])
        # normwise relative error per matrix (the measure expm's accuracy is stated in)
        err = np.abs(expm_batch(M) - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
        assert np.all(err < 1e-11)


def test_locates_a_switch_of_the_paper_system_at_its_noise():
    """The paper's two modes at the paper's noise (input and output variance 0.003): the split
    of greatest likelihood within 30 ms of the truth, inside its interval."""
    sim = {
        "duration": 8.0,
        "sample_time": 0.001,
        "seed": 5,
        "input_noise_std": 0.05477,
        "output_noise_std": 0.05477,
        "rho": {"amplitude": 0.0, "omega": 0.1},
        "input": {"amplitudes": [3, 3, 3], "omegas": [10, 1, 0.1]},
        "modes": [
            {"name": "1", "a0": [-5, 0], "a1": [-2, 0], "a2": [-9, 0], "b0": [4, 0]},
            {"name": "2", "a0": [-11, 0], "a1": [-6, 0], "a2": [-17, 0], "b0": [14, 0]},
        ],
        "schedule": [{"start": 0.0, "mode": "1"}, {"start": 4.2, "mode": "2"}],
    }
    cols = simulate(spec_from_config(sim, 3, 0))
    y, u = cols["y"], cols["u"]
    M = y.size
    blk = np.zeros(M, dtype=np.int64)
    old = mode_model(np.array([-5.0, -2.0, -9.0, 4.0]), 3, 0, 0.001, blk)
    new = mode_model(np.array([-11.0, -6.0, -17.0, 14.0]), 3, 0, 0.001, blk)
    assert old is not None and new is not None
    fit = locate_by_innovations(
        y, u, np.ones(M, dtype=bool), old, new, 0.05477**2, 2000, 6000, 0.001
    )
    assert fit is not None
    assert abs(fit.index - 4200) <= 30
    assert fit.lo <= 4200 <= fit.hi
    # correlated noise (κ > 1, ident.noise.noise_kappa): the same split, a wider interval
    wide = locate_by_innovations(
        y, u, np.ones(M, dtype=bool), old, new, 0.05477**2, 2000, 6000, 0.001, kappa=3.0
    )
    assert wide is not None and wide.index == fit.index
    assert wide.lo <= fit.lo and wide.hi >= fit.hi and wide.hi - wide.lo > fit.hi - fit.lo


def test_the_posterior_median_split_is_the_tempered_likelihoods_median() -> None:
    """`posterior_median`: the split below which half of exp((ll − max) / κ) lies — inside a
    broad peak's mass rather than at a narrow spike that is a little higher; on a symmetric
    peak the argmax itself; flatter with a larger κ (the interval's correction)."""
    k = np.arange(1001, dtype=np.float64)
    broad = -0.5 * ((k - 300.0) / 60.0) ** 2  # the mass of the evidence
    spiky = broad.copy()
    spiky[800] = 0.5  # a one-sample spike 0.5 above the broad peak's top
    assert int(np.argmax(spiky)) == 800
    med = posterior_median(spiky, float(spiky.max()), 1.0)
    assert abs(med - 300) <= 5  # the spike's weight is one sample's
    assert posterior_median(broad, float(broad.max()), 1.0) == 300
    skew = np.where(k < 300, -((300.0 - k) / 20.0), -((k - 300.0) / 200.0))  # a long right tail
    m1 = posterior_median(skew, 0.0, 1.0)
    m4 = posterior_median(skew, 0.0, 4.0)
    w = np.exp(skew)
    want = int(np.searchsorted(np.cumsum(w), 0.5 * w.sum()))
    assert m1 == want and 300 < m1 < m4

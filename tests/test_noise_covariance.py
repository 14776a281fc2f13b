"""The noise covariances of Ψ and Y (ident/noise.py) against white noise run through the filter,
and the log-based noise-variance estimate."""

from __future__ import annotations

import numpy as np
import pytest

from slpv_cli.filter_design import butterworth_lambdas
from slpv_cli.ident.noise import noise_variance, regressor_noise
from slpv_cli.ident.svf import discretize, filtered_regressor


@pytest.mark.parametrize("disc", ["euler", "zoh", "foh"])
def test_regressor_noise_matches_simulated_white_noise(disc: str) -> None:
    lam = butterworth_lambdas(3, 9.0)
    filt = discretize(lam, 1e-3, disc)
    rng = np.random.default_rng(0)
    N, std = 600_000, 0.0548
    e = rng.normal(0.0, std, N)
    Y, psi = filtered_regressor(e, np.zeros(N), lam, 3, 0, filt)
    k = slice(5000, None)  # after the filter transient: stationary
    emp = psi[k].T @ psi[k] / psi[k].shape[0]
    emp_y = psi[k].T @ Y[k] / psi[k].shape[0]
    nz = regressor_noise(filt, lam, 3, 0, std**2, 0.0)
    # the dominant entries agree to sampling error (a few %); the rest are ~0 in both
    big = np.abs(nz.psi_psi[:3, :3]) > 1e-3 * np.abs(nz.psi_psi[:3, :3]).max()
    np.testing.assert_allclose(emp[:3, :3][big], nz.psi_psi[:3, :3][big], rtol=0.05)
    big_y = np.abs(nz.psi_y[:3]) > 1e-3 * np.abs(nz.psi_y[:3]).max()
    np.testing.assert_allclose(emp_y[:3][big_y], nz.psi_y[:3][big_y], rtol=0.05)


def test_noise_variance_of_a_smooth_signal_with_white_noise() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(200_000) * 1e-3
    clean = 3 * np.sin(10 * t) + 3 * np.sin(t)
    noisy = clean + rng.normal(0.0, 0.0548, t.size)
    assert noise_variance(noisy) == pytest.approx(0.0548**2, rel=0.03)
    assert noise_variance(clean) < 1e-8


def test_noise_variance_equals_the_plain_formula_with_gaps_and_nans() -> None:
    """The in-place version against the formula as first written (differences touching a
    missing or non-finite sample left out, MAD of the rest)."""
    import math

    from slpv_cli.ident.noise import DIFF_ORDER, MAD_TO_STD, noise_variance

    def plain(x: np.ndarray, missing: np.ndarray, order: int) -> float:
        d = np.diff(x, n=order)
        bad = np.convolve(missing.astype(np.int64), np.ones(order + 1, dtype=np.int64), "valid")
        d = d[bad == 0]
        d = d[np.isfinite(d)]
        mad = float(np.median(np.abs(d - np.median(d))))
        return (MAD_TO_STD * mad) ** 2 / math.comb(2 * order, order)

    rng = np.random.default_rng(8)
    x = np.cumsum(rng.standard_normal(50_000)) * 0.01 + 0.05 * rng.standard_normal(50_000)
    missing = np.zeros(x.size, dtype=bool)
    missing[1000:1040] = True
    missing[rng.integers(0, x.size, 200)] = True
    x[rng.integers(0, x.size, 30)] = np.nan
    for order in (1, 2, DIFF_ORDER):
        assert noise_variance(x, missing, order) == plain(x, missing, order)
        assert noise_variance(x, None, order) == plain(x, np.zeros(x.size, bool), order)
    assert noise_variance(x[:10], None) == 0.0

"""The noise covariances of Ψ and Y (ident/noise.py) against white noise run through the filter,
the log-based noise-variance estimate, and κ, the overstatement of a white-noise likelihood on
noise that resampling has correlated."""

from __future__ import annotations

import numpy as np
import pytest

from slpv_cli.filter_design import butterworth_lambdas
from slpv_cli.ident import noise
from slpv_cli.ident.noise import noise_kappa, noise_variance, regressor_noise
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


def _resampled(clean: np.ndarray, std: float, w: np.ndarray, seed: int) -> np.ndarray:
    """clean + the noise of a log whose samples are each a blend (1 − w, w) of two raw noisy
    ones — what interpolating jittered stamps onto a grid does."""
    raw = np.random.default_rng(seed).normal(0.0, std, clean.size + 1)
    return clean + (1.0 - w) * raw[:-1] + w * raw[1:]


def test_noise_kappa_white_and_resampled() -> None:
    t = np.arange(400_000) * 1e-3
    clean = 3 * np.sin(10 * t) + 3 * np.sin(t)
    white = clean + np.random.default_rng(2).normal(0.0, 0.0548, t.size)
    assert 1.0 <= noise_kappa(white) <= 1.05
    w = np.random.default_rng(3).uniform(0.0, 0.35, t.size)
    # MA(1): γ₀ = E[(1−w)² + w²] σ², γ₁ = E[w] E[1−w] σ²; the white estimate (Δ³) is γ₀ − 1.5 γ₁
    g0 = np.mean((1 - w) ** 2 + w**2)
    g1 = np.mean(w) * np.mean(1 - w)
    want = (g0 + 2 * g1) / (g0 - 1.5 * g1)
    assert noise_kappa(_resampled(clean, 0.0548, w, 4)) == pytest.approx(want, rel=0.1)


def test_noise_kappa_of_a_long_log_reads_spread_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Beyond KAPPA_SAMPLES only evenly spread blocks are read (bounded memory): the same κ to
    sampling error, and the gaps' differences still left out."""
    t = np.arange(300_000) * 1e-3
    clean = 3 * np.sin(10 * t) + 3 * np.sin(t)
    w = np.random.default_rng(5).uniform(0.0, 0.35, t.size)
    x = _resampled(clean, 0.0548, w, 6)
    missing = np.zeros(t.size, dtype=bool)
    missing[1000:1100] = True
    x[missing] = 1e6  # would wreck the estimate if read
    whole = noise_kappa(x, missing)
    monkeypatch.setattr(noise, "KAPPA_SAMPLES", 1 << 16)
    monkeypatch.setattr(noise, "KAPPA_BLOCK", 1 << 10)
    spread = noise_kappa(x, missing)
    assert spread == pytest.approx(whole, rel=0.05)
    assert spread > 1.5


@pytest.mark.parametrize("block", [5, 97, 1 << 18])
def test_noise_variance_by_blocks_is_the_whole_logs(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The differences kept block by block: the same values in the same order as the whole
    log's `np.diff` and mask, with missing samples and non-finite values across block edges."""
    rng = np.random.default_rng(block)
    x = np.cumsum(rng.normal(size=5000)) * 1e-3 + rng.normal(scale=0.05, size=5000)
    x[[96, 97, 1500]] = np.nan
    missing = np.zeros(5000, dtype=bool)
    missing[[0, 4, 5, 194, 2000, 2001, 4999]] = True
    for miss in (None, missing):
        d, keep = noise._differences(x, miss, 3)
        monkeypatch.setattr(noise, "DIFF_BLOCK", block)
        np.testing.assert_array_equal(noise._kept_differences(x, miss, 3), d[keep])
        expected = noise._robust_variance(d[keep].copy()) / 20.0
        assert noise.noise_variance(x, miss) == expected


@pytest.mark.parametrize("block", [5, 97])
def test_noise_variance_selected_by_blocks_is_numpys(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A long log's medians, selected over blocks of differences: the in-memory np.median's
    value to the bit, with gaps, NaN and ties (a quantized signal)."""
    rng = np.random.default_rng(block + 1)
    for x in (
        np.cumsum(rng.normal(size=4000)) * 1e-3 + rng.normal(scale=0.05, size=4000),
        np.round(rng.normal(size=4001) * 20) / 20,  # quantized: many equal differences
    ):
        x[[96, 97, 1500]] = np.nan
        missing = np.zeros(x.size, dtype=bool)
        missing[[0, 4, 5, 194, 2000, 2001]] = True
        for miss in (None, missing):
            for order in (1, 3):
                whole = noise.noise_variance(x, miss, order)
                with monkeypatch.context() as mp:
                    mp.setattr(noise, "SELECT_SAMPLES", 100)
                    mp.setattr(noise, "DIFF_BLOCK", block)
                    assert noise.noise_variance(x, miss, order) == whole
    assert noise.noise_variance(x[:10], None) == 0.0

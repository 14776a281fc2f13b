"""The split likelihood's passes compiled for a fixed state dimension (offline/kalman.py)
against the generic build (n read from the arrays): the same arithmetic, so the same bits, on
random models with θ drifting over blocks, missing samples and every process-noise level;
and mode_model's compiled pass against the numpy and SciPy steps it replaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slpv_cli.ident.svf import first_order_hold
from slpv_cli.observer.realization import betas, companion
from slpv_cli.offline.innovation import Q_GRID, mode_model
from slpv_cli.offline.kalman import kernels


def _case(n: int, m: int, seed: int):
    rng = np.random.default_rng(seed)
    h, M = 0.001, 1500
    # stable poles, a few per block: θ = [a0 … a_{n-1}, b0 … b_m] of Π (s + p_i)
    blocks = 3
    blk = np.arange(M, dtype=np.int64) // (M // blocks)
    thetas = []
    for _ in range(blocks):
        poles = rng.uniform(1.0, 12.0, n)
        coef = np.poly(-poles)[::-1][:n]  # a_i of s^n + … (the model's y⁽ⁿ⁾ = −Σ c_i y⁽ⁱ⁾)
        thetas.append(np.concatenate([-coef, rng.uniform(0.5, 5.0, m + 1)]))
    old = mode_model(np.array(thetas), n, m, h, blk)
    new = mode_model(np.array(thetas)[::-1] * 1.3, n, m, h, blk)
    assert old is not None and new is not None
    t = np.arange(M) * h
    u = np.sin(7 * t) + 0.5 * np.sin(23 * t)
    y = 0.3 * np.sin(3 * t) + 0.05 * rng.standard_normal(M)
    ok = np.ones(M, dtype=bool)
    ok[rng.integers(0, M, 25)] = False
    return old, new, y, u, ok


@pytest.mark.parametrize(("n", "m"), [(1, 0), (2, 1), (3, 0), (4, 2)])
def test_fixed_dimension_passes_equal_the_generic_ones(n: int, m: int) -> None:
    old, new, y, u, ok = _case(n, m, 10 * n + m)
    fast, generic = kernels(n), kernels(0)
    lo, hi, R = 400, 1100, 0.003
    K = hi - lo + 1
    checked = 0
    for q in Q_GRID:  # every level the locator tries
        P0 = np.diag((100.0 * 0.3 * old.scale) ** 2)
        got = []
        for passes in (fast, generic):
            ll, a, A = np.empty(K), np.empty((K, n)), np.empty((K, n, n))
            passes.forward(
                old.F, old.G0, old.G1, q * old.Qd, old.blk, R, y, u, ok, P0, lo, hi, ll, a, A
            )
            Lam, eta, gam = np.empty((K, n, n)), np.empty((K, n)), np.empty(K)
            good = passes.backward(
                new.F, new.G0, new.G1, math.sqrt(q) * new.LQ, new.blk, R, y, u, ok, lo, hi,
                Lam, eta, gam,
            )  # fmt: skip
            out = np.empty(K)
            if good:
                passes.join(ll, a, A, Lam, eta, gam, out)
            got.append((good, ll, a, A, Lam, eta, gam, out))
        assert got[0][0] == got[1][0]
        for x, z in zip(got[0][1:], got[1][1:], strict=True):
            np.testing.assert_array_equal(x, z)
        checked += int(got[0][0] and bool(np.all(np.isfinite(got[0][-1]))))
    assert checked >= len(Q_GRID) - 1  # the comparison covered finite likelihoods


def test_one_build_per_dimension() -> None:
    assert kernels(3) is kernels(3)
    assert kernels(3).forward is not kernels(2).forward


@pytest.mark.parametrize(("n", "m"), [(1, 0), (2, 1), (3, 0), (3, 2), (5, 1)])
def test_mode_model_matches_the_realization_and_the_hold(n: int, m: int) -> None:
    """mode_model's compiled pass against the numpy/SciPy steps it stands for: β as
    observer.realization.betas (the same bits), F and G0 = Γ1 − Γ2, G1 = Γ2 as
    svf.first_order_hold with SciPy's expm (to rounding), LQ the Cholesky factor of Qd with
    its jitter."""
    rng = np.random.default_rng(n * 7 + m)
    h = 0.001
    blocks = 4
    th = np.column_stack(
        [rng.uniform(-12.0, -1.0, (blocks, n)), rng.uniform(0.5, 5.0, (blocks, m + 1))]
    )
    blk = np.repeat(np.arange(blocks, dtype=np.int64), 50)
    model = mode_model(th, n, m, h, blk)
    assert model is not None
    np.testing.assert_array_equal(model.beta, betas(th, n, m))
    for b in range(blocks):  # per block
        ref = first_order_hold(companion(th[b, :n]), betas(th[b], n, m), h)
        np.testing.assert_allclose(model.F[b], ref.Ad, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(model.G0[b], ref.B0, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(model.G1[b], ref.B1, rtol=1e-9, atol=1e-15)
    jitter = 1e-15 * np.max(np.abs(model.Qd)) * np.eye(n)
    np.testing.assert_array_equal(model.LQ, np.linalg.cholesky(model.Qd + jitter))
    np.testing.assert_array_equal(model.blk, blk)
    assert np.all(np.isfinite(model.scale)) and model.scale[0] == 1.0

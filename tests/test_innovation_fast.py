"""The split likelihood's passes compiled for a fixed state dimension (offline/kalman.py)
against the generic build (n read from the arrays), and with the steady-state shortcut
against the full recursion: the same arithmetic, so the same bits, on random models with θ
drifting over blocks, missing samples and every process-noise level; and mode_model's
compiled pass against the numpy and SciPy steps it replaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slpv_cli.ident.svf import first_order_hold
from slpv_cli.observer.realization import betas, companion
from slpv_cli.offline.innovation import Q_GRID, mode_model
from slpv_cli.offline.kalman import kernels


def _case(n: int, m: int, seed: int, M: int = 1500, blocks: int = 3, missing: int = 25):
    rng = np.random.default_rng(seed)
    h = 0.001
    # stable poles, a few per block: θ = [a0 … a_{n-1}, b0 … b_m] of Π (s + p_i)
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
    ok[rng.integers(0, M, missing)] = False
    return old, new, y, u, ok


def _passes(passes, old, new, y, u, ok, q, lo, hi, R=0.003):
    """forward, backward and join of one build: (good, ll, a, A, Λ, η, γ, out)."""
    n = old.F.shape[1]
    K = hi - lo + 1
    P0 = np.diag((100.0 * 0.3 * old.scale) ** 2)
    ll, a, A = np.empty(K), np.empty((K, n)), np.empty((K, n, n))
    passes.forward(old.F, old.G0, old.G1, q * old.Qd, old.blk, R, y, u, ok, P0, lo, hi, ll, a, A)
    Lam, eta, gam = np.empty((K, n, n)), np.empty((K, n)), np.empty(K)
    good = passes.backward(
        new.F, new.G0, new.G1, math.sqrt(q) * new.LQ, new.blk, R, y, u, ok, lo, hi, Lam, eta, gam
    )
    out = np.empty(K)
    if good:
        passes.join(ll, a, A, Lam, eta, gam, out)
    return good, ll, a, A, Lam, eta, gam, out


@pytest.mark.parametrize(
    ("n", "m", "M", "blocks"), [(1, 0, 4000, 2), (2, 1, 10000, 1), (3, 0, 10000, 1)]
)
def test_steady_state_shortcut_equals_the_full_recursion(n, m, M, blocks) -> None:
    """Long spans with one or two blocks, where P and Λ reach a fixed point: the shortcut
    taken (rows of A and Λ repeating exactly) and every output the same bits as the full
    recursion's."""
    old, new, y, u, ok = _case(n, m, 0, M, blocks, missing=3)
    repeats = np.zeros(2, dtype=np.int64)
    for q in (0.1, 1.0, 10.0):  # the fast-converging levels
        steady = _passes(kernels(n), old, new, y, u, ok, q, M // 8, M - M // 8)
        full = _passes(kernels(n, steady=False), old, new, y, u, ok, q, M // 8, M - M // 8)
        assert steady[0] and full[0]
        for x, z in zip(steady[1:], full[1:], strict=True):
            np.testing.assert_array_equal(x, z)
        A, Lam = steady[3], steady[4]
        repeats[0] += int(np.sum(np.all(A[1:] == A[:-1], axis=(1, 2))))
        repeats[1] += int(np.sum(np.all(Lam[1:] == Lam[:-1], axis=(1, 2))))
    assert np.all(repeats > M // 10)  # both fixed points reached: the shortcuts ran


@pytest.mark.parametrize(("n", "m"), [(1, 0), (2, 1), (3, 0), (4, 2)])
def test_fixed_dimension_passes_equal_the_generic_ones(n: int, m: int) -> None:
    old, new, y, u, ok = _case(n, m, 10 * n + m)
    lo, hi = 400, 1100
    checked = 0
    for q in Q_GRID:  # every level the locator tries
        got = []
        for passes in (kernels(n), kernels(0), kernels(0, steady=False)):
            got.append(_passes(passes, old, new, y, u, ok, q, lo, hi))
        for other in got[1:]:
            assert other[0] == got[0][0]
            for x, z in zip(got[0][1:], other[1:], strict=True):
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

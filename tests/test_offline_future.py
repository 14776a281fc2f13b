"""The future-side reading (offline/future.py): windows [a, a + T) with the filter's free
responses eliminated, against a slow per-window least squares, and the property that makes it a
future-only estimate — what the filter carried in from before a does not change θ̂(a)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import excited_uy

from slpv_cli.filter_design import butterworth_lambdas
from slpv_cli.ident.svf import discretize, filtered_regressor
from slpv_cli.offline.freeresp import free_response_basis
from slpv_cli.offline.future import future_windows


def _slow_future(Y: np.ndarray, psi: np.ndarray, g: np.ndarray, a: int, W: int) -> np.ndarray:
    """θ of [Ψ, g] → Y over [a, a + W) by numpy's lstsq (the reference)."""
    X = np.column_stack([psi[a : a + W], g[:W]])
    coef, *_ = np.linalg.lstsq(X, Y[a : a + W], rcond=None)
    return np.asarray(coef[: psi.shape[1]])


@pytest.mark.parametrize(("disc", "n", "m"), [("zoh", 3, 0), ("foh", 2, 1), ("euler", 3, 1)])
def test_future_windows_match_slow_reference(disc: str, n: int, m: int) -> None:
    N, W = 6000, 900
    h = 1e-3
    u, y = excited_uy(N, 4, h)
    p = max(n, m + 1)
    lam = butterworth_lambdas(p, 20.0)
    filt = discretize(lam, h, disc)
    Y, psi = filtered_regressor(y, u, lam, n, m, filt)
    missing = np.zeros(N, dtype=bool)
    missing[3000:3010] = True
    ls = future_windows(Y, psi, missing, filt, W, 0.0, 1e12)
    g = free_response_basis(filt, W)
    for a in (0, 17, 1500, 2100, 3010, 4500, N - W):
        assert ls.valid[a], a
        np.testing.assert_allclose(ls.theta[a], _slow_future(Y, psi, g, a, W), rtol=1e-6, atol=1e-8)
    # windows that touch the missing samples, or run past the end, are not given
    assert not ls.valid[2200:3010].any()
    assert not ls.valid[N - W + 1 :].any()


def test_future_window_ignores_what_came_before() -> None:
    """θ̂(a) must not depend on the data before a: change everything before a (another 'mode',
    a burst), and θ̂ from a on stays the same to rounding."""
    rng = np.random.default_rng(9)
    N, W, a = 8000, 1500, 3000
    h = 1e-3
    t = np.arange(N) * h
    u = np.sin(2 * t) + np.sin(7 * t)
    y = np.sin(1.3 * t) + 0.4 * np.cos(6 * t)
    y2, u2 = y.copy(), u.copy()
    y2[:a] += 5 * rng.standard_normal(a)
    u2[:a] *= -3
    lam = butterworth_lambdas(3, 9.0)
    filt = discretize(lam, h, "zoh")
    missing = np.zeros(N, dtype=bool)
    Y1, P1 = filtered_regressor(y, u, lam, 3, 0, filt)
    Y2, P2 = filtered_regressor(y2, u2, lam, 3, 0, filt)
    th1 = future_windows(Y1, P1, missing, filt, W, 0.0, 1e12).theta
    th2 = future_windows(Y2, P2, missing, filt, W, 0.0, 1e12).theta
    scale = np.abs(th1[a]).max()
    np.testing.assert_allclose(th2[a : a + 500], th1[a : a + 500], atol=1e-6 * scale)
    # the plain filtered signals do differ there: the filter does carry the past in
    assert np.abs(P2[a] - P1[a]).max() > 1e-3


def test_union_of_spans_is_the_count_of_covering_spans_above_zero() -> None:
    """The shortcut's mask (future.py) against the +1/−1 count it replaced, on spans of one
    length around sorted edges (overlapping, adjacent, clipped at both ends, empty)."""
    from slpv_cli.offline.future import _union_of_spans

    rng = np.random.default_rng(3)
    N = 20_000
    for count, before, after in ((0, 10, 5), (1, 10, 5), (40, 300, 50), (400, 300, 50), (7, 0, 0)):
        edges = np.sort(rng.integers(0, N + 1, count)).astype(np.int64)
        edges = np.concatenate([[0], edges, [N]])
        lo, hi = np.clip(edges - before, 0, N), np.clip(edges + after, 0, N)
        mark = np.zeros(N + 1, dtype=np.int64)
        np.add.at(mark, lo, 1)
        np.add.at(mark, hi, -1)
        np.testing.assert_array_equal(_union_of_spans(lo, hi, N), np.cumsum(mark[:N]) > 0)
    assert not _union_of_spans(np.zeros(0, np.int64), np.zeros(0, np.int64), 5).any()


def test_true_runs_are_the_padded_step_runs() -> None:
    from slpv_cli.signal.runs import true_runs

    rng = np.random.default_rng(4)
    for flags in (
        rng.random(1000) < 0.3,
        np.ones(10, dtype=bool),
        np.zeros(10, dtype=bool),
        np.array([True]),
        np.array([True, False, True]),
    ):
        d = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()
        want = list(zip(starts, ends, strict=True))
        starts, ends = true_runs(flags)
        assert list(zip(starts.tolist(), ends.tolist(), strict=True)) == want
    assert all(r.size == 0 for r in true_runs(np.zeros(0, dtype=bool)))


@pytest.mark.parametrize("every", [1, 3, 10, 17])
@pytest.mark.parametrize("N", [1, 2, 9, 10, 100, 1001])
def test_each_sample_takes_the_next_rows_reading(N: int, every: int) -> None:
    from slpv_cli.offline.future import next_row_reading

    rows = np.random.default_rng(N + every).integers(-1, 3, size=-(-N // every)).astype(np.int16)
    nxt = np.minimum((np.arange(N) + every - 1) // every, rows.size - 1)  # the index formula
    got = next_row_reading(rows, every, N)
    assert got.dtype == np.int16
    np.testing.assert_array_equal(got, rows[nxt])


@pytest.mark.parametrize(("every", "W"), [(1, 900), (10, 5000), (7, 20_000)])
def test_future_windows_by_chunks_are_the_whole_call(
    every: int, W: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The kernel called on chunks of starts aligned to its blocks (and to `every`), each with
    the W samples after it: θ̂ and η identical to one call over the log, with a gap, a chunk
    edge inside a window and a log end inside the last chunk."""
    from slpv_cli.ident.kernels import future_ls
    from slpv_cli.ident.windowed_ls import BLOCK, eta_stride
    from slpv_cli.offline import future

    N, h = 150_001, 1e-3
    u, y = excited_uy(N, every, h)
    lam = butterworth_lambdas(3, 9.0)
    filt = discretize(lam, h, "zoh")
    Y, psi = filtered_regressor(y, u, lam, 3, 0, filt)
    wanted = np.ones(N, dtype=bool)
    wanted[N - W + 1 :] = False
    wanted[40_000:41_000] = False
    whole = future_ls(Y, psi, W, wanted, max(W, BLOCK), eta_stride(W), filt.Ad, every)
    monkeypatch.setattr(future, "FUTURE_CHUNK", 1)  # the smallest chunk: one aligned unit
    calls: list[int] = []
    got = future._future_ls_chunks(Y, psi, W, wanted, filt, every, lambda: calls.append(1))
    for a, b in zip(whole, got, strict=True):
        np.testing.assert_array_equal(a, b)
    unit = math.lcm(max(W, BLOCK), every)
    assert len(calls) == -(-N // unit) >= 2


@pytest.mark.parametrize("block", [1, 7, 64, 1 << 20])
def test_label_changes_by_blocks_are_the_whole_diff(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli.offline import future

    monkeypatch.setattr(future, "CHANGE_BLOCK", block)
    rng = np.random.default_rng(block)
    for n in (1, 2, 63, 64, 65, 1000):
        past = np.repeat(rng.integers(-1, 3, n), rng.integers(1, 9, n))[:n].astype(np.int16)
        missing = rng.random(past.size) < 0.05
        f = np.where(missing, -1, past)
        want = np.flatnonzero(f[1:] != f[:-1]) + 1
        np.testing.assert_array_equal(future._label_changes(missing, past), want)

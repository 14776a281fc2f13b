"""Windowed least squares (eq. 6, method.md §3) against a slow per-window reference."""

from __future__ import annotations

import numpy as np
import pytest

from slpv_cli.ident.windowed_ls import BLOCK, eta_stride, sliding_count, solve_windows


def smooth_regressors(N: int, r: int, seed: int, h: float = 1e-3) -> np.ndarray:
    """r random-ish, linearly independent signals: sums of sines plus a little noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * h
    cols = []
    for _ in range(r):
        omegas = rng.uniform(0.3, 25.0, size=4)
        phases = rng.uniform(0, 2 * np.pi, size=4)
        amps = rng.uniform(0.5, 2.0, size=4)
        x = (amps[:, None] * np.sin(omegas[:, None] * t + phases[:, None])).sum(axis=0)
        cols.append(x + rng.normal(0.0, 0.05, N) + rng.uniform(-1, 1))
    return np.column_stack(cols)


def make_case(N: int, r: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed + 1000)
    psi = smooth_regressors(N, r, seed)
    theta = rng.uniform(-10, 10, size=r)
    Y = psi @ theta + rng.normal(0.0, 0.2, N)  # noisy: θ̂ is not exactly θ
    return Y, psi, theta


def reference_window(
    Y: np.ndarray, psi: np.ndarray, k: int, W: int
) -> tuple[np.ndarray, float, float]:
    """θ̂ and η1, η2 of the window of W samples ending at k, from the explicit window."""
    P = psi[k - W + 1 : k + 1]
    y = Y[k - W + 1 : k + 1]
    G = P.T @ P
    theta = np.linalg.solve(G, P.T @ y)
    eig = np.linalg.eigvalsh(G / W)
    return theta, float(eig[0]), float(eig[-1])


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module", params=[4, 3], ids=["r4", "r3"])
def case(request: pytest.FixtureRequest) -> dict[str, object]:
    r = int(request.param)
    N, W = 20_000, 2_000
    Y, psi, theta = make_case(N, r, seed=r)
    usable = np.arange(N) >= W - 1
    hole = slice(9_000, 9_000 + W + 500)  # windows touching a gap: the caller marks them
    usable[hole] = False
    res = solve_windows(Y, psi, W, usable)
    rows = np.flatnonzero(usable)
    ref_theta = np.full((N, r), np.nan)
    ref_eta = np.full((N, 2), np.nan)
    for k in rows:  # the slow reference: one explicit window per sample
        ref_theta[k], ref_eta[k, 0], ref_eta[k, 1] = reference_window(Y, psi, k, W)
    return {
        "r": r,
        "N": N,
        "W": W,
        "Y": Y,
        "psi": psi,
        "theta_true": theta,
        "usable": usable,
        "hole": hole,
        "res": res,
        "ref_theta": ref_theta,
        "ref_eta": ref_eta,
    }


def test_theta_matches_reference_everywhere(case: dict) -> None:
    res, usable = case["res"], case["usable"]
    assert res.valid.sum() == usable.sum()
    np.testing.assert_array_equal(res.valid, usable)
    ref = case["ref_theta"]
    err = np.max(np.abs(res.theta[usable] - ref[usable]), axis=1)
    scale = np.max(np.abs(ref[usable]), axis=1)
    worst = int(np.argmax(err / scale))
    assert err[worst] <= 1e-9 * scale[worst], (
        f"θ̂ differs from the per-window reference by {err[worst] / scale[worst]:.3g} "
        f"(relative) at sample {np.flatnonzero(usable)[worst]}"
    )


def test_theta_matches_lstsq(case: dict) -> None:
    """At a sample of rows, against np.linalg.lstsq on the explicit window (not the normal
    equations)."""
    res, W, Y, psi = case["res"], case["W"], case["Y"], case["psi"]
    rows = np.flatnonzero(case["usable"])[::97]
    for k in rows:
        sol, *_ = np.linalg.lstsq(psi[k - W + 1 : k + 1], Y[k - W + 1 : k + 1], rcond=None)
        assert rel_err(res.theta[k], sol) <= 1e-9, k


def test_theta_near_truth(case: dict) -> None:
    # sanity: the regression recovers the θ the data was made from (noise 0.2, W = 2000)
    res = case["res"]
    med = np.nanmedian(res.theta, axis=0)
    np.testing.assert_allclose(med, case["theta_true"], atol=0.05)


def test_unusable_rows_are_nan(case: dict) -> None:
    res, usable = case["res"], case["usable"]
    assert np.all(np.isnan(res.theta[~usable]))
    assert np.all(np.isnan(res.eta1[~usable]))
    assert np.all(np.isnan(res.eta2[~usable]))
    assert not res.valid[~usable].any()
    np.testing.assert_array_equal(res.complete, usable)
    # the incomplete windows at the start and the marked hole are among them
    assert np.all(np.isnan(res.theta[: case["W"] - 1]))
    assert np.all(np.isnan(res.theta[case["hole"]]))


def eta_exact_rows(usable: np.ndarray, W: int) -> list[int]:
    """Rows where η is evaluated afresh: the first usable row of each block of max(W, BLOCK)
    samples, then every eta_stride(W) usable rows (documented in windowed_ls)."""
    block = max(W, BLOCK)
    stride = eta_stride(W)
    rows: list[int] = []
    for s0 in range(0, usable.size, block):
        last = None
        for k in np.flatnonzero(usable[s0 : s0 + block]) + s0:
            if last is None or k - last >= stride:
                rows.append(int(k))
                last = int(k)
    return rows


def test_eta_exact_at_first_usable_rows(case: dict) -> None:
    res, usable, ref, W = case["res"], case["usable"], case["ref_eta"], case["W"]
    block = max(W, BLOCK)
    firsts = [
        int(np.flatnonzero(usable[s0 : s0 + block])[0]) + s0
        for s0 in range(0, usable.size, block)
        if usable[s0 : s0 + block].any()
    ]
    assert len(firsts) >= 2  # the case spans two blocks
    for k in firsts:
        assert res.eta1[k] == pytest.approx(ref[k, 0], rel=1e-9), k
        assert res.eta2[k] == pytest.approx(ref[k, 1], rel=1e-9), k


def test_eta_exact_on_stride_rows_of_first_block(case: dict) -> None:
    res, usable, ref, W = case["res"], case["usable"], case["ref_eta"], case["W"]
    stride = eta_stride(W)
    first = int(np.flatnonzero(usable)[0])
    hole_start = case["hole"].start
    rows = np.arange(first, hole_start, stride)  # contiguous usable run inside block 0
    assert rows.size > 100
    np.testing.assert_allclose(res.eta1[rows], ref[rows, 0], rtol=1e-9)
    np.testing.assert_allclose(res.eta2[rows], ref[rows, 1], rtol=1e-9)
    rows_all = np.array(eta_exact_rows(usable, W))
    np.testing.assert_allclose(res.eta1[rows_all], ref[rows_all, 0], rtol=1e-9)
    np.testing.assert_allclose(res.eta2[rows_all], ref[rows_all, 1], rtol=1e-9)


def test_eta_close_everywhere(case: dict) -> None:
    """Between evaluations η is held: within 2 % of the exact value on (nearly) every row, and
    never further off than Weyl's bound for the samples the window moved by since."""
    res, usable, ref, W, psi = case["res"], case["usable"], case["ref_eta"], case["W"], case["psi"]
    rows = np.flatnonzero(usable)
    for j, col in ((0, res.eta1), (1, res.eta2)):
        rel = np.abs(col[rows] - ref[rows, j]) / ref[rows, j]
        assert np.mean(rel <= 0.02) >= 0.995, f"eta{j + 1}: {np.mean(rel > 0.02):.3%} off > 2 %"
        assert rel.max() <= 0.05, f"eta{j + 1} off by {rel.max():.3%}"
    assert np.all(res.eta1[usable] <= res.eta2[usable])
    # Weyl: |η(Υ_k/W) - η(Υ_j/W)| ≤ Σ ‖ψ_i‖² / W over the samples added and dropped since row j
    sq = np.concatenate([[0.0], np.cumsum(np.sum(psi**2, axis=1))])
    exact = np.array(eta_exact_rows(usable, W))
    last = exact[np.searchsorted(exact, rows, side="right") - 1]  # last evaluation ≤ k
    moved = (sq[rows + 1] - sq[last + 1]) + (sq[rows + 1 - W] - sq[last + 1 - W])
    bound = moved / W + 1e-9 * ref[rows, 1]
    for j, col in ((0, res.eta1), (1, res.eta2)):
        np.testing.assert_array_less(np.abs(col[rows] - ref[rows, j]), bound + 1e-300)
        np.testing.assert_array_equal(col[rows], col[last])  # held from the last evaluation


def test_eta_stride() -> None:
    assert eta_stride(1) == 1
    assert eta_stride(499) == 1
    assert eta_stride(5000) == 10
    for W in (1, 10, 999, 5000, 123_457):
        assert eta_stride(W) <= max(1, 0.002 * W)


# ------------------------------------------------------------------------------- long log


def test_long_log_no_drift() -> None:
    """2,000,000 samples; the first half is 1000× larger, so sums carried over the whole log
    (a global cumulative sum) would lose ~1e-7 of the late windows' Υ. Re-anchored sums don't."""
    N, W, r = 2_000_000, 1_000, 4
    Y, psi, _ = make_case(N, r, seed=11)
    scale = np.where(np.arange(N) < N // 2, 1000.0, 1.0)
    psi = psi * scale[:, None]
    Y = Y * scale
    usable = np.arange(N) >= W - 1
    res = solve_windows(Y, psi, W, usable)
    assert res.valid[W - 1 :].all()
    block = max(W, BLOCK)
    last_block = (N - 1) // block * block
    first_clean_block = -(-(N // 2 + W) // block) * block
    rows = [
        *range(N - 20, N),  # the last rows
        last_block - 1,
        last_block,
        last_block + 1,  # around the last re-anchoring
        first_clean_block,
        first_clean_block + 1,  # re-anchored after the large half
    ]
    for k in rows:
        ref, e1, e2 = reference_window(Y, psi, k, W)
        assert rel_err(res.theta[k], ref) <= 1e-9, k
    k = N - 1
    _, e1, e2 = reference_window(Y, psi, k, W)
    assert res.eta1[k] == pytest.approx(e1, rel=0.02)
    assert res.eta2[k] == pytest.approx(e2, rel=0.02)


# ------------------------------------------------------------------------------- sliding_count


@pytest.mark.parametrize("width", [1, 2, 7, 100, 999, 1000, 5000])
def test_sliding_count_exact(width: int) -> None:
    rng = np.random.default_rng(width)
    flags = rng.random(1000) < 0.3
    got = sliding_count(flags, width)
    expected = np.array([flags[max(0, k - width + 1) : k + 1].sum() for k in range(flags.size)])
    np.testing.assert_array_equal(got, expected)
    assert got.dtype.kind == "i"


def test_sliding_count_edges() -> None:
    assert sliding_count(np.zeros(5, dtype=bool), 3).tolist() == [0, 0, 0, 0, 0]
    assert sliding_count(np.ones(5, dtype=bool), 3).tolist() == [1, 2, 3, 3, 3]
    assert sliding_count(np.array([False, True, False, False, False]), 2).tolist() == [
        0,
        1,
        1,
        0,
        0,
    ]


# ------------------------------------------------------------------------------- rank deficiency


def test_zero_input_is_not_solved() -> None:
    """u ≡ 0: the u column of Ψ is zero, Υ is singular; the window is not valid."""
    N, W = 6_000, 1_000
    Y, psi, _ = make_case(N, 4, seed=5)
    psi[:, 3] = 0.0
    usable = np.arange(N) >= W - 1
    res = solve_windows(Y, psi, W, usable)
    assert not res.valid.any()
    assert np.all(np.isnan(res.theta))
    np.testing.assert_array_equal(res.complete, usable)
    assert np.all(res.eta1[usable] <= 1e-12 * res.eta2[usable])


def test_collinear_regressors_are_not_trusted() -> None:
    """Two identical columns: Υ is singular up to rounding; θ̂ must not be reported."""
    N, W = 6_000, 1_000
    Y, psi, _ = make_case(N, 4, seed=6)
    psi[:, 2] = 2.5 * psi[:, 0]
    usable = np.arange(N) >= W - 1
    res = solve_windows(Y, psi, W, usable)
    assert not res.valid.any()
    assert np.all(np.isnan(res.theta))


def test_min_excitation_and_condition_limits() -> None:
    N, W = 6_000, 1_000
    Y, psi, _ = make_case(N, 3, seed=8)
    usable = np.arange(N) >= W - 1
    res = solve_windows(Y, psi, W, usable)
    assert res.valid[usable].all()
    # a threshold above every η1: nothing trusted
    high = float(np.nanmax(res.eta1)) * 1.01
    assert not solve_windows(Y, psi, W, usable, min_excitation=high).valid.any()
    # a condition limit below every η2/η1: nothing trusted
    cond = float(np.nanmin(res.eta2 / res.eta1)) * 0.99
    assert not solve_windows(Y, psi, W, usable, max_condition=cond).valid.any()
    # a threshold in the middle: exactly the windows with η1 above it stay
    mid = float(np.nanmedian(res.eta1[usable]))
    part = solve_windows(Y, psi, W, usable, min_excitation=mid)
    np.testing.assert_array_equal(part.valid, usable & (res.eta1 > mid))
    assert np.all(np.isnan(part.theta[~part.valid]))


@pytest.mark.parametrize("block", [13, 1000, 1 << 20])
def test_sliding_clean_is_sliding_count_zero_whatever_the_block(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli.ident import windowed_ls
    from slpv_cli.ident.windowed_ls import sliding_clean, sliding_count

    monkeypatch.setattr(windowed_ls, "CLEAN_BLOCK", block)
    rng = np.random.default_rng(block)
    N = 5000
    for density in (0.0, 0.0005, 0.01, 0.5):
        flags = rng.random(N) < density
        flags[1200:1260] = density > 0  # a gap
        for width in (0, 1, 7, 12, 13, 14, 999, 1000, 1001, N, N + 5):
            want = sliding_count(flags, width) == 0
            np.testing.assert_array_equal(sliding_clean(flags, width), want)
    assert sliding_clean(np.zeros(0, dtype=bool), 5).size == 0

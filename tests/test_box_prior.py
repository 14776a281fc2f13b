"""The posterior of a segment's θ within its mode's box (offline/box_prior.py) against exact
and independent slow computations: the truncated normal per coordinate (a diagonal Σ), a
brute-force integral over a fine grid (a strongly correlated 2-D Σ, θ̂ outside a corner), and
plain rejection sampling (4-D); and how the pipeline uses it. The posterior is an importance
sampling estimate with an effective sample size of at least ≈ 1,000: its mean is good to a few
hundredths of a standard deviation and its standard deviation to a few per cent (TOL_*)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import truncnorm

from slpv_cli.analysis import SegmentOutsideBox
from slpv_cli.config import parse_config
from slpv_cli.offline.box_prior import OUTSIDE_BOX, box_posterior, segments_in_boxes
from slpv_cli.offline.estimate import OfflineSegment
from slpv_cli.offline.in_box import box_projection
from slpv_cli.pipeline import _outside_boxes
from slpv_cli.report.warning_text import warning_text

TOL_MEAN = 0.03  # of each parameter's posterior standard deviation (≈ 1/√ESS)
TOL_SD = 0.05  # relative (≈ 1/√(2 ESS), with room)


@pytest.mark.parametrize(
    "theta",
    [[0.2, 1.5, -3.0], [1.4, 0.1, -2.2], [-0.5, 4.0, -1.0]],  # inside; near edges; outside
)
def test_diagonal_is_the_truncated_normal(theta: list[float]) -> None:
    th = np.array(theta)
    sd = np.array([0.3, 0.8, 0.5])
    lo, hi = np.array([0.0, 0.0, -3.0]), np.array([1.5, 2.0, -1.5])
    got = box_posterior(th, np.diag(sd**2), lo, hi)
    assert got is not None
    a, b = (lo - th) / sd, (hi - th) / sd
    mean = truncnorm.mean(a, b, loc=th, scale=sd)
    std = truncnorm.std(a, b, loc=th, scale=sd)
    assert np.all(np.abs(got.mean - mean) <= TOL_MEAN * std)  # per parameter
    np.testing.assert_allclose(got.sd, std, rtol=TOL_SD)
    assert np.all((got.mean >= lo) & (got.mean <= hi))
    # the distance of θ̂ from the box, in standard errors (per coordinate, Σ diagonal)
    outside = np.maximum(0.0, np.maximum(lo - th, th - hi)) / sd
    assert got.distance == pytest.approx(float(np.sqrt(outside @ outside)), rel=1e-6)


def _grid_posterior(th: np.ndarray, cov: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple:
    """Mean and sd of N(th, cov) on the 2-D box by a 1,500 × 1,500 midpoint rule."""
    n = 1500
    xs = [lo[i] + (np.arange(n) + 0.5) * (hi[i] - lo[i]) / n for i in range(2)]
    X, Yg = np.meshgrid(xs[0], xs[1], indexing="ij")
    P = np.linalg.inv(cov)
    dx, dy = X - th[0], Yg - th[1]
    logw = -0.5 * (P[0, 0] * dx * dx + 2 * P[0, 1] * dx * dy + P[1, 1] * dy * dy)
    w = np.exp(logw - logw.max())
    W = w.sum()
    m = np.array([(w * X).sum() / W, (w * Yg).sum() / W])
    v = np.array([(w * (X - m[0]) ** 2).sum() / W, (w * (Yg - m[1]) ** 2).sum() / W])
    return m, np.sqrt(v)


@pytest.mark.parametrize("offset", [0.0, 1.0, 3.0, 8.0])  # θ̂ 0 … ≈ 8 standard errors outside
def test_correlated_corner_against_a_grid_integral(offset: float) -> None:
    """a0 and a2 of the paper's system err together (correlation ≈ 0.98): θ̂ outside a corner
    of the box along the poorly excited direction."""
    sd = np.array([0.4, 0.6])
    rho = 0.98
    cov = np.array([[1.0, rho], [rho, 1.0]]) * np.outer(sd, sd)
    lo, hi = np.array([-7.0, -12.0]), np.array([-3.0, -6.0])
    th = np.array([-3.0, -6.0]) + offset * sd  # beyond the upper corner
    got = box_posterior(th, cov, lo, hi)
    assert got is not None
    m, s = _grid_posterior(th, cov, lo, hi)
    assert np.all(np.abs(got.mean - m) <= TOL_MEAN * s)
    np.testing.assert_allclose(got.sd, s, rtol=TOL_SD)


def test_four_dimensions_against_rejection_sampling() -> None:
    rng = np.random.default_rng(7)
    A = rng.normal(size=(4, 4))
    cov = (A @ A.T + 0.5 * np.eye(4)) * 0.05
    lo, hi = np.array([-7.0, -3.0, -12.0, 3.0]), np.array([-3.0, -1.0, -6.0, 5.0])
    th = np.array([-2.8, -1.2, -6.3, 5.1])  # outside in a0 and b0, inside in a1, a2
    got = box_posterior(th, cov, lo, hi)
    assert got is not None
    draws = rng.multivariate_normal(th, cov, size=4_000_000)
    kept = draws[np.all((draws >= lo) & (draws <= hi), axis=1)]
    assert kept.shape[0] > 50_000
    sd = kept.std(axis=0)
    assert np.all(np.abs(got.mean - kept.mean(axis=0)) <= TOL_MEAN * sd)
    np.testing.assert_allclose(got.sd, sd, rtol=TOL_SD)


def test_deep_inside_is_the_least_squares_fit() -> None:
    th = np.array([-5.0, -2.0, -9.0, 4.0])
    sd = np.array([0.05, 0.02, 0.08, 0.03])
    cov = np.diag(sd**2)
    cov[0, 2] = cov[2, 0] = 0.9 * sd[0] * sd[2]
    far = box_posterior(th, cov, th - 2.0, th + 2.0)  # every face ≥ 25 standard errors away
    assert far is not None and far.distance == 0.0
    np.testing.assert_array_equal(far.mean, th)
    np.testing.assert_allclose(far.sd, sd, rtol=1e-12)
    near = box_posterior(th, cov, th - 4.5 * sd, th + 4.5 * sd)  # sampled: ≈ the same
    assert near is not None and near.distance == 0.0
    assert np.all(np.abs(near.mean - th) <= TOL_MEAN * sd)
    np.testing.assert_allclose(near.sd, sd, rtol=TOL_SD)


def test_reproducible_and_refuses_a_singular_covariance() -> None:
    th = np.array([1.2, 0.3])
    cov = np.array([[0.04, 0.03], [0.03, 0.04]])
    lo, hi = np.zeros(2), np.ones(2)
    a, b = box_posterior(th, cov, lo, hi), box_posterior(th, cov, lo, hi)
    assert a is not None and b is not None
    assert a.mean.tobytes() == b.mean.tobytes() and a.sd.tobytes() == b.sd.tobytes()
    assert box_posterior(th, np.array([[1.0, 1.0], [1.0, 1.0]]), lo, hi) is None


def _segment(mode: int, theta: list[float], sd: list[float]) -> OfflineSegment:
    s = np.array(sd)
    return OfflineSegment(mode, 0, 1000, np.array(theta), s, 1000, cov=np.diag(s**2))


def test_segments_in_boxes_keeps_the_least_squares_fit() -> None:
    lo = np.array([[0.0, 0.0], [5.0, 5.0]])
    hi = np.array([[1.0, 1.0], [6.0, 6.0]])
    segs = [
        _segment(0, [0.5, 1.3], [0.1, 0.1]),  # 3 standard errors beyond a1's upper edge
        _segment(1, [5.5, 5.5], [0.01, 0.01]),  # deep inside
        OfflineSegment(0, 1000, 1010, None, None, 0),  # too short for a fit
    ]
    post = segments_in_boxes(segs, lo, hi)
    assert post[0].theta_ls is not None and post[0].theta is not None
    np.testing.assert_array_equal(post[0].theta_ls, segs[0].theta)
    assert post[0].theta[1] <= 1.0 and post[0].box_distance == pytest.approx(3.0)
    assert post[1].box_distance == 0.0
    assert post[2] == segs[2]
    plain = segments_in_boxes(segs, lo, hi, posterior=False)
    assert plain[0].theta is segs[0].theta and plain[0].box_distance == pytest.approx(3.0)


def test_a_segment_far_outside_its_box_is_warned() -> None:
    cfg = parse_config(
        {
            "model": {"n": 1, "m": 0},
            "signals": {"time": "t", "u": "u", "y": "y"},
            "filter": {"cutoff": 9.0},
            "identification": {"window": 2.0},
            "bound": {"method": "fixed", "delta": 0.1},
            "modes": [
                {"name": "low", "a0": [0, 1], "b0": [0, 1]},
                {"name": "high", "a0": [5, 6], "b0": [5, 6]},
            ],
        },
        Path("two.toml"),
    )
    assert cfg.segment_theta == "box"
    lo = np.array([m.lo for m in cfg.modes])
    hi = np.array([m.hi for m in cfg.modes])
    segs = segments_in_boxes(
        [
            _segment(0, [0.5, 0.5], [0.1, 0.1]),  # inside
            _segment(0, [0.5, 1.2], [0.01, 0.01]),  # 20 standard errors but 0.2 widths out
            _segment(1, [5.5, 7.5], [0.1, 0.1]),  # 15 standard errors and 1.5 widths out
        ],
        lo,
        hi,
    )
    t = np.arange(2000) * 0.001
    warned = _outside_boxes(segs, cfg, t, 0.001)
    assert len(warned) == 1 and isinstance(warned[0], SegmentOutsideBox)
    w = warned[0]
    assert (w.mode, w.parameter, w.value, w.lo, w.hi) == ("high", "b0", 7.5, 5.0, 6.0)
    assert w.distance == pytest.approx(15.0) and w.distance > OUTSIDE_BOX
    text = warning_text(w)
    assert "mode 'high'" in text and "modes.b0" in text and "15 standard errors" in text


def test_box_projection_against_bounded_least_squares() -> None:
    """The active-set projection against scipy's bounded least squares (BVLS) on random
    positive definite metrics, θ̂ inside, beside and far outside the box, up to r = 8."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(11)
    for trial in range(200):
        r = 2 + trial % 7
        A = rng.normal(size=(r, r))
        corr = 0.999 if trial % 5 == 0 else 0.0  # some nearly singular, like a0 and a2
        P = A @ A.T + 0.05 * np.eye(r) + corr * 50 * np.ones((r, r))
        lo = rng.uniform(-3.0, 0.0, r)
        hi = lo + rng.uniform(0.1, 3.0, r)
        th = rng.normal(scale=4.0, size=r)
        got = box_projection(th, P, lo, hi)
        L = np.linalg.cholesky(P)
        ref = lsq_linear(L.T, L.T @ th, (lo, hi), method="bvls", tol=1e-14).x
        best = np.clip(ref, lo, hi)
        assert np.all((got >= lo) & (got <= hi))
        assert (got - th) @ P @ (got - th) <= (best - th) @ P @ (best - th) * (1 + 1e-9), trial

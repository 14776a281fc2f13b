"""The side models beside a switch held in their modes' boxes (offline/in_box.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from slpv_cli.offline.in_box import into_box
from slpv_cli.offline.refit import SegmentFit


def _fit(rng: np.random.Generator, deg: int, r: int = 4) -> SegmentFit:
    q = (deg + 1) * r
    A = rng.normal(size=(q, q))
    normal = A @ A.T + 0.1 * np.eye(q)  # a correlated normal matrix
    coef = rng.normal(size=(deg + 1, r)) * 3.0
    return SegmentFit(
        theta=coef[0],
        stderr=np.full(r, np.nan),
        samples=1000,
        slope=coef[1] / 500.0 if deg else None,
        centre=1000.0 if deg else None,
        half=500.0,
        coef=coef if deg else None,
        normal=normal,
    )


@pytest.mark.parametrize("deg", [0, 1])
@pytest.mark.parametrize("seed", range(6))
def test_theta_at_the_switch_is_projected_in_the_fits_metric(deg: int, seed: int) -> None:
    """θ(k) shifted into the box is the point of the box nearest in the metric of θ(k)'s
    covariance — here estimated by sampling the coefficients and found by scipy's bounded
    minimizer, independently of the module's closed form and active-set projection — and the
    drift is kept (the same shift at every sample)."""
    rng = np.random.default_rng(seed)
    fit = _fit(rng, deg)
    k = 1450.0
    here = np.array([k])
    th = fit.at(here)[0]
    lo, hi = th - 1.0, th + 1.0
    lo[0], hi[0] = th[0] + 0.5, th[0] + 2.0  # parameter 0 below its interval
    hi[2] = th[2] - 0.3  # parameter 2 above it
    at = into_box(fit, k, (lo, hi))
    got = at(here)[0]
    assert np.all(got >= lo - 1e-9) and np.all(got <= hi + 1e-9)
    # the covariance of θ(k) by sampling the coefficients from N(coef, normal⁻¹)
    assert fit.normal is not None
    q = fit.normal.shape[0]
    draws = rng.multivariate_normal(np.zeros(q), np.linalg.inv(fit.normal), 200_000)
    r = th.size
    tau = (k - (fit.centre or 0.0)) / fit.half
    at_k = np.zeros((draws.shape[0], r))
    for j in range(deg + 1):  # θ(k) = Σ_j coef_j τ^j
        at_k += draws[:, j * r : (j + 1) * r] * tau**j
    P = np.linalg.inv(np.cov(at_k.T))
    res = minimize(
        lambda x: float((x - th) @ P @ (x - th)),
        np.clip(th, lo, hi),
        jac=lambda x: 2.0 * P @ (x - th),
        method="L-BFGS-B",
        bounds=list(zip(lo, hi, strict=True)),
        options={"ftol": 1e-14, "gtol": 1e-12},
    )
    scale = np.max(np.abs(got - th))
    assert np.max(np.abs(res.x - got)) <= 0.03 * scale
    others = np.array([500.0, 1000.0, 2000.0])
    np.testing.assert_allclose(at(others) - fit.at(others), np.tile(got - th, (3, 1)), atol=1e-12)


def test_a_side_inside_its_box_or_without_one_is_left_as_it_is() -> None:
    fit = _fit(np.random.default_rng(1), 1)
    th = fit.at(np.array([1200.0]))[0]
    assert into_box(fit, 1200.0, (th - 1.0, th + 1.0)) == fit.at
    assert into_box(fit, 1200.0, None) == fit.at
    no_normal = SegmentFit(fit.theta, fit.stderr, fit.samples, coef=fit.coef, centre=1000.0)
    assert into_box(no_normal, 1200.0, (th + 1.0, th + 2.0)) == no_normal.at

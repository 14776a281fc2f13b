"""The per-segment refit's compiled and shortcut steps (offline/refit.py) against the numpy
operations they replace: the drift's regressor columns to the bit, the power sums of τ to the
bit up to τ² (beyond, repeated products instead of pow()), and a Stacked view of [Ψ, Y] giving
the same fits as the stacked array."""

from __future__ import annotations

import numpy as np
import pytest

from slpv_cli.offline.refit import _drift_columns, _power_sums, refit_variants
from slpv_cli.offline.stacked import Stacked


def _numpy_drift(psi: np.ndarray, Y: np.ndarray, a: int, centre: float, half: float, deg: int):
    r = psi.shape[1]
    q = (deg + 1) * r
    tau = ((np.arange(a, a + psi.shape[0]) - centre) / half)[:, None]
    X = np.empty((psi.shape[0], q + 1))
    X[:, :r] = psi
    for j in range(1, deg + 1):
        np.multiply(X[:, (j - 1) * r : j * r], tau, out=X[:, j * r : (j + 1) * r])
    X[:, q] = Y
    return X


@pytest.mark.parametrize(("r", "deg"), [(3, 1), (4, 2), (5, 3)])
def test_drift_columns_equal_the_column_block_products(r: int, deg: int) -> None:
    rng = np.random.default_rng(r + deg)
    psi_all = rng.standard_normal((5000, r + 2))
    psi = psi_all[1000:4000, 1 : r + 1]  # a strided view, as a piece of the log's Ψ may be
    Y = rng.standard_normal(3000)
    a, centre, half = 123_456, 125_001.5, 1544.5
    X = np.empty((3000, (deg + 1) * r + 1))
    _drift_columns(psi, Y, a, centre, half, deg, X)
    want = _numpy_drift(psi, Y, a, centre, half, deg)
    assert X.tobytes() == want.tobytes()


def test_power_sums() -> None:
    tau = np.random.default_rng(7).uniform(-1.0, 1.0, 100_003)
    got = _power_sums(tau, 4)
    want = [float((tau**j).sum()) for j in range(5)]
    assert got[:3].tobytes() == np.array(want[:3]).tobytes()  # the same bits up to τ²
    np.testing.assert_allclose(got[3:], want[3:], rtol=1e-12)
    assert _power_sums(tau, 0).tolist() == [float(tau.size)]


def test_a_stacked_view_fits_as_the_stacked_array() -> None:
    rng = np.random.default_rng(3)
    N, r = 6000, 4
    psi = rng.standard_normal((N, r))
    theta = np.array([-1.0, 0.5, -2.0, 1.5])
    Y = psi @ theta + 0.01 * rng.standard_normal(N)
    g = np.exp(-np.arange(400) / 50.0)[:, None] * np.array([[1.0, -0.5]])  # two free responses
    spans = [(100, 2500), (2600, 5900)]
    for orders in (0, 1, 2):
        a = refit_variants(np.column_stack([psi, Y]), g, spans, 20, orders, [None])
        b = refit_variants(Stacked(psi, Y), g, spans, 20, orders, [None])
        assert len(a) == len(b) == 1
        assert a[0].theta.tobytes() == b[0].theta.tobytes()
        assert a[0].stderr.tobytes() == b[0].stderr.tobytes()
        np.testing.assert_allclose(a[0].theta, theta, atol=0.02)

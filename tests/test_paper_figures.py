"""The paper's checked figures (method.md §2, §4) and the filter's discretizations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from conftest import PAPER_BOXES

from slpv_cli.analysis import Indistinguishable
from slpv_cli.filter_design import butterworth_lambdas, filter_poles, transient_time
from slpv_cli.ident.bound import TheoremTerms, separability_limit, theorem1
from slpv_cli.ident.svf import (
    discretize,
    filter_matrices,
    filter_signal,
    impulse_norms,
    impulse_response,
)
from slpv_cli.modes.boxes import distinguishability_warnings
from slpv_cli.report.warning_text import warning_text
from slpv_cli.types import ModeBox

PAPER_LAMBDAS_ROUNDED = np.array([0.2222, 0.0247, 0.00137])
NAMES = ["a0", "a1", "a2", "b0"]


def paper_boxes() -> tuple[ModeBox, ...]:
    return tuple(
        ModeBox(
            name=name,
            lo=np.array([float(box[p][0]) for p in NAMES]),
            hi=np.array([float(box[p][1]) for p in NAMES]),
        )
        for name, box in PAPER_BOXES.items()
    )


def paper_terms() -> TheoremTerms:
    return TheoremTerms(
        T=5.0,
        f_l1=3.6391,
        psi_norm=27.2013,
        eta1=1.0,  # not used by the printed formula
        eta2=272.8114,
        eps_theta=0.4055,
        phi_plus=27.0659,
        eps_plus=9.6,
        r=4,
    )


# ------------------------------------------------------------------------------- Butterworth


def test_butterworth_paper_lambdas() -> None:
    lam = butterworth_lambdas(3, 9.0)
    np.testing.assert_allclose(lam, [2 / 9, 2 / 81, 1 / 729], rtol=1e-12, atol=0)


def butterworth_coefficients(p: int) -> np.ndarray:
    """Coefficients c_1 … c_p of the normalized Butterworth polynomial Σ c_k s^k (c_0 = 1):
    c_k = Π_{i=1..k} cos((i-1)γ) / sin(iγ), γ = π / (2p) (the classical product formula)."""
    g = math.pi / (2 * p)
    c = [1.0]
    for k in range(1, p + 1):
        c.append(c[-1] * math.cos((k - 1) * g) / math.sin(k * g))
    return np.array(c[1:])


KNOWN_POLYNOMIALS = {
    # normalized Butterworth polynomials, ascending powers s^1 … s^p
    1: [1.0],
    2: [math.sqrt(2.0), 1.0],
    3: [2.0, 2.0, 1.0],
    4: [2.613125929752753, 3.414213562373095, 2.613125929752753, 1.0],
}


@pytest.mark.parametrize("p", [1, 2, 3, 4])
@pytest.mark.parametrize("cutoff", [1.0, 9.0, 40.0])
def test_butterworth_known_polynomials(p: int, cutoff: float) -> None:
    lam = butterworth_lambdas(p, cutoff)
    expected = np.array(KNOWN_POLYNOMIALS[p]) / cutoff ** np.arange(1, p + 1)
    np.testing.assert_allclose(lam, expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        lam, butterworth_coefficients(p) / cutoff ** np.arange(1, p + 1), rtol=1e-12
    )
    # the poles lie on the circle of radius ωc in the left half plane
    poles = filter_poles(lam)
    np.testing.assert_allclose(np.abs(poles), cutoff, rtol=1e-9)
    assert np.all(poles.real < 0)


def test_butterworth_p4_sqrt_identity() -> None:
    # c1 of p = 4 is sqrt(4 + 2 sqrt 2) = 1 / sin(π/8); c2 is 2 + sqrt 2
    lam = butterworth_lambdas(4, 1.0)
    assert lam[0] == pytest.approx(math.sqrt(4 + 2 * math.sqrt(2)), rel=1e-12)
    assert lam[1] == pytest.approx(2 + math.sqrt(2), rel=1e-12)


# ------------------------------------------------------------------------------- ξ and ‖f‖


def test_transient_paper() -> None:
    lam = butterworth_lambdas(3, 9.0)
    assert transient_time(lam) == pytest.approx(0.8889, abs=1e-4)
    # the slowest pole of the p = 3 Butterworth is the real one at -ωc: ξ = 4 / 9
    # would be that; the slowest |Re| is the complex pair's ωc cos(π/3) = 4.5
    assert transient_time(lam) == pytest.approx(4.0 / 4.5, rel=1e-12)


def test_impulse_norms_paper() -> None:
    l1, sup = impulse_norms(butterworth_lambdas(3, 9.0))
    assert l1 == pytest.approx(1.198, abs=1e-3)
    l1r, supr = impulse_norms(PAPER_LAMBDAS_ROUNDED)
    assert supr == pytest.approx(3.6391, abs=2e-4)  # the paper's "‖f‖1"
    assert l1r == pytest.approx(1.198, abs=1e-3)
    assert sup == pytest.approx(3.6391, abs=2e-3)


def test_impulse_response_matches_scipy() -> None:
    lam = butterworth_lambdas(3, 9.0)
    den = np.concatenate([[1.0], lam])[::-1]  # descending powers
    t = np.linspace(0.0, 3.0, 3001)
    _, f_ref = scipy.signal.impulse(([1.0], den), T=t)
    np.testing.assert_allclose(impulse_response(lam, t), f_ref, atol=1e-9 * np.abs(f_ref).max())
    # and the 1-norm independently, by the trapezoid rule on a fine grid
    tt = np.linspace(0.0, 20.0, 400_001)
    _, ff = scipy.signal.impulse(([1.0], den), T=tt)
    assert impulse_norms(lam)[0] == pytest.approx(np.trapezoid(np.abs(ff), tt), rel=1e-6)


# ------------------------------------------------------------------------------- Theorem 1


def test_theorem1_paper_terms() -> None:
    res = theorem1(paper_terms())
    assert res.theta_err_2 == pytest.approx(23.3948, abs=1e-4)
    assert res.delta == pytest.approx(11.6974, abs=1e-4)
    assert res.delta_inf_correct == pytest.approx(23.3948, abs=1e-4)


def test_theorem1_eta1_reading_is_looser() -> None:
    terms = paper_terms()
    res = theorem1(
        TheoremTerms(**{**terms.__dict__, "eta1": 2.728114})  # η2 / 100
    )
    assert res.theta_err_2_eta1 == pytest.approx(100 * res.theta_err_2, rel=1e-12)


def test_eps_theta_from_rho() -> None:
    # ‖θ'‖2 ≤ ω_ρ ‖gain‖2 for ρ = sin(0.1047 t) and gains [2, 1, 3, 1]
    assert 0.1047 * math.sqrt(2**2 + 1**2 + 3**2 + 1**2) == pytest.approx(0.4055, abs=1e-4)


def test_paper_delta_makes_modes_indistinguishable() -> None:
    boxes = paper_boxes()
    found = distinguishability_warnings(boxes, 11.6974, NAMES)
    assert found, "δ = 11.6974 must be reported as making the modes indistinguishable"
    assert [type(w) for w in found] == [Indistinguishable]
    text = " ".join(warning_text(w) for w in found)
    assert "'1'" in text and "'2'" in text
    assert "not distinguishable" in text
    # each true box lies inside the other's inflated box (method.md §4)
    assert "the whole box Ω of mode '1' lies inside Ω_δ of mode '2'" in text
    assert "the whole box Ω of mode '2' lies inside Ω_δ of mode '1'" in text


def test_paper_boxes_really_nested_at_paper_delta() -> None:
    # the fact behind the warning, checked directly
    b1, b2 = paper_boxes()
    d = 11.6974
    assert np.all(b1.lo >= b2.lo - d) and np.all(b1.hi <= b2.hi + d)
    assert np.all(b2.lo >= b1.lo - d) and np.all(b2.hi <= b1.hi + d)


def test_no_warning_at_small_delta() -> None:
    assert distinguishability_warnings(paper_boxes(), 2.0, NAMES) == []


def test_separability_limit_paper() -> None:
    # b0: [3, 5] vs [13, 15] is the widest separation, gap 8 → δ < 4
    assert separability_limit(paper_boxes()) == pytest.approx(4.0, abs=1e-12)
    assert distinguishability_warnings(paper_boxes(), 3.99, NAMES) == []
    assert distinguishability_warnings(paper_boxes(), 4.01, NAMES) != []


# ------------------------------------------------------------------------------- discretization


def test_filter_matrices_companion() -> None:
    lam = butterworth_lambdas(3, 9.0)
    A, b = filter_matrices(lam)
    np.testing.assert_allclose(A[-1], [-729.0, -162.0, -18.0], rtol=1e-12)
    np.testing.assert_array_equal(A[:-1], [[0, 1, 0], [0, 0, 1]])
    np.testing.assert_allclose(b, [0, 0, 729.0], rtol=1e-12)
    # its transfer function e0ᵀ (sI - A)⁻¹ b is F(s)
    num, den = scipy.signal.ss2tf(A, b[:, None], np.eye(3)[:1], np.zeros((1, 1)))
    np.testing.assert_allclose(den, [1.0, 18.0, 162.0, 729.0], rtol=1e-12)
    np.testing.assert_allclose(num[0][-1], 729.0, rtol=1e-9)


def _test_input(h: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(N) * h
    rng = np.random.default_rng(3)
    w = 3 * np.sin(3.1 * t) + 0.7 * np.cos(17 * t + 0.3) + 0.3 * rng.normal(size=N) + 0.5
    return t, w


@pytest.mark.parametrize(("method", "interp"), [("zoh", False), ("foh", True)])
@pytest.mark.parametrize("h", [1e-3, 5e-3])
def test_discrete_filter_matches_lsim(method: str, interp: bool, h: float) -> None:
    lam = butterworth_lambdas(3, 9.0)
    A, b = filter_matrices(lam)
    t, w = _test_input(h, 4000)
    x = filter_signal(w, discretize(lam, h, method))
    _, _, x_ref = scipy.signal.lsim(
        (A, b[:, None], np.eye(3), np.zeros((3, 1))), w, t, interp=interp
    )
    scale = np.abs(x_ref).max(axis=0)
    np.testing.assert_array_less(np.abs(x - x_ref).max(axis=0), 1e-9 * scale)


def test_zoh_matches_cont2discrete() -> None:
    lam = butterworth_lambdas(3, 9.0)
    A, b = filter_matrices(lam)
    h = 1e-3
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, b[:, None], np.eye(3), np.zeros((3, 1))), h, "zoh")
    d = discretize(lam, h, "zoh")
    np.testing.assert_allclose(d.Ad, Ad, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.B0, Bd.ravel(), rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(d.B1, 0.0)


def test_foh_matches_cont2discrete() -> None:
    # scipy's FOH state x̃ = x - D w with D = Γ2: x_{k+1} = Ad x_k + (Bd - Ad D) w_k + D w_{k+1}
    lam = butterworth_lambdas(3, 9.0)
    A, b = filter_matrices(lam)
    h = 2e-3
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
        (A, b[:, None], np.eye(3), np.zeros((3, 1))), h, "foh"
    )
    np.testing.assert_allclose(Cd, np.eye(3), atol=1e-15)
    d = discretize(lam, h, "foh")
    np.testing.assert_allclose(d.Ad, Ad, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.B1, Dd.ravel(), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(d.B0, (Bd - Ad @ Dd).ravel(), rtol=1e-9, atol=1e-15)


def test_euler_discretization() -> None:
    lam = butterworth_lambdas(3, 9.0)
    A, b = filter_matrices(lam)
    h = 1e-3
    d = discretize(lam, h, "euler")
    np.testing.assert_allclose(d.Ad, np.eye(3) + h * A, rtol=1e-15, atol=0)
    np.testing.assert_allclose(d.B0, h * b, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(d.B1, 0.0)
    # and its recursion, written out
    _, w = _test_input(h, 500)
    x = np.zeros(3)
    ref = np.empty((500, 3))
    for k in range(500):
        ref[k] = x
        x = x + h * (A @ x + b * w[k])
    np.testing.assert_allclose(filter_signal(w, d), ref, rtol=1e-12, atol=1e-14)


def test_unknown_discretization() -> None:
    with pytest.raises(ValueError, match="tustin"):
        discretize(butterworth_lambdas(3, 9.0), 1e-3, "tustin")


@pytest.mark.parametrize(
    ("lambdas", "l1", "sup"),
    [
        # (1 + s/5)²: f = 25 t e^{-5t}, ‖f‖1 = 1, sup f = 5/e at t = 1/5
        ([0.4, 0.04], 1.0, 5.0 / math.e),
        # (1 + s)³: f = t² e^{-t} / 2, ‖f‖1 = 1, sup f = 2/e² at t = 2
        ([3.0, 3.0, 1.0], 1.0, 2.0 / math.e**2),
    ],
)
def test_impulse_norms_repeated_poles(lambdas: list[float], l1: float, sup: float) -> None:
    """A filter with a repeated pole has no eigenbasis; the norms must not need one."""
    got_l1, got_sup = impulse_norms(np.array(lambdas))
    assert got_l1 == pytest.approx(l1, rel=1e-6)
    assert got_sup == pytest.approx(sup, rel=1e-6)

"""Observer-gain synthesis: LMI (24), its verification, bisection, and the decay design.

Oracles from method.md §7: the paper's gains L(1), L(2) make A - LC Hurwitz (max Re ≈ -2.0) but
do not satisfy (24) at δA = 3.1; the largest feasible δA is ≈ 0.400 (mode 1) and ≈ 0.405 (mode 2).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from slpv_cli.errors import InfeasibleError
from slpv_cli.lmi import (
    THEORY_LIMIT,
    DecayLMI,
    LmiInfeasibleError,
    ObserverGain,
    PaperLMI,
    assess_fixed_gain,
    bisect_largest,
    closed_loop_max_real,
    companion,
    delta_a_limit,
    design_decay,
    design_paper,
    output_matrix,
    solve_fixed_gain,
    verify_decay,
    verify_paper,
    vertices,
)
from slpv_cli.lmi.solvers import POINT_STATUSES

BOX1 = ([-7.0, -3.0, -12.0], [-3.0, -1.0, -6.0])
BOX2 = ([-13.0, -7.0, -20.0], [-9.0, -5.0, -14.0])
BOX_N2 = ([-4.0, -3.0], [-1.0, -1.0])
PAPER_L1 = [161.1886, 312.2134, -86.8298]
PAPER_L2 = [115.1206, 212.3914, -103.4344]
PAPER_CASES = [("1", BOX1, PAPER_L1, 0.400), ("2", BOX2, PAPER_L2, 0.405)]
CONTRACT_KEYS = {
    "name",
    "L",
    "P",
    "Q",
    "varpi",
    "delta_A",
    "design",
    "normalization",
    "solver",
    "status",
    "margin",
    "closed_loop_max_real",
    "decay_rate",
    "solve_time_s",
}
LARGEST = re.compile(r"the largest delta_A for which a gain exists is ([0-9.]+)")


def _arrays(gain: ObserverGain) -> tuple[np.ndarray, np.ndarray]:
    """L (n, 1) and P (n, n) back from the JSON form, as a consumer would read them."""
    doc = json.loads(json.dumps(gain.to_json_dict()))
    return np.array(doc["L"], dtype=float).reshape(-1, 1), np.array(doc["P"], dtype=float)


# --- vertices ---------------------------------------------------------------------------------


def test_vertices_are_the_companion_matrices_at_the_box_corners() -> None:
    V = vertices(*BOX1)
    assert V.shape == (8, 3, 3)
    for A in V:
        np.testing.assert_array_equal(A[:-1], np.eye(3, k=1)[:-1])
    rows = {tuple(A[-1]) for A in V}
    expected = {(a0, a1, a2) for a0 in (-7, -3) for a1 in (-3, -1) for a2 in (-12, -6)}
    assert rows == expected
    np.testing.assert_array_equal(V[0][-1], [-7, -3, -12])
    np.testing.assert_array_equal(V[-1][-1], [-3, -1, -6])
    np.testing.assert_array_equal(companion([1.0, 2.0]), [[0, 1], [1, 2]])
    np.testing.assert_array_equal(output_matrix(3), [[1, 0, 0]])


@pytest.mark.parametrize(
    ("lo", "hi", "match"),
    [([0.0, 1.0], [1.0], "equal length"), ([2.0], [1.0], "lo > hi"), ([np.nan], [1.0], "finite")],
)
def test_vertices_reject_bad_boxes(lo: list[float], hi: list[float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        vertices(lo, hi)


# --- the paper's gains ------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "box", "paper_l", "largest"), PAPER_CASES)
def test_paper_gain_is_hurwitz_but_violates_lmi24_at_3_1(
    name: str, box: tuple[list[float], list[float]], paper_l: list[float], largest: float
) -> None:
    V = vertices(*box)
    cl = closed_loop_max_real(V, paper_l)
    assert -2.3 < cl < -1.5  # method.md: max Re ≈ -2.0

    # H∞ argument (numpy only): (24) at a vertex needs ‖(sI - A_i + LC)⁻¹‖∞ < 1/(√6 δA).
    # A frequency-grid value is attained, hence a lower bound of the norm: >= 1 > 0.1317.
    assessment = assess_fixed_gain(V, paper_l, 3.1)
    assert assessment.threshold == pytest.approx(1.0 / (math.sqrt(6.0) * 3.1))
    assert assessment.peak_lower_bound >= 1.0 > assessment.threshold
    assert assessment.proven_infeasible

    # The same with the solver: (24) in (P, Q, ϖ) with M = P L fixed.
    fixed = solve_fixed_gain(V, paper_l, 3.1)
    assert fixed.status == "infeasible"
    assert not fixed.verified

    # ... while at a small δA this very gain does satisfy (24): the check is not vacuous.
    small = solve_fixed_gain(V, paper_l, 0.3)
    assert small.verified, small.describe()
    assert not assess_fixed_gain(V, paper_l, 0.3).proven_infeasible


def test_gain_independent_delta_a_limit() -> None:
    # n = 3, C = [1 0 0]: ‖G(0)‖ >= 1 for every L, so no gain for δA >= 1/√6.
    for box in (BOX1, BOX2):
        assert delta_a_limit(vertices(*box)) == pytest.approx(THEORY_LIMIT, rel=1e-9)
    # n = 2: only ‖G(0)‖ >= 1/√(1 + a1²); the smallest |a1| = 1 gives √2/√6 = 1/√3.
    assert delta_a_limit(vertices(*BOX_N2)) == pytest.approx(1.0 / math.sqrt(3.0), rel=1e-9)
    # n = 1: ker C = {0}, no limit.
    assert math.isinf(delta_a_limit(vertices([-2.0], [1.0])))


# --- the paper's design -----------------------------------------------------------------------


@pytest.mark.parametrize(("name", "box", "paper_l", "largest"), PAPER_CASES)
def test_paper_design_at_feasible_delta_a_passes_independent_check(
    name: str, box: tuple[list[float], list[float]], paper_l: list[float], largest: float
) -> None:
    gain = design_paper(name, *box, 0.3)
    assert gain.design == "paper"
    assert gain.solver == "CLARABEL"
    assert gain.status.endswith("; verified")
    assert "P >= 1*I" in gain.normalization
    assert gain.Q is not None and gain.varpi is not None and gain.varpi > 0
    assert gain.decay_rate is None
    # Re-check from the JSON form, independently of what the design function reported.
    L, P = _arrays(gain)
    Q = np.array(gain.Q)
    check = verify_paper(vertices(*box), P, L, Q, gain.varpi, 0.3)
    assert check.ok, check.summary()
    assert check.margin["lmi_max_eig"] < 0
    assert check.margin["P_min_eig"] >= 1.0 - 1e-6
    assert check.margin["Q_min_eig"] > 0
    assert gain.closed_loop_max_real == pytest.approx(check.margin["closed_loop_max_real"])
    assert gain.closed_loop_max_real < 0
    assert set(gain.to_json_dict()) == CONTRACT_KEYS
    assert gain.solve_time_s < 3.0  # measured ≈ 0.07 s


@pytest.mark.parametrize(("name", "box", "paper_l", "largest"), PAPER_CASES)
def test_paper_design_at_3_1_raises_with_largest_feasible_delta_a(
    name: str, box: tuple[list[float], list[float]], paper_l: list[float], largest: float
) -> None:
    with pytest.raises(InfeasibleError) as info:
        design_paper(name, *box, 3.1)
    err = info.value
    message = str(err)
    assert message.startswith(f"mode '{name}': LMI (24) is infeasible at observer.delta_A = 3.1")
    assert "optimal" not in message
    found = LARGEST.search(message)
    assert found is not None, message
    assert float(found.group(1)) == pytest.approx(largest, abs=0.01)
    assert isinstance(err, LmiInfeasibleError)
    assert err.largest_feasible_delta_a is not None
    assert err.largest_feasible_delta_a == pytest.approx(largest, abs=0.01)
    assert err.largest_feasible_delta_a < THEORY_LIMIT
    # The reported value really has a verified gain.
    design_paper(name, *box, err.largest_feasible_delta_a)


def test_no_gain_for_any_delta_a_gets_a_distinct_message() -> None:
    # With companion vertices and C = [1 0 ... 0] every (A_i, C) is observable and a high gain
    # gives a common P at δA = 0 for any box, so that case cannot be infeasible in exact
    # arithmetic. A genuinely infeasible one: C = [0 1] with a0 = 0 makes x = [1, 0] an
    # unobservable eigenvector of eigenvalue 0 at every vertex, so A_i - L C is never Hurwitz.
    with pytest.raises(InfeasibleError, match="not even delta_A = 0") as info:
        design_paper("blind", [0.0, -2.0], [0.0, -1.0], 0.1, C=np.array([[0.0, 1.0]]))
    message = str(info.value)
    assert "largest delta_A" not in message
    assert "detectable" in message
    assert isinstance(info.value, LmiInfeasibleError)
    assert info.value.largest_feasible_delta_a is None


def test_n2_box_can_exceed_one_over_sqrt6() -> None:
    # method.md's 1/√6 limit is for n >= 3; for n = 2 the bisection finds ≈ 1/√3 on this box.
    with pytest.raises(LmiInfeasibleError) as info:
        design_paper("n2", *BOX_N2, 3.1)
    largest = info.value.largest_feasible_delta_a
    assert largest is not None
    assert largest == pytest.approx(1.0 / math.sqrt(3.0), abs=0.01)


# --- SCS is never trusted -------------------------------------------------------------------


def test_scs_false_optimal_at_3_1_is_rejected() -> None:
    V = vertices(*BOX1)
    # The paper's literal problem (P ≻ 0 only, no scale fixed) with SCS's default accuracy:
    # SCS has been seen to claim "optimal" for a point near 0 (method.md §7).
    literal = PaperLMI(V, p_floor=1e-6).solve(3.1, solver="SCS", solver_options={})
    assert not literal.verified
    if literal.status in POINT_STATUSES:
        assert literal.check is not None and literal.check.failures
        assert "rejected by the independent check" in literal.describe()
    # The normalized problem with SCS: whatever it claims, nothing verified.
    assert not PaperLMI(V).solve(3.1, solver="SCS").verified
    # And the design with SCS only does not succeed at 3.1.
    with pytest.raises(InfeasibleError, match="mode 'scs'") as info:
        design_paper("scs", *BOX1, 3.1, solvers=("SCS",), bisect_tol=0.05)
    assert "is infeasible" not in str(info.value)  # SCS's claim is not reported as a proof


def test_verifier_rejects_a_tampered_solution() -> None:
    V = vertices(*BOX1)
    gain = design_paper("1", *BOX1, 0.3)
    L, P = _arrays(gain)
    Q = np.array(gain.Q)
    assert gain.varpi is not None
    assert verify_paper(V, P, L, Q, gain.varpi, 0.3).ok
    assert not verify_paper(V, P, L, -Q, gain.varpi, 0.3).ok
    assert not verify_paper(V, P, L, Q, gain.varpi, 3.1).ok
    assert not verify_paper(V, P, -L, Q, gain.varpi, 0.3).ok
    assert not verify_paper(V, P, L * np.nan, Q, gain.varpi, 0.3).ok


# --- the decay design -------------------------------------------------------------------------


@pytest.mark.parametrize("box", [BOX1, BOX2, BOX_N2], ids=["mode1", "mode2", "n2"])
def test_decay_design_gives_a_verified_stabilizing_gain(
    box: tuple[list[float], list[float]],
) -> None:
    gain = design_decay("d", *box, delta_a=3.1, kappa=100.0, mu=1000.0)
    assert gain.design == "decay"
    assert gain.status.endswith("; verified")
    assert gain.Q is None and gain.varpi is None
    assert gain.decay_rate is not None and gain.decay_rate > 0
    assert gain.delta_A == 3.1
    L, P = _arrays(gain)
    V = vertices(*box)
    check = verify_decay(V, P, L, gain.decay_rate, delta_a=3.1)
    assert check.ok, check.summary()
    assert check.margin["lyapunov_max_eig"] <= 0
    cl = closed_loop_max_real(V, L)
    assert cl < 0
    assert cl <= -gain.decay_rate + 1e-9
    assert np.linalg.norm(L) <= 1000.0 + 1e-6
    assert set(gain.to_json_dict()) == CONTRACT_KEYS
    # at δA = 3.1 the decay is not robust to an unstructured ‖ΔA‖ <= δA: reported, not hidden
    assert gain.margin["robust_decay_bound"] < 0


def test_decay_lmi_is_dpp_and_reused() -> None:
    lmi = DecayLMI(vertices(*BOX1))
    assert lmi.problem.is_dpp()
    assert lmi.solve(0.0).verified
    assert lmi.solve(1000.0).status == "infeasible"
    assert PaperLMI(vertices(*BOX1)).problem.is_dpp()


# --- bisection ---------------------------------------------------------------------------------


def test_bisect_largest_finds_a_threshold() -> None:
    def probe(x: float) -> float | None:
        return x if x < 0.3 else None

    bracket = bisect_largest(probe, 0.0, 1.0, 0.0, tol=1e-4)
    assert bracket.lo < 0.3 <= bracket.hi
    assert bracket.hi - bracket.lo <= 1e-4
    assert bracket.lo_solution == bracket.lo


def test_result_is_frozen_and_json_serialisable() -> None:
    gain = design_decay("m", *BOX_N2)
    with pytest.raises(AttributeError):
        gain.name = "other"  # type: ignore[misc]
    doc = json.loads(json.dumps(gain.to_json_dict()))
    assert doc["design"] == "decay"
    assert len(doc["L"]) == 2
    assert np.array(doc["P"]).shape == (2, 2)

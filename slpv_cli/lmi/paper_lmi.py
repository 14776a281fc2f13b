"""The paper's gain design: LMI (24), the Schur-complement form of eq. (18) (method.md §7).

For one mode with vertices ``A_i`` find ``P = Pᵀ ≻ 0``, ``M`` (n × 1, common to all vertices: the
index ``i`` on ``M`` in the paper is a typo), ``Q ≻ 0`` and ``ϖ > 0`` with, at every vertex,

    [ -(ϖ/6) I    P  ]
    [     P      Ξ_i ]  ⪯ 0,    Ξ_i = P A_i - M C + A_iᵀ P - Cᵀ Mᵀ + ϖ δA² I + Q,

and ``L = P⁻¹ M``. The problem is homogeneous in ``(P, M, Q, ϖ)``, so "minimize ϖ" has infimum 0
unless the scale is fixed: slpv imposes ``P ⪰ p_floor·I`` (default ``I``) and small strictness
margins. Eliminating ϖ shows that (24) asks ``‖(sI - A_i + LC)⁻¹‖∞ < 1/(√6 δA)``; with
``C = [1 0 … 0]`` and n >= 3 that norm is >= 1 for every L (its value at ω = 0 already is, see
``verify.delta_a_limit``), so no gain exists for ``δA >= 1/√6 ≈ 0.408`` (the paper's δA = 3.1 is
infeasible). method.md §7 states this for any n; for n = 2 the bound is ``√(1 + a1²)/√6`` at the
vertex with the smallest ``|a1|``, and for n = 1 there is none.

The cvxpy problem is built once per mode with δA² (and the objective weight) as DPP parameters, so
bisection over δA re-solves it without re-building.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import numpy.typing as npt

from slpv_cli.lmi.bisect import bisect_largest
from slpv_cli.lmi.errors import LmiInfeasibleError
from slpv_cli.lmi.result import ObserverGain
from slpv_cli.lmi.solvers import (
    DEFAULT_SOLVERS,
    INFEASIBLE_STATUSES,
    POINT_STATUSES,
    block_matrix,
    check_solvers,
    run_solver,
)
from slpv_cli.lmi.verify import (
    Check,
    VerifiedAttempt,
    delta_a_limit,
    verify_paper,
)
from slpv_cli.lmi.vertices import FloatArray, output_matrix, vertices

__all__ = [
    "THEORY_LIMIT",
    "PaperLMI",
    "PaperSolution",
    "design_paper",
    "largest_feasible_delta_a",
    "solve_fixed_gain",
]

THEORY_LIMIT = 1.0 / math.sqrt(6.0)
"""For n >= 3 and C = [1 0 … 0] no gain satisfies (24) when δA >= 1/√6 (method.md §7; for n = 2
the limit depends on a1, see ``verify.delta_a_limit``)."""


@dataclass(frozen=True)
class PaperSolution(VerifiedAttempt):
    """One solve of LMI (24) and its independent check.

    ``P, M, Q, varpi, L`` are ``None`` when the solver returned no point. ``check`` is ``None``
    when there was nothing to check. ``verified`` is the only acceptance criterion.
    """

    delta_a: float
    solver: str
    status: str
    seconds: float
    minimize_varpi: bool
    P: FloatArray | None
    M: FloatArray | None
    Q: FloatArray | None
    varpi: float | None
    L: FloatArray | None
    check: Check | None


class PaperLMI:
    """LMI (24) for one mode, built once; δA² is a ``cvxpy.Parameter``.

    Parameters
    ----------
    verts
        Vertices ``A_i``, shape (k, n, n) (see ``vertices``).
    C
        Output matrix (1 × n); default ``[1 0 … 0]`` (eq. 15).
    p_floor
        Normalization ``P ⪰ p_floor·I``: fixes the scale of the homogeneous LMI so that
        "minimize ϖ" is well posed (ϖ is then bounded away from 0: for ``Cx = 0`` the block
        gives ``p_floor·‖x‖ <= ‖Px‖ <= ϖ‖A_i x‖/3``).
    margin
        Strictness margins: ``Q ⪰ margin·I``, ``ϖ >= margin``, block ``⪯ -margin·I``; the
        verified block eigenvalues are then about ``-margin``.
    """

    def __init__(
        self,
        verts: FloatArray,
        *,
        C: FloatArray | None = None,
        p_floor: float = 1.0,
        margin: float = 1e-6,
    ) -> None:
        verts = np.asarray(verts, dtype=np.float64)
        if verts.ndim != 3 or verts.shape[1] != verts.shape[2]:
            raise ValueError(f"verts must have shape (k, n, n), got {verts.shape}")
        if not (p_floor > 0.0 and margin > 0.0):
            raise ValueError("p_floor and margin must be positive")
        n = verts.shape[1]
        self.verts = verts
        self.n = n
        self.C = output_matrix(n) if C is None else np.asarray(C, dtype=np.float64).reshape(1, n)
        self.p_floor = float(p_floor)
        self.margin = float(margin)

        eye = np.eye(n)
        self._delta2 = cp.Parameter(nonneg=True, name="delta_A_squared")
        self._weight = cp.Parameter(nonneg=True, name="objective_weight")
        self._P = cp.Variable((n, n), symmetric=True, name="P")
        self._M = cp.Variable((n, 1), name="M")
        self._Q = cp.Variable((n, n), symmetric=True, name="Q")
        self._varpi = cp.Variable(name="varpi")
        P, M, Q, varpi = self._P, self._M, self._Q, self._varpi
        constraints: list[Any] = [
            P >> self.p_floor * eye,
            Q >> self.margin * eye,
            varpi >= self.margin,
        ]
        for A in verts:
            X = P @ A - M @ self.C
            Xi = X + X.T + (self._delta2 * varpi) * eye + Q
            block = block_matrix([[-(varpi / 6.0) * eye, P], [P, Xi]])
            constraints.append(0.5 * (block + block.T) << -self.margin * np.eye(2 * n))
        self.problem = cp.Problem(cp.Minimize(self._weight * varpi), constraints)
        if not self.problem.is_dpp():  # pragma: no cover - construction guarantees it
            raise RuntimeError("LMI (24) is not DPP: bisection would re-compile every solve")

    def normalization(self, minimize_varpi: bool = True) -> str:
        """Text stating the normalization, margins and objective."""
        objective = "minimize varpi" if minimize_varpi else "feasibility point (no objective)"
        m = f"{self.margin:g}"
        return (
            f"P >= {self.p_floor:g}*I (fixes the scale of the homogeneous LMI (24)); "
            f"strictness margins Q >= {m}*I, varpi >= {m}, LMI (24) block <= -{m}*I; {objective}"
        )

    def solve(
        self,
        delta_a: float,
        *,
        solver: str = "CLARABEL",
        minimize_varpi: bool = True,
        solver_options: dict[str, Any] | None = None,
    ) -> PaperSolution:
        """Solve (24) at ``delta_a`` with one solver and check the answer with numpy."""
        if not (math.isfinite(delta_a) and delta_a >= 0.0):
            raise ValueError(f"delta_A must be finite and >= 0, got {delta_a}")
        self._delta2.value = float(delta_a) ** 2
        self._weight.value = 1.0 if minimize_varpi else 0.0
        outcome = run_solver(self.problem, solver, solver_options)
        P, M, Q, w = self._P.value, self._M.value, self._Q.value, self._varpi.value
        has_point = outcome.status in POINT_STATUSES and not any(v is None for v in (P, M, Q, w))
        if not has_point:
            return PaperSolution(
                delta_a,
                solver,
                outcome.status,
                outcome.seconds,
                minimize_varpi,
                None,
                None,
                None,
                None,
                None,
                None,
            )
        P_arr = np.asarray(P, dtype=np.float64)
        M_arr = np.asarray(M, dtype=np.float64).reshape(self.n, 1)
        Q_arr = np.asarray(Q, dtype=np.float64)
        varpi = float(np.asarray(w))
        try:
            L = np.asarray(np.linalg.solve(P_arr, M_arr), dtype=np.float64)
        except np.linalg.LinAlgError:
            L = np.full((self.n, 1), np.nan)
        check = verify_paper(self.verts, P_arr, L, Q_arr, varpi, delta_a, C=self.C)
        return PaperSolution(
            delta_a,
            solver,
            outcome.status,
            outcome.seconds,
            minimize_varpi,
            P_arr,
            M_arr,
            Q_arr,
            varpi,
            L,
            check,
        )

    def solve_verified(
        self,
        delta_a: float,
        *,
        solvers: Sequence[str] = DEFAULT_SOLVERS,
        minimize_varpi: bool = True,
    ) -> tuple[PaperSolution, ...]:
        """Try the solvers in order until one answer passes the check.

        Stops early when a solver claims infeasibility (Clarabel's claim comes with a
        certificate). SCS is only asked for a feasibility point: as a first-order method it does
        not reach the accuracy that the boundary optimum of ϖ needs (measured: its "optimal"
        points violate (24) by 1e-4 to 1e-2). Returns every attempt; the last one is verified
        if any is.
        """
        attempts: list[PaperSolution] = []
        for name in check_solvers(solvers):
            objective = minimize_varpi and name != "SCS"
            sol = self.solve(delta_a, solver=name, minimize_varpi=objective)
            attempts.append(sol)
            if sol.verified or sol.status in INFEASIBLE_STATUSES:
                break
        return tuple(attempts)

    def probe(
        self, delta_a: float, solvers: Sequence[str] = DEFAULT_SOLVERS
    ) -> PaperSolution | None:
        """The verified feasibility point at ``delta_a`` or ``None`` (for bisection)."""
        last = self.solve_verified(delta_a, solvers=solvers, minimize_varpi=False)[-1]
        return last if last.verified else None


def solve_fixed_gain(
    verts: FloatArray,
    L: npt.ArrayLike,
    delta_a: float,
    *,
    C: FloatArray | None = None,
    p_floor: float = 1.0,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
) -> PaperSolution:
    """LMI (24) in ``(P, Q, ϖ)`` with the gain fixed (``M = P L``): can this ``L`` satisfy (24)?

    Same normalization and margins as ``PaperLMI``; feasibility only. Built per call (not meant
    for bisection). The answer is checked like any other; ``status`` is the solver's claim.
    """
    verts = np.asarray(verts, dtype=np.float64)
    n = verts.shape[1]
    Cm = output_matrix(n) if C is None else np.asarray(C, dtype=np.float64).reshape(1, n)
    gain = np.asarray(L, dtype=np.float64).reshape(n, 1)
    eye = np.eye(n)
    P = cp.Variable((n, n), symmetric=True, name="P")
    Q = cp.Variable((n, n), symmetric=True, name="Q")
    varpi = cp.Variable(name="varpi")
    constraints: list[Any] = [P >> p_floor * eye, Q >> margin * eye, varpi >= margin]
    for A in verts:
        X = P @ (A - gain @ Cm)
        Xi = X + X.T + (float(delta_a) ** 2) * varpi * eye + Q
        block = block_matrix([[-(varpi / 6.0) * eye, P], [P, Xi]])
        constraints.append(0.5 * (block + block.T) << -margin * np.eye(2 * n))
    problem = cp.Problem(cp.Minimize(0), constraints)
    outcome = run_solver(problem, solver)
    if outcome.status not in POINT_STATUSES or P.value is None or Q.value is None:
        return PaperSolution(
            float(delta_a),
            solver,
            outcome.status,
            outcome.seconds,
            False,
            None,
            None,
            None,
            None,
            gain,
            None,
        )
    P_arr = np.asarray(P.value, dtype=np.float64)
    Q_arr = np.asarray(Q.value, dtype=np.float64)
    w = float(np.asarray(varpi.value))
    check = verify_paper(verts, P_arr, gain, Q_arr, w, delta_a, C=Cm)
    return PaperSolution(
        float(delta_a),
        solver,
        outcome.status,
        outcome.seconds,
        False,
        P_arr,
        P_arr @ gain,
        Q_arr,
        w,
        gain,
        check,
    )


def largest_feasible_delta_a(
    lmi: PaperLMI,
    *,
    upper: float | None = None,
    tol: float = 1e-3,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
) -> tuple[float, float, PaperSolution] | None:
    """Bisect for the largest δA with a verified solution of (24).

    Returns ``(lo, hi, solution_at_lo)``: a verified gain at ``lo``, none at ``hi`` (by the
    solvers or by ``delta_a_limit``), ``hi - lo <= tol``; or ``None`` when there is no verified
    gain even at δA = 0. The bracket's top is ``min(upper, delta_a_limit(...))``; without either,
    it grows by doubling from 1.
    """
    at_zero = lmi.probe(0.0, solvers)
    if at_zero is None:
        return None
    limit = delta_a_limit(lmi.verts, lmi.C)
    lo, lo_sol = 0.0, at_zero
    if upper is not None or math.isfinite(limit):
        hi = min(math.inf if upper is None else upper, limit)
        if hi <= 0.0:
            return (0.0, 0.0, at_zero)
    else:
        hi = 1.0
        while (sol := lmi.probe(hi, solvers)) is not None:
            lo, lo_sol = hi, sol
            hi *= 2.0
            if hi > 1e6:
                return (lo, math.inf, lo_sol)
    bracket = bisect_largest(lambda d: lmi.probe(d, solvers), lo, hi, lo_sol, tol=tol)
    return (bracket.lo, bracket.hi, bracket.lo_solution)


def _gain_from(name: str, lmi: PaperLMI, sol: PaperSolution, seconds: float) -> ObserverGain:
    assert sol.check is not None and sol.P is not None and sol.L is not None
    assert sol.Q is not None and sol.varpi is not None
    return ObserverGain.build(
        name=name,
        L=sol.L,
        P=sol.P,
        Q=sol.Q,
        varpi=sol.varpi,
        delta_A=sol.delta_a,
        design="paper",
        normalization=lmi.normalization(sol.minimize_varpi),
        solver=sol.solver,
        status=f"{sol.status}; verified",
        margin=sol.check.margin,
        closed_loop_max_real=sol.check.margin["closed_loop_max_real"],
        decay_rate=None,
        solve_time_s=seconds,
    )


def design_paper(
    name: str,
    a_lo: npt.ArrayLike,
    a_hi: npt.ArrayLike,
    delta_a: float,
    *,
    C: FloatArray | None = None,
    p_floor: float = 1.0,
    margin: float = 1e-6,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
    bisect_tol: float = 1e-3,
) -> ObserverGain:
    """Gain of mode ``name`` by LMI (24) at ``delta_a``, minimizing ϖ under ``P ⪰ p_floor·I``.

    Raises
    ------
    LmiInfeasibleError
        (an ``InfeasibleError``) when no verified solution exists at ``delta_a``. The message names
        the mode and the largest δA for which a gain exists (bisection to ``bisect_tol``), or says
        that there is none for any δA (not even δA = 0).
    """
    start = time.perf_counter()
    lmi = PaperLMI(vertices(a_lo, a_hi), C=C, p_floor=p_floor, margin=margin)
    attempts = lmi.solve_verified(delta_a, solvers=solvers, minimize_varpi=True)
    if not attempts[-1].verified and attempts[-1].status not in INFEASIBLE_STATUSES:
        # The minimum of ϖ sits on the boundary; an interior point may verify where it did not.
        attempts += lmi.solve_verified(delta_a, solvers=solvers, minimize_varpi=False)
    if attempts[-1].verified:
        return _gain_from(name, lmi, attempts[-1], time.perf_counter() - start)

    requested = "; ".join(a.describe() for a in attempts)
    claimed = any(a.status == cp.INFEASIBLE and a.solver == "CLARABEL" for a in attempts)
    verdict = "is infeasible" if claimed else "has no verified solution"
    head = f"mode '{name}': LMI (24) {verdict} at observer.delta_A = {delta_a:g} ({requested})"
    found = (
        None
        if delta_a == 0.0
        else largest_feasible_delta_a(lmi, upper=delta_a, tol=bisect_tol, solvers=solvers)
    )
    default_c = bool(np.array_equal(lmi.C, output_matrix(lmi.n)))
    if found is None:
        if delta_a == 0.0:
            zero_text = ""
        else:
            zero = lmi.solve_verified(0.0, solvers=solvers, minimize_varpi=False)
            zero_text = f" ({'; '.join(a.describe() for a in zero)})"
        if default_c:
            text = (
                f"{head}; the solver finds no gain for any delta_A, not even delta_A = 0"
                f"{zero_text}. With companion vertices and C = [1 0 ... 0] a gain does exist in "
                "exact arithmetic for small delta_A (high-gain argument), so this is a numerical "
                "failure: the a-box is too wide for the solver. Check or narrow the mode's a-box"
            )
        else:
            text = (
                f"{head}; no gain exists for any delta_A, not even delta_A = 0{zero_text}: no "
                "common P and gain L make every vertex A_i - L C stable. Check that (A_i, C) is "
                "detectable at every vertex and the mode's a-box"
            )
        raise LmiInfeasibleError(
            text, mode=name, design="paper", delta_a=delta_a, largest_feasible_delta_a=None
        )
    lo, hi, _ = found
    limit = delta_a_limit(lmi.verts, lmi.C)
    theory = (
        f"; no gain exists for delta_A >= {limit:.3f} (gain-independent bound of the H-infinity "
        "form of (24))"
        if math.isfinite(limit)
        else ""
    )
    raise LmiInfeasibleError(
        f"{head}; the largest delta_A for which a gain exists is {lo:.3f} (bisection, tol "
        f"{bisect_tol:g}: verified gain at {lo:.4f}, none at {hi:.4f}){theory}. Use "
        "observer.delta_A <= that value or the decay design (observer.design = 'decay')",
        mode=name,
        design="paper",
        delta_a=delta_a,
        largest_feasible_delta_a=lo,
    )

"""An alternative gain design that exists when LMI (24) does not: a common-P decay-rate LMI.

For one mode with vertices ``A_i`` (eq. 14, Assumption 6) find ``P = Pᵀ`` and ``M = P L`` with

    I ⪯ P ⪯ κ I,   ‖M‖₂ <= μ,
    P A_i - M C + A_iᵀ P - Cᵀ Mᵀ + 2α P ⪯ -ε I   for every vertex,

and maximize α. Then ``V = eᵀPe`` decays at least like ``e^{-2αt}`` for the error dynamics
``ė = (A(t) - LC) e`` of eq. (21) without the disturbance terms, for every (even time-varying)
convex combination of the vertices; ``Re eig(A_i - LC) <= -α``; and ``‖L‖₂ = ‖P⁻¹M‖₂ <= μ``
because ``P ⪰ I``. α multiplies P (bilinear), so α is a DPP parameter and the problem, built once,
is re-solved in a bisection on α. With ``C = [1 0 … 0]`` every vertex pair ``(A_i, C)`` is
observable (companion form), and the high-gain argument makes the LMI feasible for α >= 0 when μ
is large enough.

Under an extra perturbation ``ΔA(t)`` with ``‖ΔA‖₂ <= δA`` the same ``V`` still decays at rate
``α - cond(P)·δA`` when that is positive (reported as ``robust_decay_bound``).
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
from cvxpy.atoms.norm import norm

from slpv_cli.lmi.bisect import bisect_largest, expand_upper
from slpv_cli.lmi.errors import LmiInfeasibleError
from slpv_cli.lmi.result import ObserverGain
from slpv_cli.lmi.solvers import (
    DEFAULT_SOLVERS,
    INFEASIBLE_STATUSES,
    POINT_STATUSES,
    check_solvers,
    run_solver,
)
from slpv_cli.lmi.verify import Check, VerifiedAttempt, verify_decay
from slpv_cli.lmi.vertices import FloatArray, output_matrix, vertices

__all__ = ["DecayLMI", "DecaySolution", "design_decay"]


@dataclass(frozen=True)
class DecaySolution(VerifiedAttempt):
    """One solve of the decay LMI at a fixed α and its independent check."""

    alpha: float
    solver: str
    status: str
    seconds: float
    P: FloatArray | None
    M: FloatArray | None
    L: FloatArray | None
    check: Check | None


class DecayLMI:
    """The decay-rate LMI for one mode, built once; α is a ``cvxpy.Parameter``.

    Parameters
    ----------
    verts
        Vertices ``A_i``, shape (k, n, n).
    C
        Output matrix (1 × n); default ``[1 0 … 0]``.
    kappa
        ``P ⪯ κ I`` (with ``P ⪰ I``): bounds cond(P), hence the transient overshoot ``√κ``.
    mu
        ``‖M‖₂ <= μ``, hence ``‖L‖₂ <= μ``.
    margin
        Strictness margin ε of the vertex inequalities.
    delta_a
        Only used to report ``robust_decay_bound``.
    """

    def __init__(
        self,
        verts: FloatArray,
        *,
        C: FloatArray | None = None,
        kappa: float = 100.0,
        mu: float = 1000.0,
        margin: float = 1e-6,
        delta_a: float = 0.0,
    ) -> None:
        verts = np.asarray(verts, dtype=np.float64)
        if verts.ndim != 3 or verts.shape[1] != verts.shape[2]:
            raise ValueError(f"verts must have shape (k, n, n), got {verts.shape}")
        if not (kappa >= 1.0 and mu > 0.0 and margin > 0.0 and delta_a >= 0.0):
            raise ValueError("need kappa >= 1, mu > 0, margin > 0, delta_a >= 0")
        n = verts.shape[1]
        self.verts = verts
        self.n = n
        self.C = output_matrix(n) if C is None else np.asarray(C, dtype=np.float64).reshape(1, n)
        self.kappa = float(kappa)
        self.mu = float(mu)
        self.margin = float(margin)
        self.delta_a = float(delta_a)

        eye = np.eye(n)
        self._alpha = cp.Parameter(name="alpha")
        self._P = cp.Variable((n, n), symmetric=True, name="P")
        self._M = cp.Variable((n, 1), name="M")
        P, M = self._P, self._M
        constraints: list[Any] = [
            P >> eye,
            P << self.kappa * eye,
            norm(M, "fro") <= self.mu,
        ]
        for A in verts:
            X = P @ A - M @ self.C
            lhs = X + X.T + 2.0 * (self._alpha * P)
            constraints.append(0.5 * (lhs + lhs.T) << -self.margin * eye)
        self.problem = cp.Problem(cp.Minimize(0), constraints)
        if not self.problem.is_dpp():  # pragma: no cover - construction guarantees it
            raise RuntimeError("the decay LMI is not DPP")

    @property
    def normalization(self) -> str:
        """Text stating the normalization, bounds and margin."""
        return (
            f"I <= P <= {self.kappa:g}*I, ||M||_2 <= {self.mu:g} (so ||L||_2 <= {self.mu:g}); "
            f"P(A_i - L C) + (A_i - L C)^T P + 2*alpha*P <= -{self.margin:g}*I at every vertex; "
            "alpha maximized by bisection"
        )

    def solve(self, alpha: float, *, solver: str = "CLARABEL") -> DecaySolution:
        """Solve at decay rate ``alpha`` with one solver and check the answer with numpy."""
        if not math.isfinite(alpha):
            raise ValueError(f"alpha must be finite, got {alpha}")
        self._alpha.value = float(alpha)
        outcome = run_solver(self.problem, solver)
        P, M = self._P.value, self._M.value
        if outcome.status not in POINT_STATUSES or P is None or M is None:
            return DecaySolution(
                alpha, solver, outcome.status, outcome.seconds, None, None, None, None
            )
        P_arr = np.asarray(P, dtype=np.float64)
        M_arr = np.asarray(M, dtype=np.float64).reshape(self.n, 1)
        try:
            L = np.asarray(np.linalg.solve(P_arr, M_arr), dtype=np.float64)
        except np.linalg.LinAlgError:
            L = np.full((self.n, 1), np.nan)
        check = verify_decay(self.verts, P_arr, L, alpha, C=self.C, delta_a=self.delta_a)
        return DecaySolution(alpha, solver, outcome.status, outcome.seconds, P_arr, M_arr, L, check)

    def solve_verified(
        self, alpha: float, *, solvers: Sequence[str] = DEFAULT_SOLVERS
    ) -> tuple[DecaySolution, ...]:
        """Try the solvers in order until one answer passes the check (see ``PaperLMI``)."""
        attempts: list[DecaySolution] = []
        for name in check_solvers(solvers):
            sol = self.solve(alpha, solver=name)
            attempts.append(sol)
            if sol.verified or sol.status in INFEASIBLE_STATUSES:
                break
        return tuple(attempts)

    def probe(self, alpha: float, solvers: Sequence[str] = DEFAULT_SOLVERS) -> DecaySolution | None:
        """The verified solution at ``alpha`` or ``None`` (for bisection)."""
        last = self.solve_verified(alpha, solvers=solvers)[-1]
        return last if last.verified else None


def design_decay(
    name: str,
    a_lo: npt.ArrayLike,
    a_hi: npt.ArrayLike,
    *,
    delta_a: float = 0.0,
    C: FloatArray | None = None,
    kappa: float = 100.0,
    mu: float = 1000.0,
    margin: float = 1e-6,
    alpha_tol: float = 1e-3,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
) -> ObserverGain:
    """Gain of mode ``name`` maximizing the guaranteed decay rate α (common P over the vertices).

    α is bisected to the relative tolerance ``alpha_tol``; the returned gain is the verified
    solution at the largest verified α (``decay_rate``). ``delta_a`` is recorded and used for the
    ``robust_decay_bound`` margin only.

    Raises
    ------
    LmiInfeasibleError
        When there is no verified solution even at α = 0 (μ too small for the box, or a vertex
        pair ``(A_i, C)`` that is not detectable).
    """
    start = time.perf_counter()
    lmi = DecayLMI(vertices(a_lo, a_hi), C=C, kappa=kappa, mu=mu, margin=margin, delta_a=delta_a)
    at_zero = lmi.solve_verified(0.0, solvers=solvers)
    if not at_zero[-1].verified:
        raise LmiInfeasibleError(
            f"mode '{name}': the decay design has no verified solution even at alpha = 0 "
            f"({'; '.join(a.describe() for a in at_zero)}) with observer.kappa = {kappa:g}, "
            f"observer.mu = {mu:g}: increase observer.mu (the bound on ||L||) or observer.kappa, "
            "and check that (A_i, C) is detectable at every vertex",
            mode=name,
            design="decay",
            delta_a=delta_a,
        )

    def probe(alpha: float) -> DecaySolution | None:
        return lmi.probe(alpha, solvers)

    grown = expand_upper(probe, 0.0, at_zero[-1], start=1.0, factor=2.0, limit=1e6)
    if grown is None:  # pragma: no cover - ‖M‖ <= μ and P ⪯ κI bound α
        raise RuntimeError("decay rate unbounded: the LMI is not normalized")
    bracket = bisect_largest(
        probe, grown.lo, grown.hi, grown.lo_solution, tol=alpha_tol, relative=True
    )
    sol = bracket.lo_solution
    assert sol.check is not None and sol.P is not None and sol.L is not None
    return ObserverGain.build(
        name=name,
        L=sol.L,
        P=sol.P,
        Q=None,
        varpi=None,
        delta_A=delta_a,
        design="decay",
        normalization=lmi.normalization,
        solver=sol.solver,
        status=f"{sol.status}; verified",
        margin=sol.check.margin,
        closed_loop_max_real=sol.check.margin["closed_loop_max_real"],
        decay_rate=sol.alpha,
        solve_time_s=time.perf_counter() - start,
    )

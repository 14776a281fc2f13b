"""Running a built cvxpy problem with a named conic solver, without trusting its verdict.

Clarabel (interior point) is the default; SCS (first-order) is only a fallback, and on LMI (24) at
the paper's δA = 3.1 it has been seen to report a false ``optimal`` (method.md §7). The status
strings returned here are the solver's raw claims; acceptance is decided by ``verify.py``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
from cvxpy.atoms.affine.bmat import bmat as _bmat
from cvxpy.reductions.solvers.defines import installed_solvers as _installed_solvers

__all__ = [
    "DEFAULT_SOLVERS",
    "INFEASIBLE_STATUSES",
    "POINT_STATUSES",
    "SCS_OPTIONS",
    "SolveOutcome",
    "block_matrix",
    "check_solvers",
    "installed_solvers",
    "run_solver",
]

DEFAULT_SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS")
"""Clarabel first; SCS only when Clarabel gives no verified answer and no infeasibility claim."""

POINT_STATUSES = frozenset({cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.USER_LIMIT})
"""Statuses after which a candidate point may exist (still to be verified)."""

INFEASIBLE_STATUSES = frozenset({cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE})
"""Statuses that claim infeasibility; no further solver is tried after them (SCS would take
seconds and its verdict is no more trustworthy). Only ``cp.INFEASIBLE`` is reported as "is
infeasible"; ``infeasible_inaccurate`` is reported as "no verified solution"."""


SCS_OPTIONS: Mapping[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20_000}
"""SCS settings used unless overridden: its default accuracy (1e-4) gives points that violate the
LMIs by ~1e-2 on the paper's example."""


@dataclass(frozen=True)
class SolveOutcome:
    """The solver's raw status (``"solver_error: …"`` if it raised) and its wall time (s)."""

    solver: str
    status: str
    seconds: float


def run_solver(
    problem: Any,
    solver: str,
    options: Mapping[str, Any] | None = None,
) -> SolveOutcome:
    """Solve ``problem`` (a DPP ``cvxpy.Problem`` whose parameters are set) with ``solver``.

    ``options=None`` means the defaults (``SCS_OPTIONS`` for SCS). Warnings about inaccurate
    solutions are silenced: every point is checked independently.
    """
    if solver not in installed_solvers():
        return SolveOutcome(solver, "solver_error: not installed", 0.0)
    if options is None:
        options = SCS_OPTIONS if solver == "SCS" else {}
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem.solve(solver=solver, **dict(options))
        status = str(problem.status)
    except cp.error.SolverError as err:
        status = f"solver_error: {err}"
    return SolveOutcome(solver, status, time.perf_counter() - start)


def check_solvers(solvers: Sequence[str]) -> tuple[str, ...]:
    """Validate a solver sequence (non-empty, known names) and return it as a tuple."""
    names = tuple(s.upper() for s in solvers)
    if not names:
        raise ValueError("at least one solver is needed")
    unknown = [s for s in names if s not in DEFAULT_SOLVERS]
    if unknown:
        raise ValueError(f"unsupported solver(s) {unknown}; use CLARABEL and/or SCS")
    return names


def installed_solvers() -> list[str]:
    """Names of the solvers cvxpy can use here (typed wrapper)."""
    return [str(s) for s in _installed_solvers()]  # type: ignore[no-untyped-call]


def block_matrix(blocks: list[list[Any]]) -> Any:
    """``cvxpy.bmat`` (typed wrapper): a block matrix expression from rows of blocks."""
    return _bmat(blocks)  # type: ignore[no-untyped-call]

"""Bisection for the largest value of a scalar at which a monotone feasibility probe succeeds.

Used for the largest δA for which LMI (24) has a verified solution, and for the largest decay rate
α of the decay design. The probe returns the verified solution or ``None``; ``lo`` is always a
point with a verified solution, so the answer is never an unverified claim.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

__all__ = ["Bracket", "bisect_largest", "expand_upper"]

S = TypeVar("S")


@dataclass(frozen=True)
class Bracket(Generic[S]):
    """``lo`` has a verified solution ``lo_solution``; ``hi`` had none."""

    lo: float
    hi: float
    lo_solution: S
    evaluations: int


def bisect_largest(
    probe: Callable[[float], S | None],
    lo: float,
    hi: float,
    lo_solution: S,
    *,
    tol: float,
    relative: bool = False,
    max_evaluations: int = 200,
) -> Bracket[S]:
    """Shrink ``[lo, hi]`` (probe feasible at ``lo``, not at ``hi``) until ``hi - lo <= tol``.

    With ``relative=True`` the stopping width is ``tol * max(1, |lo|)``. Assumes the feasible set
    is an interval containing ``lo`` (true for δA in (24) and for α in the decay LMI).
    """
    if not lo < hi:
        raise ValueError(f"need lo < hi, got [{lo}, {hi}]")
    if not tol > 0.0:
        raise ValueError(f"tol must be positive, got {tol}")
    best = lo_solution
    evaluations = 0
    while hi - lo > (tol * max(1.0, abs(lo)) if relative else tol):
        if evaluations >= max_evaluations:
            break
        mid = 0.5 * (lo + hi)
        evaluations += 1
        sol = probe(mid)
        if sol is None:
            hi = mid
        else:
            lo, best = mid, sol
    return Bracket(lo=lo, hi=hi, lo_solution=best, evaluations=evaluations)


def expand_upper(
    probe: Callable[[float], S | None],
    lo: float,
    lo_solution: S,
    *,
    start: float,
    factor: float = 2.0,
    limit: float = 1e6,
) -> Bracket[S] | None:
    """Grow ``hi = start, start·factor, …`` until the probe fails; ``None`` if it never does by
    ``limit`` (the feasible set looks unbounded)."""
    if not (start > lo and factor > 1.0):
        raise ValueError("need start > lo and factor > 1")
    best = lo_solution
    hi = start
    evaluations = 0
    while hi <= limit:
        evaluations += 1
        sol = probe(hi)
        if sol is None:
            return Bracket(lo=lo, hi=hi, lo_solution=best, evaluations=evaluations)
        lo, best = hi, sol
        hi *= factor
    return None

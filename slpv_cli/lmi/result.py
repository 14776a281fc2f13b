"""The verified observer gain of one mode, and its JSON form."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from slpv_cli.lmi.vertices import FloatArray

__all__ = ["Design", "ObserverGain"]

Design = Literal["paper", "decay"]


def _vec(x: FloatArray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(x, dtype=np.float64).ravel())


def _mat(x: FloatArray) -> tuple[tuple[float, ...], ...]:
    return tuple(_vec(row) for row in np.asarray(x, dtype=np.float64))


@dataclass(frozen=True)
class ObserverGain:
    """A gain ``L(σ)`` for the observer (16)-(17), with the certificate that it was checked.

    Only built from a solution that passed the independent numpy check (``verify.py``); ``status``
    holds the solver's raw status followed by ``"; verified"``.

    Attributes
    ----------
    name
        The mode's name.
    L
        Observer gain, length n: ``A_i - L C`` is Hurwitz at every vertex.
    P
        Lyapunov matrix ``P = Pᵀ ≻ 0`` (n × n).
    Q
        ``Q ≻ 0`` of eq. (18) for the paper's design, ``None`` for the decay design.
    varpi
        ``ϖ > 0`` of LMI (24) for the paper's design (depends on the normalization), else ``None``.
    delta_A
        The δA the gain was designed for (paper) or evaluated at (decay, see ``margin``).
    design
        ``"paper"`` (LMI (24)) or ``"decay"`` (common-P decay-rate LMI).
    normalization
        The normalization and strictness margins that make the problem well posed.
    solver
        The solver whose answer was verified (``"CLARABEL"`` or ``"SCS"``).
    status
        ``"<raw solver status>; verified"``.
    margin
        The independent check's numbers (eigenvalues; see ``verify.py``).
    closed_loop_max_real
        ``max_i max Re eig(A_i - L C)`` over the vertices (< 0).
    decay_rate
        Guaranteed decay rate α of the decay design (``None`` for the paper's design).
    solve_time_s
        Wall time of the whole design of this mode (build, solves, bisection, check), seconds.
    """

    name: str
    L: tuple[float, ...]
    P: tuple[tuple[float, ...], ...]
    Q: tuple[tuple[float, ...], ...] | None
    varpi: float | None
    delta_A: float  # noqa: N815 - the JSON contract's key
    design: Design
    normalization: str
    solver: str
    status: str
    margin: Mapping[str, float]
    closed_loop_max_real: float
    decay_rate: float | None
    solve_time_s: float

    @classmethod
    def build(
        cls,
        *,
        name: str,
        L: FloatArray,
        P: FloatArray,
        Q: FloatArray | None,
        varpi: float | None,
        delta_A: float,
        design: Design,
        normalization: str,
        solver: str,
        status: str,
        margin: Mapping[str, float],
        closed_loop_max_real: float,
        decay_rate: float | None,
        solve_time_s: float,
    ) -> ObserverGain:
        """Build from numpy arrays (stored as immutable tuples of floats)."""
        return cls(
            name=name,
            L=_vec(L),
            P=_mat(P),
            Q=None if Q is None else _mat(Q),
            varpi=None if varpi is None else float(varpi),
            delta_A=float(delta_A),
            design=design,
            normalization=normalization,
            solver=solver,
            status=status,
            margin=MappingProxyType({k: float(v) for k, v in margin.items()}),
            closed_loop_max_real=float(closed_loop_max_real),
            decay_rate=None if decay_rate is None else float(decay_rate),
            solve_time_s=float(solve_time_s),
        )

    def gain(self) -> FloatArray:
        """``L`` as a column, shape (n, 1), ready for ``A - L @ C``."""
        return np.array(self.L, dtype=np.float64).reshape(-1, 1)

    def lyapunov(self) -> FloatArray:
        """``P`` as an (n, n) array."""
        return np.array(self.P, dtype=np.float64)

    def to_json_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict with the contract's keys."""
        return {
            "name": self.name,
            "L": list(self.L),
            "P": [list(r) for r in self.P],
            "Q": None if self.Q is None else [list(r) for r in self.Q],
            "varpi": self.varpi,
            "delta_A": self.delta_A,
            "design": self.design,
            "normalization": self.normalization,
            "solver": self.solver,
            "status": self.status,
            "margin": dict(self.margin),
            "closed_loop_max_real": self.closed_loop_max_real,
            "decay_rate": self.decay_rate,
            "solve_time_s": self.solve_time_s,
        }

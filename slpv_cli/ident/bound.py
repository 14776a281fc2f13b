"""The error bound δ: Theorem 1 / Remark 2 (method.md §4), a fixed δ, or a data-free rule.

Theorem 1 as printed:  ‖θ̃‖2 ≤ (T ‖f‖1 ‖Ψ‖2 / η2) (ε_θ φ+ + ε+ / T),  and Remark 2: δ = ‖θ̃‖2 / √r.
Known errors of the paper, reported with every result and never hidden:
- the proof bounds ‖Υ⁻¹‖ by 1/(T η1); the printed formula uses η2, so it is not a guarantee;
- Remark 2 inverts an inequality: ‖θ̃‖∞ ≤ ‖θ̃‖2, not ‖θ̃‖2 / √r.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from slpv_cli.types import ModeBox


@dataclass(frozen=True)
class TheoremTerms:
    T: float
    f_l1: float
    psi_norm: float
    eta1: float
    eta2: float
    eps_theta: float
    phi_plus: float
    eps_plus: float
    r: int


@dataclass(frozen=True)
class TheoremBound:
    """‖θ̃‖2 as printed (η2), δ of Remark 2, and the two corrected readings."""

    theta_err_2: float  # the printed formula (with η2)
    delta: float  # Remark 2 as printed: theta_err_2 / sqrt(r)
    theta_err_2_eta1: float  # the proof's actual bound (η1)
    delta_inf_correct: float  # ‖θ̃‖∞ ≤ ‖θ̃‖2: theta_err_2, not / sqrt(r)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def theorem1(terms: TheoremTerms) -> TheoremBound:
    """Theorem 1, eq. (11), and Remark 2. With the paper's terms (T = 5, ‖f‖1 = 3.6391,
    ‖Ψ‖2 = 27.2013, η2 = 272.8114, ε_θ = 0.4055, φ+ = 27.0659, ε+ = 9.6, r = 4): 23.3948 and
    δ = 11.6974 (*checked*)."""
    inner = terms.eps_theta * terms.phi_plus + terms.eps_plus / terms.T
    err2 = terms.T * terms.f_l1 * terms.psi_norm / terms.eta2 * inner
    err2_eta1 = (
        terms.T * terms.f_l1 * terms.psi_norm / terms.eta1 * inner if terms.eta1 > 0 else math.inf
    )
    return TheoremBound(
        theta_err_2=err2,
        delta=err2 / math.sqrt(terms.r),
        theta_err_2_eta1=err2_eta1,
        delta_inf_correct=err2,
    )


def pair_gaps(a: ModeBox, b: ModeBox) -> np.ndarray:
    """Per parameter, the distance between the two intervals (≤ 0 where they overlap)."""
    return np.asarray(np.maximum(a.lo - b.hi, b.lo - a.hi), dtype=np.float64)


def separability_limit(boxes: tuple[ModeBox, ...]) -> float:
    """The largest δ for which every pair of inflated boxes Ω_iδ, Ω_jδ stays disjoint: half the
    smallest (over pairs) of the largest (over parameters) interval distance."""
    limits = [
        float(pair_gaps(boxes[i], boxes[j]).max()) / 2.0
        for i in range(len(boxes))
        for j in range(i + 1, len(boxes))
    ]
    return max(0.0, min(limits))

"""The boxes Ω_σ and the δ-inflated boxes Ω_σδ (Remark 2); Definitions 1–2 checked against δ."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.bound import pair_gaps
from slpv_cli.types import ModeBox

F64 = npt.NDArray[np.float64]


def inflate(box: ModeBox, delta: float) -> ModeBox:
    """Ω_σδ: every interval widened by δ on both sides (Remark 2)."""
    return ModeBox(name=box.name, lo=box.lo - delta, hi=box.hi + delta)


def membership(theta: F64, boxes: tuple[ModeBox, ...], delta: float) -> npt.NDArray[np.bool_]:
    """(N, q): θ̂(k) ∈ Ω_σδ for every mode σ (False where θ̂ is NaN)."""
    lo = np.stack([b.lo for b in boxes]) - delta  # (q, r)
    hi = np.stack([b.hi for b in boxes]) + delta
    out = np.empty((theta.shape[0], len(boxes)), dtype=bool)
    for s in range(len(boxes)):  # loop over modes, not samples
        out[:, s] = np.all((theta >= lo[s]) & (theta <= hi[s]), axis=1)
    return out


def distinguishability_warnings(
    boxes: tuple[ModeBox, ...], delta: float, names: list[str]
) -> list[str]:
    """Definitions 1–2 with the inflated boxes: name the modes and parameters that δ makes
    indistinguishable. Empty when every pair of inflated boxes is disjoint."""
    warnings: list[str] = []
    q = len(boxes)
    for i in range(q):
        for j in range(i + 1, q):
            a, b = boxes[i], boxes[j]
            gaps = pair_gaps(a, b)
            true_overlap = [names[k] for k in range(len(names)) if gaps[k] <= 0]
            if len(true_overlap) == len(names):
                warnings.append(
                    f"modes '{a.name}' and '{b.name}': the true boxes Ω intersect in every "
                    "parameter; while θ stays in the intersection the mode is not observable "
                    "(Definition 2)"
                )
                continue
            separating = [names[k] for k in range(len(names)) if gaps[k] > 2 * delta]
            if separating:
                continue
            inside = []
            for x, y in ((a, b), (b, a)):
                if np.all(x.lo >= y.lo - delta) and np.all(x.hi <= y.hi + delta):
                    inside.append((x.name, y.name))
            best = int(np.argmax(gaps))
            msg = (
                f"modes '{a.name}' and '{b.name}' are not distinguishable with δ = {delta:.4g}: "
                f"their inflated boxes overlap in every parameter (the widest separation is "
                f"{names[best]}, gap {gaps[best]:.4g} ≤ 2δ = {2 * delta:.4g}); θ̂ in the overlap "
                f"is ambiguous and σ̂ is held. δ must be below {gaps.max() / 2:.4g} to separate "
                "them: a smaller bound.delta (bound.method = fixed) or bound.fraction "
                "(bound.method = separable)"
            )
            for x_name, y_name in inside:
                msg += (
                    f"; the whole box Ω of mode '{x_name}' lies inside Ω_δ of mode '{y_name}', "
                    f"so mode '{x_name}' can never be told from '{y_name}'"
                )
            warnings.append(msg)
    if q > 2:
        lo = np.max(np.stack([b.lo for b in boxes]), axis=0)
        hi = np.min(np.stack([b.hi for b in boxes]), axis=0)
        if np.all(lo <= hi):
            warnings.append(
                "all true boxes share a common intersection: the discrete state is not "
                "observable while θ stays in it (Definition 2)"
            )
    return warnings

"""The boxes Ω_σ and the δ-inflated boxes Ω_σδ (Remark 2); Definitions 1–2 checked against δ."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slpv_cli.analysis import BoxesIntersect, CommonIntersection, Indistinguishable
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
) -> list[BoxesIntersect | Indistinguishable | CommonIntersection]:
    """Definitions 1–2 with the inflated boxes: the pairs of modes whose true boxes intersect in
    every parameter, the pairs δ makes indistinguishable (with the parameter of their widest
    separation, and the boxes that lie whole inside the other's inflated box), and whether all
    boxes (q > 2) share a common intersection. Empty when every pair of inflated boxes is
    disjoint. The texts are made in report/warning_text.py."""
    found: list[BoxesIntersect | Indistinguishable | CommonIntersection] = []
    q = len(boxes)
    for i in range(q):
        for j in range(i + 1, q):
            a, b = boxes[i], boxes[j]
            gaps = pair_gaps(a, b)
            if np.all(gaps <= 0):
                found.append(BoxesIntersect(a.name, b.name))
                continue
            if np.any(gaps > 2 * delta):
                continue
            nested = tuple(
                (x.name, y.name)
                for x, y in ((a, b), (b, a))
                if np.all(x.lo >= y.lo - delta) and np.all(x.hi <= y.hi + delta)
            )
            best = int(np.argmax(gaps))
            found.append(
                Indistinguishable(a.name, b.name, delta, names[best], float(gaps[best]), nested)
            )
    if q > 2:
        lo = np.max(np.stack([b.lo for b in boxes]), axis=0)
        hi = np.min(np.stack([b.hi for b in boxes]), axis=0)
        if np.all(lo <= hi):
            found.append(CommonIntersection())
    return found

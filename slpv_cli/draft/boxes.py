"""Placeholder mode boxes: a split of the trial run's θ̂ range, so that a first `slpv analyze`
runs. They say nothing about the machine's modes and are marked to be replaced."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


def _r(x: float, digits: int = 3) -> float:
    return float(f"{x:.{digits}g}")


def _band(a: float, b: float, prev_hi: float | None) -> list[float]:
    """[a, b] rounded to the fewest digits (3 … 8) that keep it non-empty and above `prev_hi`."""
    for digits in range(3, 9):
        lo, hi = _r(a, digits), _r(b, digits)
        if lo < hi and (prev_hi is None or lo > prev_hi):
            return [lo, hi]
    return [float(a), float(b)]


def placeholder_boxes(theta: F64, names: list[str], q: int) -> list[dict[str, list[float]]]:
    """`q` disjoint boxes: the parameter whose θ̂ varies most (relative to its size) is cut into
    q bands of its 5–95 % range, the others span their 1–99 % range. Without θ̂ (no excited
    window), boxes around a stable first guess (a_i < 0, b_j > 0)."""
    r = len(names)
    if theta.ndim != 2 or theta.shape[0] < 10 or theta.shape[1] != r:
        theta = np.array([[-1.0 if nm.startswith("a") else 1.0 for nm in names]])
        lo1 = hi99 = theta[0]
        lo5, hi95 = theta[0] * 0.5, theta[0] * 2.0
        lo5, hi95 = np.minimum(lo5, hi95), np.maximum(lo5, hi95)
        lo1, hi99 = lo5, hi95
    else:
        lo1, lo5, hi95, hi99 = np.percentile(theta, [1, 5, 95, 99], axis=0)
    spread = np.maximum(hi99 - lo1, 1e-6 * np.maximum(np.abs(lo1), np.abs(hi99)) + 1e-9)
    rel = (hi95 - lo5) / (np.abs(np.median(theta, axis=0)) + spread)
    j = int(np.argmax(rel))
    edges = np.linspace(lo5[j], hi95[j], q + 1)
    if not edges[-1] > edges[0]:
        edges = np.linspace(lo1[j] - spread[j], hi99[j] + spread[j], q + 1)
    gap = 0.05 * (edges[1] - edges[0])
    boxes = []
    prev: float | None = None
    for k in range(q):
        box: dict[str, list[float]] = {}
        for i, nm in enumerate(names):
            if i == j:
                box[nm] = _band(edges[k] + gap, edges[k + 1] - gap, prev)
                prev = box[nm][1]
            else:
                box[nm] = [_r(lo1[i] - 0.1 * spread[i]), _r(hi99[i] + 0.1 * spread[i])]
        boxes.append(box)
    return boxes

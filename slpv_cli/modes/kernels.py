"""Algorithm 1's compiled kernels (numba): the unique inflated box holding θ̂ per sample, and
the confirmation pass that turns those candidates into σ̂ (method.md §5).

The kernels work on int16 codes: a mode index ≥ 0, or a `Candidate` state (types.py) as its
integer value (numba compiles the module constants below into the loops).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.types import UNDECIDED, Candidate

F64 = npt.NDArray[np.float64]

NO_BOX = int(Candidate.NO_BOX)
AMBIGUOUS = int(Candidate.AMBIGUOUS)
INVALID = int(Candidate.INVALID)


@njit(cache=True)
def _box_candidates(
    theta: F64, lo: F64, hi: F64, valid: npt.NDArray[np.bool_]
) -> npt.NDArray[np.int16]:  # pragma: no cover - compiled
    N, r = theta.shape
    q = lo.shape[0]
    out = np.empty(N, dtype=np.int16)
    for k in range(N):
        if not valid[k]:
            out[k] = INVALID
            continue
        found = NO_BOX
        count = 0
        for s in range(q):
            inside = True
            for i in range(r):
                v = theta[k, i]
                if not (v >= lo[s, i] and v <= hi[s, i]):
                    inside = False
                    break
            if inside:
                count += 1
                found = s
        out[k] = found if count == 1 else (NO_BOX if count == 0 else AMBIGUOUS)
    return out


def box_candidates(
    theta: F64, lo: F64, hi: F64, valid: npt.NDArray[np.bool_]
) -> npt.NDArray[np.int16]:
    """Per sample: the index of the only box [lo, hi] (shape (q, r)) holding θ̂, or the
    `Candidate` state: NO_BOX (-1) when none holds it, AMBIGUOUS (-2) when several do, INVALID
    (-3) where θ̂ is not valid."""
    result: npt.NDArray[np.int16] = _box_candidates(
        np.ascontiguousarray(theta),
        np.ascontiguousarray(lo, dtype=np.float64),
        np.ascontiguousarray(hi, dtype=np.float64),
        np.ascontiguousarray(valid, dtype=np.bool_),
    )
    return result


@njit(cache=True)
def _algorithm1(
    cand: npt.NDArray[np.int16], confirm: int
) -> npt.NDArray[np.int16]:  # pragma: no cover
    N = cand.shape[0]
    sigma = np.empty(N, dtype=np.int16)
    current = UNDECIDED
    run = 0
    for k in range(N):
        c = cand[k]
        if k > 0 and c == cand[k - 1]:
            run += 1
        else:
            run = 1
        if c == INVALID:
            current = UNDECIDED  # θ̂ invalid: the decision is not carried across
        elif c >= 0 and run >= confirm:
            current = c
        sigma[k] = current
    return sigma


def algorithm1(cand: npt.NDArray[np.int16], confirm: int) -> npt.NDArray[np.int16]:
    """σ̂ per sample (UNDECIDED, -1, where undefined) from the per-sample unique-box candidates
    (Algorithm 1): a candidate mode becomes σ̂ once it held `confirm` samples in a row; an
    INVALID candidate drops the decision."""
    result: npt.NDArray[np.int16] = _algorithm1(
        np.ascontiguousarray(cand, dtype=np.int16), int(confirm)
    )
    return result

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
    cand: npt.NDArray[np.int16], confirm: int, state: npt.NDArray[np.int64]
) -> npt.NDArray[np.int16]:  # pragma: no cover
    """state = [σ̂, the current candidate's run, the previous candidate] before the first sample
    (the run 0 at the log's start), updated in place to after the last."""
    N = cand.shape[0]
    sigma = np.empty(N, dtype=np.int16)
    current = state[0]
    run = state[1]
    prev = state[2]
    for k in range(N):
        c = cand[k]
        if run > 0 and c == prev:
            run += 1
        else:
            run = 1
        prev = c
        if c == INVALID:
            current = UNDECIDED  # θ̂ invalid: the decision is not carried across
        elif c >= 0 and run >= confirm:
            current = c
        sigma[k] = current
    state[0] = current
    state[1] = run
    state[2] = prev
    return sigma


def algorithm1(
    cand: npt.NDArray[np.int16], confirm: int, state: npt.NDArray[np.int64] | None = None
) -> npt.NDArray[np.int16]:
    """σ̂ per sample (UNDECIDED, -1, where undefined) from the per-sample unique-box candidates
    (Algorithm 1): a candidate mode becomes σ̂ once it held `confirm` samples in a row; an
    INVALID candidate drops the decision. `state` (`algorithm1_start()`, updated in place)
    carries the decision from one block of a log to the next."""
    result: npt.NDArray[np.int16] = _algorithm1(
        np.ascontiguousarray(cand, dtype=np.int16),
        int(confirm),
        algorithm1_start() if state is None else state,
    )
    return result


def algorithm1_start() -> npt.NDArray[np.int64]:
    """Algorithm 1's state at the log's start: undecided, no run."""
    return np.array([UNDECIDED, 0, 0], dtype=np.int64)

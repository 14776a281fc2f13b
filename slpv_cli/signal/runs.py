"""Runs of True in a per-sample mask (gaps, undecided spans, a mode's samples), found from the
samples where the mask changes: bool temporaries only (an int8 step padded with integer zeros
is int64 over the log)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

B8 = npt.NDArray[np.bool_]
I64 = npt.NDArray[np.int64]


def true_runs(flags: B8) -> tuple[I64, I64]:
    """(starts, ends) of the maximal runs of True, ends exclusive, in sample order."""
    flags = np.asarray(flags, dtype=bool)
    N = flags.size
    if N == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    change = np.flatnonzero(flags[1:] != flags[:-1]) + 1
    bounds = np.concatenate([[0], change, [N]]).astype(np.int64)
    on = flags[bounds[:-1]]
    return bounds[:-1][on], bounds[1:][on]

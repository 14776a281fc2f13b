"""The future-side reading: θ̂(t) from the anti-causal window [t, t + T) alone.

The forward-filtered Ψ, Y over [t, t + T) carry the filter's memory of the data before t; the
p free responses of the filter (freeresp.py) span exactly that memory, so eliminating them from
each window's least squares (eq. 6 with p nuisance columns) leaves an estimate that depends on
the data from t on only. No filter transient ξ is lost after a gap or at the log's start, and
the estimate has the same discretization and noise properties as the causal one — unlike a
filter run on the time-reversed log, whose noise bias has no such symmetry (measured: a0 off by
+6 on the paper's system at its noise with ZOH).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.kernels import future_ls
from slpv_cli.ident.svf import DiscreteFilter
from slpv_cli.ident.windowed_ls import BLOCK, WindowedLS, eta_stride, sliding_count

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]


def future_windows(
    Y: F64,
    psi: F64,
    missing: B8,
    filt: DiscreteFilter,
    width: int,
    min_excitation: float,
    max_condition: float,
    every: int = 1,
) -> WindowedLS:
    """θ̂, η1, η2 of every window [a, a + W) that holds no missing sample, indexed by its start a
    (with `every` > 1, of every `every`-th start only; the others are not valid)."""
    N = Y.size
    ends_clean = sliding_count(missing, width) == 0  # window ending at k is clean
    usable = np.zeros(N, dtype=bool)
    if width <= N:
        usable[: N - width + 1] = ends_clean[width - 1 :]
    theta, eta = future_ls(
        Y, psi, width, usable, max(width, BLOCK), eta_stride(width), filt.Ad, every
    )
    eta1, eta2 = eta[:, 0], eta[:, 1]
    with np.errstate(invalid="ignore"):
        trusted = (eta1 > min_excitation) & (eta1 > 0) & (eta2 <= max_condition * eta1)
    valid = usable & trusted & np.all(np.isfinite(theta), axis=1)
    if every > 1:
        valid[np.arange(N) % every != 0] = False
    theta[~valid] = np.nan
    return WindowedLS(theta=theta, eta1=eta1, eta2=eta2, valid=valid, complete=usable)

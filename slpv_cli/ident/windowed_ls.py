"""Windowed least squares, eq. (6), over the causal window (t - T, t] (method.md §3).

θ̂(t) = (Σ Y Ψᵀ) Υ⁻¹ with Υ = Σ Ψ Ψᵀ over the window's W samples (the integrals of eq. (6) as
Riemann sums; h cancels in θ̂). Excitation, Assumption 4: η1, η2 = the smallest and largest
eigenvalues of (1/T) Υ.

The sliding sums are updated sample by sample (add the new product, drop the oldest) and
re-anchored — summed afresh — at the start of every block of BLOCK samples, so the rounding
error stays that of one block (≈ 1e-13 relative) whatever the log's length. One compiled pass
(numba, parallel over blocks) forms the sums and solves θ̂ by Cholesky at every sample; η1, η2
come from a Jacobi eigen-decomposition every ``eta_stride(W)`` samples (the window has moved by
at most 0.2 % of its samples in between) and are held in between.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.kernels import windowed_ls

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

BLOCK = 1 << 14


@dataclass(frozen=True)
class WindowedLS:
    """Per-sample results; rows without a valid window hold NaN in theta / eta."""

    theta: F64  # (N, r)
    eta1: F64  # (N,)
    eta2: F64  # (N,)
    valid: B8  # (N,) window complete, free of gaps and trusted (excited enough)
    complete: B8  # (N,) window complete and free of gaps (before the excitation test)


def sliding_count(flags: B8, width: int) -> npt.NDArray[np.int64]:
    """Number of True in flags[k-width+1 … k] for every k (exact integer arithmetic)."""
    N = len(flags)
    c = np.concatenate([[0], np.cumsum(flags, dtype=np.int64)])
    w = max(0, min(width, N))
    out = np.empty(N, dtype=np.int64)
    out[:w] = c[1 : w + 1]  # the first windows are cut by the log's start
    out[w:] = c[w + 1 :] - c[1 : N - w + 1]
    return out


CLEAN_BLOCK = 1 << 18  # samples per step of `sliding_clean`


def sliding_clean(flags: B8, width: int) -> B8:
    """sliding_count(flags, width) == 0 — no True in flags[k-width+1 … k] — for every k, block
    by block: the same exact counts, but only a block's cumulative sums in memory besides the
    result (the whole log's two int64 arrays were 460 MB transient on an 8-hour 1 kHz log)."""
    N = len(flags)
    w = max(0, min(width, N))
    out = np.empty(N, dtype=bool)
    for k0 in range(0, N, CLEAN_BLOCK):  # blocks of the log, not samples
        k1 = min(N, k0 + CLEAN_BLOCK)
        lo = max(0, k0 - w + 1)  # the first sample any window ending in [k0, k1) holds
        c = np.concatenate([[0], np.cumsum(flags[lo:k1], dtype=np.int64)])
        k = np.arange(k0, k1)
        out[k0:k1] = c[k + 1 - lo] == c[np.maximum(k + 1 - w, lo) - lo]
    return out


def eta_stride(width: int) -> int:
    """η is evaluated every this many samples: the window moves by ≤ 0.2 % of its length."""
    return max(1, width // 500)


def solve_windows(
    Y: F64,
    psi: F64,
    width: int,
    usable: B8,
    min_excitation: float = 0.0,
    max_condition: float = 1e8,
    start: int = 0,
    block: int | None = None,
) -> WindowedLS:
    """θ̂, η1, η2 at every sample whose window of `width` samples is `usable` (eq. 6, Asm. 4).

    `usable[k]` says the window ending at k is complete and free of gaps (the caller accounts for
    the filter transient). Windows with η1 ≤ min_excitation or η2/η1 > max_condition are not
    trusted: θ̂ is not solved there (NaN). The sums are re-anchored every `block` (default
    max(W, BLOCK)) samples from row `start` on; the rows before it only feed the first windows
    (causal_blocks.py: a log block by block).
    """
    stride = eta_stride(width)
    block = max(width, BLOCK) if block is None else block
    theta, eta = windowed_ls(Y, psi, width, usable, block=block, stride=stride, start=start)
    eta1, eta2 = eta[:, 0], eta[:, 1]
    with np.errstate(invalid="ignore"):
        trusted = (eta1 > min_excitation) & (eta1 > 0) & (eta2 <= max_condition * eta1)
    valid = usable & trusted & np.all(np.isfinite(theta), axis=1)
    theta[~valid] = np.nan
    return WindowedLS(theta=theta, eta1=eta1, eta2=eta2, valid=valid, complete=usable.copy())

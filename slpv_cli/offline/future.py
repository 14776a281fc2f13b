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

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.kernels import future_ls
from slpv_cli.ident.svf import DiscreteFilter
from slpv_cli.ident.windowed_ls import BLOCK, WindowedLS, eta_stride, sliding_clean
from slpv_cli.modes.algorithm1 import classify
from slpv_cli.modes.kernels import box_candidates

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]
I16 = npt.NDArray[np.int16]


def _union_of_spans(starts: npt.NDArray[np.int64], ends: npt.NDArray[np.int64], N: int) -> B8:
    """The samples inside any [starts[i], ends[i]) (both sorted, as spans of one length around
    sorted edges are): the overlapping ones merged first, then each merged span set at once —
    a mask of N, where a +1/−1 count would hold two int64 arrays of N (460 MB on 8 hours)."""
    out = np.zeros(N, dtype=bool)
    if starts.size == 0:
        return out
    reach = np.maximum.accumulate(ends)
    first = np.concatenate([[True], starts[1:] > reach[:-1]])  # a span not overlapping before
    heads = starts[first]
    tails = reach[np.concatenate([np.flatnonzero(first)[1:] - 1, [ends.size - 1]])]
    for a, b in zip(heads.tolist(), tails.tolist(), strict=True):  # merged spans, ≤ N / 2T
        out[a:b] = True
    return out


def future_windows(
    Y: F64,
    psi: F64,
    missing: B8,
    filt: DiscreteFilter,
    width: int,
    min_excitation: float,
    max_condition: float,
    every: int = 1,
    solve: B8 | None = None,
    after_block: Callable[[], None] | None = None,
) -> WindowedLS:
    """θ̂, η1, η2 of every window [a, a + W) that holds no missing sample, indexed by its start a
    — with `every` > 1 of every `every`-th start only, row a // every; with `solve` (a mask
    over the samples) of the starts it marks only (the others not valid). Solved by chunks of
    starts (`after_block()` after each: a spilled Y, Ψ are read a chunk at a time)."""
    N = Y.size
    # one mask, shifted in place: the window ending at k is clean → the one starting at k is
    usable = sliding_clean(missing, width)
    if width <= N:
        usable[: N - width + 1] = usable[width - 1 :]
        usable[N - width + 1 :] = False
    else:
        usable[:] = False
    complete = usable[::every].copy()
    wanted = usable
    if solve is not None:
        wanted &= solve  # `usable` itself: only its rows (`complete`) are needed beyond here
    theta, eta = _future_ls_chunks(Y, psi, width, wanted, filt, every, after_block)
    eta1, eta2 = eta[:, 0], eta[:, 1]
    with np.errstate(invalid="ignore"):
        trusted = (eta1 > min_excitation) & (eta1 > 0) & (eta2 <= max_condition * eta1)
    valid = wanted[::every] & trusted & np.all(np.isfinite(theta), axis=1)
    theta[~valid] = np.nan
    return WindowedLS(theta=theta, eta1=eta1, eta2=eta2, valid=valid, complete=complete)


FUTURE_CHUNK = 1 << 20  # window starts per call of the kernel (rounded to its blocks)


def _future_ls_chunks(
    Y: F64,
    psi: F64,
    width: int,
    wanted: B8,
    filt: DiscreteFilter,
    every: int,
    after_block: Callable[[], None] | None,
) -> tuple[F64, F64]:
    """`ident.kernels.future_ls` over the whole log, called on chunks of starts that begin on
    its blocks' edges (a multiple of its block and of `every`), each with the W samples after
    it: its blocks see the same data, so θ̂ and η are the whole call's to the last bit."""
    N, r = psi.shape
    block = max(width, BLOCK)
    unit = math.lcm(block, every)
    chunk = unit * max(1, FUTURE_CHUNK // unit)
    rows = -(-N // every)
    theta, eta = np.full((rows, r), np.nan), np.full((rows, 2), np.nan)
    for k0 in range(0, N, chunk):  # chunks of the log, not samples
        k1 = min(N, k0 + chunk)
        e = min(N, k1 + width)
        use = wanted[k0:e].copy()
        use[k1 - k0 :] = False  # the next chunk's starts
        th, et = future_ls(Y[k0:e], psi[k0:e], width, use, block, eta_stride(width), filt.Ad, every)
        r0, r1 = k0 // every, -(-k1 // every)
        theta[r0:r1], eta[r0:r1] = th[: r1 - r0], et[: r1 - r0]
        if after_block is not None:
            after_block()
    return theta, eta


@dataclass(frozen=True)
class FutureReading:
    sigma: I16  # per sample: Algorithm 1 run backwards on the windows [t, t + T)
    typical: list[F64 | None]  # per mode: the median θ̂ of the future windows it alone holds
    solved: int  # windows solved (the others read off the past side, see `future_reading`)


def future_reading(
    Y: F64,
    psi: F64,
    missing: B8,
    past: I16,
    filt: DiscreteFilter,
    width: int,
    transient: int,
    lo_box: F64,
    hi_box: F64,
    confirm: int,
    min_excitation: float,
    max_condition: float,
    every: int,
    shortcut: bool = True,
    after_block: Callable[[], None] | None = None,
) -> FutureReading:
    """The future-side σ of every sample: the windows [t, t + T), one every `every` starts (the
    reading only brackets the switches, which are located on the samples), their box
    candidates classified by Algorithm 1 backwards, each sample taking the reading of the next
    solved start.

    With `shortcut`, a window is solved only where the past side (`past`, −1 in gaps and where
    undecided) is not one steady mode from ξ before it to 2ξ after it: a window [t, t + T)
    and the causal window ending at t + T − 1 hold the same samples and differ only by the
    filter's memory of the ξ before t, so where one mode holds from t − ξ to beyond t + T the
    two read alike, and the window takes the past side's mode at t + T − 1 as its candidate.
    Every start within 2T + 2ξ before and 2ξ after a change of the past side (a switch is
    detected at most T + ξ after it happens; a gap's edges and the log's start are changes
    too) is solved: on the 1-hour log (a switch a minute) 2T + 4ξ of every 60 s, about a
    quarter of the windows, with the same σ as solving them all (tests/test_offline.py)."""
    N = Y.size
    rows = np.arange(0, N, every)
    solve: B8 | None = None
    proxy = np.full(rows.size, -1, dtype=np.int16)
    if shortcut and N > 0:
        change = _label_changes(missing, past)
        edges = np.concatenate([[0], change, [N]])
        lo_span = np.clip(edges - 2 * width - 2 * transient, 0, N)
        needed = _union_of_spans(lo_span, np.clip(edges + 2 * transient, 0, N), N)
        at = np.minimum(rows + width - 1, N - 1)
        proxy = np.where(missing[at], -1, past[at]).astype(np.int16)
        needed[rows[proxy < 0]] = True  # the past side undecided there: solve
        solve = needed
        if after_block is not None:
            after_block()  # the pages of a spilled `missing` and `past` read whole here
    future = future_windows(
        Y, psi, missing, filt, width, min_excitation, max_condition, every, solve, after_block
    )
    cand = box_candidates(future.theta, lo_box, hi_box, future.valid)
    if solve is not None:
        take = future.complete & ~solve[rows]
        cand[take] = proxy[take]
    sigma_rows = classify(cand[::-1].copy(), confirm)[::-1].astype(np.int16)
    held = [(cand == k) & future.valid for k in range(lo_box.shape[0])]  # solved ones only
    typical = [np.median(future.theta[h], axis=0) if np.any(h) else None for h in held]
    solved = int(rows.size if solve is None else np.count_nonzero(solve[rows] & future.complete))
    return FutureReading(next_row_reading(sigma_rows, every, N), typical, solved)


CHANGE_BLOCK = 1 << 20  # samples per step of `_label_changes`


def _label_changes(missing: B8, past: I16) -> npt.NDArray[np.intp]:
    """The k ≥ 1 where f = where(missing, −1, past) changes (f[k] != f[k − 1]), block by
    block: no log-long f."""
    parts, last = [], None
    for k0 in range(0, past.size, CHANGE_BLOCK):  # blocks of the log, not samples
        k = slice(k0, k0 + CHANGE_BLOCK)
        f = np.where(missing[k], -1, past[k]).astype(np.int16)
        if last is not None and f[0] != last:
            parts.append(np.array([k0], dtype=np.intp))
        parts.append(np.flatnonzero(f[1:] != f[:-1]) + 1 + k0)
        last = f[-1]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.intp)


def next_row_reading(rows: I16, every: int, N: int) -> I16:
    """Per sample k < N, the value of row ⌈k / every⌉ (the last row beyond it): a sample takes
    the reading of the next solved start (the future side looks forward). Without the index
    arrays of N (two int64 copies: 460 MB on an 8-hour 1 kHz log)."""
    out = np.empty(N, dtype=rows.dtype)
    if N == 0:
        return out
    out[0] = rows[0]
    # samples (j − 1)·every + 1 … j·every take row j, written through a (rows, every) view
    full = min(rows.size - 1, (N - 1) // every)
    out[1 : 1 + full * every].reshape(full, every)[:] = rows[1 : 1 + full, None]
    out[1 + full * every :] = rows[min(1 + full, rows.size - 1)]
    return out

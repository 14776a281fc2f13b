"""The causal reading block by block: the state-variable filter (eqs. 7–9), the windowed least
squares (eq. 6, Asm. 4) and Algorithm 1 over consecutive blocks of a log, each carrying what it
needs from the blocks before it, so the results equal the whole-log computation exactly (the
same floating-point operations in the same order), whatever the block sizes:

- the filter: its state at the block's last sample, and that sample (the first-order hold's
  step to the next sample needs both);
- the windowed sums: the rows of (Y, Ψ) back to W before the current anchor (the sums are
  re-anchored every `anchor` samples from the log's start, windowed_ls.py), recomputed from
  that anchor, so at most `anchor` + W samples of history;
- the usable windows: the gaps of the last W + ξ samples (a window and the transient before
  it);
- Algorithm 1: its decision, the current candidate and its run.

This is the core a streaming pipeline feeds with the blocks of a reader: memory is set by the
block and that history, not by the log (tests/test_causal_blocks.py)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.kernels import svf_regressor
from slpv_cli.ident.svf import DiscreteFilter
from slpv_cli.ident.windowed_ls import BLOCK, WindowedLS, sliding_count, solve_windows
from slpv_cli.modes.kernels import algorithm1, algorithm1_start
from slpv_cli.types import Tick

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class LSBlock:
    """One block's rows of the causal reading."""

    start: int  # the block's first sample in the log
    Y: F64  # (L,)
    psi: F64  # (L, r)
    usable: B8  # (L,) the window ending here is complete and, with the transient, gap-free
    ls: WindowedLS  # the block's rows


class CausalBlocks:
    """Feed a log's (y, u, missing) block after block (`feed`); each call returns the block's
    rows of Y, Ψ, the usable windows and θ̂, η1, η2 exactly as the whole log would give them."""

    def __init__(
        self,
        filt: DiscreteFilter,
        lambdas: F64,
        n: int,
        m: int,
        width: int,
        transient: int,
        min_excitation: float,
        max_condition: float,
    ) -> None:
        self.filt, self.n, self.m, self.width = filt, n, m, width
        self.lam = np.concatenate([[1.0], np.asarray(lambdas, dtype=np.float64)])
        self.reach = width + transient  # a window and the filter transient before it
        self.anchor = max(width, BLOCK)  # solve_windows' re-anchoring
        self.min_excitation, self.max_condition = min_excitation, max_condition
        p = filt.Ad.shape[0]
        self._state = (np.zeros(p), np.zeros(p))  # the filter at the last sample fed
        self._last: tuple[float, float] | None = None  # that sample's (y, u)
        self.fed = 0  # samples fed so far
        r = n + m + 1
        self._hist_start = 0  # the log's sample of the history's first row
        self._hist_Y = np.empty(0)
        self._hist_psi = np.empty((0, r))
        self._hist_usable = np.empty(0, dtype=bool)
        self._hist_missing = np.empty(0, dtype=bool)  # the last reach - 1 samples

    def feed(self, y: F64, u: F64, missing: B8) -> LSBlock:
        start = self.fed
        L = int(y.size)
        Y, psi = self._filter(np.asarray(y, np.float64), np.asarray(u, np.float64))
        # usable: no gap in the last W + ξ samples (counted across the block's start)
        miss = np.concatenate([self._hist_missing, np.asarray(missing, dtype=bool)])
        count = sliding_count(miss, self.reach)[self._hist_missing.size :]
        usable = (count == 0) & (np.arange(start, start + L) >= self.reach - 1)
        # θ̂: the rows from W before the block's anchor, the sums anchored as for the whole log
        Ys = np.concatenate([self._hist_Y, Y])
        psis = np.concatenate([self._hist_psi, psi])
        uses = np.concatenate([self._hist_usable, usable])
        anchor = (start // self.anchor) * self.anchor
        ls = solve_windows(
            Ys,
            psis,
            self.width,
            uses,
            self.min_excitation,
            self.max_condition,
            start=anchor - self._hist_start,
            block=self.anchor,
        )
        k = start - self._hist_start  # the block's first row in the stacked arrays
        out = WindowedLS(
            theta=ls.theta[k:], eta1=ls.eta1[k:], eta2=ls.eta2[k:], valid=ls.valid[k:],
            complete=ls.complete[k:],
        )  # fmt: skip
        # the history for the next block: from W before its anchor, and the last gaps
        self.fed = start + L
        nxt = max(0, (self.fed // self.anchor) * self.anchor - self.width)
        cut = nxt - self._hist_start
        self._hist_Y, self._hist_psi = Ys[cut:].copy(), psis[cut:].copy()
        self._hist_usable = uses[cut:].copy()
        self._hist_start = nxt
        self._hist_missing = miss[max(0, miss.size - (self.reach - 1)) :].copy()
        return LSBlock(start, Y, psi, usable, out)

    def _filter(self, y: F64, u: F64) -> tuple[F64, F64]:
        """The block's (Y, Ψ), the filter continued from the last sample fed (that sample is
        computed again, as the first row, and dropped)."""
        f = self.filt
        if self._last is None:
            Y, psi = svf_regressor(f.Ad, f.B0, f.B1, self.lam, y, u, self.n, self.m, self._state)
        else:
            y2 = np.concatenate([[self._last[0]], y])
            u2 = np.concatenate([[self._last[1]], u])
            Y, psi = svf_regressor(f.Ad, f.B0, f.B1, self.lam, y2, u2, self.n, self.m, self._state)
            Y, psi = Y[1:], psi[1:]
        if y.size:
            self._last = (float(y[-1]), float(u[-1]))
        return Y, psi


BLOCK_SAMPLES = 1 << 18  # the pipeline's block (≈ 4.4 min at 1 kHz): 16 anchors of the sums


def causal_reading(
    y: F64,
    u: F64,
    missing: B8,
    blocks: CausalBlocks,
    block: int | None = None,
    tick: Tick | None = None,
    empty: Callable[..., np.ndarray] = np.empty,
) -> tuple[F64, F64, B8, WindowedLS]:
    """The whole log's (Y, Ψ, usable, windowed LS) computed block by block by `blocks` (fresh),
    gathered into whole-log arrays for the stages that still need them (`block`: default
    BLOCK_SAMPLES; `tick(done, total)` after each block; `empty(shape, dtype)` allocates the
    whole-log arrays: `spill.Spill.empty` keeps them in a file)."""
    block = BLOCK_SAMPLES if block is None else block
    N = int(y.size)
    total = -(-N // block)
    r = blocks.n + blocks.m + 1
    Y, psi = empty(N, np.float64), empty((N, r), np.float64)
    usable, valid, complete = empty(N, np.bool_), empty(N, np.bool_), empty(N, np.bool_)
    theta, eta1, eta2 = empty((N, r), np.float64), empty(N, np.float64), empty(N, np.float64)
    for k0 in range(0, N, block):  # blocks of the log, not samples
        k1 = min(N, k0 + block)
        b = blocks.feed(y[k0:k1], u[k0:k1], missing[k0:k1])
        Y[k0:k1], psi[k0:k1], usable[k0:k1] = b.Y, b.psi, b.usable
        theta[k0:k1], eta1[k0:k1], eta2[k0:k1] = b.ls.theta, b.ls.eta1, b.ls.eta2
        valid[k0:k1] = b.ls.valid
        if tick is not None:
            tick(k0 // block + 1, total)
    complete[...] = usable
    ls = WindowedLS(theta=theta, eta1=eta1, eta2=eta2, valid=valid, complete=complete)
    return Y, psi, usable, ls


class Algorithm1Blocks:
    """Algorithm 1 over consecutive blocks of candidates (modes.kernels.algorithm1), its
    decision and the current candidate's run carried across."""

    def __init__(self, confirm: int) -> None:
        self.confirm = confirm
        self._state = algorithm1_start()

    def feed(self, cand: npt.NDArray[np.int16]) -> npt.NDArray[np.int16]:
        return algorithm1(cand, self.confirm, self._state)

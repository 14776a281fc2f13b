"""The likelihood stage of the offline estimate: each mode's θ beside a switch, the split of
greatest likelihood of y between them (innovation.py), and the choice between fits of a
segment by the same likelihood.

θ beside a switch comes from eq. (5) fitted on up to W of clean samples on each side (refit.py),
twice: by plain least squares, biased by the output noise (errors in variables, ident/noise.py),
and bias-compensated, unbiased but of larger variance, which can blow up on a poorly excited
span; the Kalman filter's likelihood of y on that span says which model is the better one.
Measured on the paper's system at its noise (bench/offline_accuracy.py), the choice halves the
location error against plain least squares.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.offline.brackets import spans_without
from slpv_cli.offline.innovation import (
    Q_GRID,
    InnovationFit,
    held_input,
    locate_by_innovations,
    mode_model,
    span_loglik,
    y_spread,
)
from slpv_cli.offline.refit import SegmentFit, refit_variants

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

BLOCK = 500  # samples per block of a drifting θ in the likelihood's models (0.5 s at 1 kHz)
SIDE_Q = 0.1  # the process-noise level the sides' fits are judged at, first


@dataclass(frozen=True)
class Evidence:
    """The log's own samples and what the likelihood needs about them."""

    y: F64
    u: F64
    missing: B8
    h: float
    n: int
    m: int
    noise_var: float  # white output noise on y (ident/noise.py)
    noise_gram: tuple[F64, F64] | None  # (Σ_ΨΨ, Σ_ΨY) of the regressors Z is built from
    noise_kappa: float = 1.0  # the white likelihood's overstatement of the evidence (noise.py)

    @property
    def noises(self) -> list[tuple[F64, F64] | None]:
        """The refits' variants (refit.refit_variants): plain, and bias-compensated where the
        noise's Gram is known."""
        return [None] if self.noise_gram is None else [None, self.noise_gram]


def side_theta(Z: Any, g: F64, ev: Evidence, a: int, b: int, max_lag: int, q: float) -> F64 | None:
    """One mode's θ on [a, b) beside a switch: the plain or the bias-compensated least
    squares, whichever model gives y there the greater likelihood at the process-noise level
    q (measured: judging at q = 0.1 or at the best of 0.01, 0.1, 1 picks alike)."""
    spans = spans_without(ev.missing, a, b)
    cands = [f.theta for f in refit_variants(Z, g, spans, max_lag, 0, ev.noises, stderr=False)]
    if len(cands) <= 1 or ev.noise_var <= 0 or b - a < 8:
        return cands[0] if cands else None
    ok = ~ev.missing[a:b]
    uu = held_input(ev.u[a:b])
    yy = np.where(ok, ev.y[a:b], 0.0)
    blk = np.zeros(b - a, dtype=np.int64)
    spread = y_spread(yy, ok)
    best, best_ll = cands[0], -math.inf
    for th in cands:  # two candidates
        model = mode_model(th, ev.n, ev.m, ev.h, blk)
        if model is None:
            continue
        ll = span_loglik(yy, uu, ok, model, q, ev.noise_var, spread)
        if math.isfinite(ll) and ll > best_ll:
            best, best_ll = th, ll
    return best


def split_by_likelihood(
    ev: Evidence,
    lo: int,
    hi: int,
    left: int,
    right: int,
    margin: int,
    theta_old: F64,
    theta_new: F64,
    q_grid: tuple[float, ...],
    q_start: float | None = None,
) -> InnovationFit | None:
    """The split of greatest likelihood of y in [lo, hi] between two constant θ, the span
    reaching `margin` beyond it on either side (inside [left, right)); log sample numbers.
    `q_grid`, `q_start`: as in innovation.locate_by_innovations."""
    return split_by_drift(
        ev, lo, hi, left, right, margin, _held(theta_old), _held(theta_new), q_grid, q_start, 0
    )


def _held(theta: F64) -> Callable[[F64], F64]:
    def at(k: F64) -> F64:
        return np.broadcast_to(theta, (np.size(k), theta.size)).copy()

    return at


def split_by_drift(
    ev: Evidence,
    lo: int,
    hi: int,
    left: int,
    right: int,
    margin: int,
    at_old: Callable[[F64], F64],
    at_new: Callable[[F64], F64],
    q_grid: tuple[float, ...] = Q_GRID,
    q_start: float | None = SIDE_Q,
    block: int = BLOCK,
    median: bool = False,
) -> InnovationFit | None:
    """The split of greatest likelihood of y in [lo, hi] with each mode's θ drifting as
    `at_old` / `at_new` give it at the samples asked (a segment's refit: SegmentFit.at), in
    blocks of `block` samples (0: one block), the span reaching `margin` beyond; the
    process-noise level climbed from SIDE_Q by default (measured: from the level the switch
    was first located at did worse)."""
    s_ = max(left, lo - margin)
    e_ = min(right, hi + margin + 1)
    lo_c, hi_c = max(lo, s_ + 1), min(hi, e_ - 2)
    if hi_c < lo_c:
        return None
    M = e_ - s_
    size = block if block > 0 else M
    blk = np.arange(M, dtype=np.int64) // size
    mids: F64 = s_ + size * (np.arange(int(blk[-1]) + 1, dtype=np.float64) + 0.5)
    old = mode_model(at_old(mids), ev.n, ev.m, ev.h, blk)
    new = mode_model(at_new(mids), ev.n, ev.m, ev.h, blk)
    if old is None or new is None:
        return None
    fit = locate_by_innovations(
        ev.y[s_:e_],
        ev.u[s_:e_],
        ~ev.missing[s_:e_],
        old,
        new,
        ev.noise_var,
        lo_c - s_,
        hi_c - s_,
        ev.h,
        q_grid,
        q_start,
        ev.noise_kappa,
        median,
    )
    if fit is None:
        return None
    return InnovationFit(fit.index + s_, fit.lo + s_, fit.hi + s_, fit.q, fit.loglik)


def sides_beside(
    Z: Any,
    g: F64,
    ev: Evidence,
    a_lo: int,
    a_hi: int,
    left: int,
    right: int,
    width: int,
    max_lag: int,
    q: float,
) -> tuple[F64, F64] | None:
    """The two modes' θ beside a switch somewhere in [a_lo, a_hi] (`side_theta`): the old one
    on up to W before a_lo, the new one on up to W after a_hi, within [left, right); None
    where either has no fit."""
    old = side_theta(Z, g, ev, max(left, a_lo - width), max(left, a_lo), max_lag, q)
    if old is None:
        return None
    new = side_theta(Z, g, ev, min(right, a_hi + 1), min(right, a_hi + 1 + width), max_lag, q)
    return None if new is None else (old, new)


def relocate(
    Z: Any,
    g: F64,
    ev: Evidence,
    tau: int,
    lo: int,
    hi: int,
    left: int,
    right: int,
    width: int,
    transient: int,
) -> tuple[list[InnovationFit], tuple[F64, F64] | None]:
    """The switch near a first estimate τ located by likelihood, twice: the sides' θ from up
    to W beyond τ ± ξ (the first estimate may be off by about ξ) and the split searched within
    1.5ξ of τ inside the bracket [lo, hi]; then the sides' θ from beside the interval found
    and the split searched within ξ/2 of it, on a shorter span (the parameters drift with ρ:
    the nearer the switch, the better a constant θ holds). Returns the rounds' fits and the
    sides' θ of the last one."""
    a_lo, a_hi = tau - transient, tau + transient
    reach = 3 * transient // 2  # the change-point fit was measured off by up to ≈ ξ
    c_lo, c_hi = max(lo, tau - reach), min(hi, tau + reach)
    q = SIDE_Q
    fits: list[InnovationFit] = []
    sides: tuple[F64, F64] | None = None
    for _ in range(2):  # two rounds, not a loop over samples
        both = sides_beside(Z, g, ev, a_lo, a_hi, left, right, width, transient, q)
        if both is None:
            break
        side_old, side_new = both
        # the process noise's level by the split's own likelihood: climbing the grid from the
        # sides' level first (measured: 3–4 levels instead of the grid's 7, the same q), then
        # the level found (a decade either side of it changed the located switches by less
        # than their errors, bench/offline_accuracy.py)
        grid: tuple[float, ...] = Q_GRID
        start: float | None = q
        if fits:
            grid, start = (fits[-1].q,), None
        fit = split_by_likelihood(
            ev, c_lo, c_hi, left, right, transient, side_old, side_new, grid, start
        )
        if fit is None:
            break
        fits.append(fit)
        sides = (side_old, side_new)
        small = max(1, transient // 16)
        a_lo, a_hi = fit.lo - small, fit.hi + small
        c_lo, c_hi = max(lo, fit.lo - transient // 2), min(hi, fit.hi + transient // 2)
        q = fit.q  # the level found
    return fits, sides


def split_loglik_at(
    ev: Evidence, s_: int, e_: int, index: int, theta_old: F64, theta_new: F64
) -> float:
    """The log-likelihood of y on [s_, e_) with the switch at `index` between two constant θ,
    the process noise's level climbed from SIDE_Q: the measure by which splits found from
    different first estimates are compared on one span."""
    fit = split_by_drift(
        ev, index, index, s_, e_, e_ - s_, _held(theta_old), _held(theta_new), Q_GRID, SIDE_Q, 0
    )
    return -math.inf if fit is None else fit.loglik


def _probes(spans: list[tuple[int, int]], length: int, count: int) -> list[tuple[int, int]]:
    """Up to `count` sub-spans of `length` samples spread over the spans (start, middle, end of
    the longest ones): enough samples to tell two fits apart, a bounded cost per segment."""
    out: list[tuple[int, int]] = []
    for a, b in sorted(spans, key=lambda ab: ab[0] - ab[1])[:count]:  # the longest spans
        if b - a <= length * 3:
            out.append((a, b))
            continue
        for c in (a, (a + b - length) // 2, b - length):
            out.append((c, c + length))
    return out[: max(count, 3)]


def likeliest(
    fits: list[SegmentFit], spans: list[tuple[int, int]], ev: Evidence, probe: int
) -> int:
    """Of a segment's fits, the one whose model (θ drifting as fitted) gives y on the spans the
    greatest likelihood (q = 0.1), judged on at most three probes of `probe` samples: its
    index."""
    if ev.noise_var <= 0 or len(fits) == 1:
        return 0
    # each probe's samples, block layout and spread once (the same for every candidate)
    probes = []
    for a_, b_ in _probes(spans, probe, 3):  # the segment's gap-free pieces
        M = b_ - a_
        if M < 8:
            continue
        blk = np.arange(M, dtype=np.int64) // BLOCK
        mids = np.asarray(a_ + np.arange(int(blk[-1]) + 1) * BLOCK + BLOCK / 2.0, np.float64)
        ok = ~ev.missing[a_:b_]
        yy = np.where(ok, ev.y[a_:b_], 0.0)
        probes.append((blk, mids, yy, held_input(ev.u[a_:b_]), ok, y_spread(yy, ok)))
    best, best_ll = 0, -math.inf
    for i, fit in enumerate(fits):  # a few candidates
        total = 0.0
        for blk, mids, yy, uu, ok, spread in probes:  # at most three
            model = mode_model(fit.at(mids), ev.n, ev.m, ev.h, blk)
            if model is None:
                total = -math.inf
                break
            total += span_loglik(yy, uu, ok, model, 0.1, ev.noise_var, spread)
        if math.isfinite(total) and total > best_ll:
            best, best_ll = i, total
    return best

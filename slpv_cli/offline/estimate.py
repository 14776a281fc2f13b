"""The offline estimate of σ and θ over the whole log (past and future).

1. The future-side reading: anti-causal windows [t, t + T) (future.py), classified by the same
   inflated boxes and Algorithm 1 run backwards; the past-side reading is the causal σ̂.
2. Per gap-free piece, anchors where both agree, a bracket per switch between them
   (brackets.py; the mode across a short gap as context), and the switch located inside it
   (`_locate`: a change-point fit, then from each of its deepest minima the likelihood of y
   with each mode's model and the state carried across the split;
   locate.py, likelihood.py, innovation.py), with an interval; then once more, each mode's θ
   refitted on up to 2T of its segment beside the switch and held in its box Ωσ
   (`_relocate_by_segments`, in_box.py).
3. σ_offline: the piece's modes between the located switches; null inside gaps and where
   neither side decided, unless the span's own θ lies nearest the box of the mode the piece
   (or, in a piece no reading decided, the mode across a short gap) gives it
   (`_decide_between`). A change of mode across a gap is searched within T + ξ on either side
   of it (BIC), else by the likelihood of y with both modes known (`_gap_by_likelihood`), else
   placed inside the gap; the log's last T + ξ likewise (BIC).
4. θ refitted per segment on all its samples (refit.py), with standard errors; of the plain
   and bias-compensated fits with θ drifting, the one the likelihood of y prefers.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.analysis import SwitchErrors, SwitchMatch
from slpv_cli.ident.noise import noise_kappa, noise_variance, regressor_noise
from slpv_cli.ident.svf import DiscreteFilter, discretize, filtered_regressor
from slpv_cli.ident.windowed_ls import eta_stride
from slpv_cli.offline.brackets import PiecePlan, pieces, plan_piece, spans_without
from slpv_cli.offline.freeresp import free_response_basis
from slpv_cli.offline.future import future_reading
from slpv_cli.offline.in_box import (
    OUTSIDE_WIDTH,
    Box,
    box_projection,
    into_box,
    widths_outside,
)
from slpv_cli.offline.innovation import Q_GRID, InnovationFit
from slpv_cli.offline.likelihood import (
    SIDE_Q,
    Evidence,
    likeliest,
    relocate,
    side_theta,
    sides_beside,
    split_by_drift,
    split_by_likelihood,
    split_loglik_at,
)
from slpv_cli.offline.locate import CHI2_1_95, Located, free_split_costs
from slpv_cli.offline.output_error import refine_switch
from slpv_cli.offline.refit import SegmentFit, refit_chosen
from slpv_cli.offline.stacked import Stacked
from slpv_cli.offline.threads import background, ordered_map
from slpv_cli.signal.runs import true_runs
from slpv_cli.types import Tick

F64 = npt.NDArray[np.float64]
I16 = npt.NDArray[np.int16]
B8 = npt.NDArray[np.bool_]


WIDE_CHECK = True  # each switch searched for again over its two segments (`_wide_check`)
SIDES_IN_BOXES = True  # the relocation rounds' side models held in their modes' Ωσ (in_box.py)
CANDIDATES = 3  # the change-point fit's minima each switch is located from (`_locate`)
WIDEN_NARROW = True  # a bracket with no room for a fit searched between its neighbours
SHORT_DRIFT = True  # segments of T to 2T: constant or drifting θ, the likelier (`_segments`)
SEGMENT_ROUNDS = 2  # switches relocated with θ refitted beside them, segments refitted, at most
GAP_LIKELIHOOD = True  # a change of mode across a gap: the likelihood of y where BIC saw none
GAP_COMPARE = True  # where BIC saw a side, its split against the likelihood's (`_likelier_than`)
GAP_OUTSIDE = True  # the likelihood's split outside the gap competes though its interval touches it
DECIDE_BETWEEN = True  # samples neither reading decided: the plan's mode where the data agree
GAP_SPLIT_AWAY = True  # the likelihood's split > ξ/4 from the gap leaves it, interval or not
GAP_OWN_SIDES = True  # that comparison with each split's own sides, not the far sides' θ
FAR_SIDE_MIN = 4  # the far sides beside a gap: at least W / this long (it was W / 2)
GAP_FROM_GAP = True  # a split far from the gap against one relocated from the gap (own sides)
GAP_NEAR_START = True  # in the log's first piece the far old side may start ξ in, not T + ξ


@dataclass(frozen=True)
class Switch:
    index: int  # first sample of the new mode (for a switch in a gap: the gap's first sample)
    lo: int  # uncertainty interval, samples, inclusive
    hi: int
    old: int
    new: int
    method: str  # "fit" | "bracket" | "gap"


@dataclass(frozen=True)
class OfflineSegment:
    mode: int
    start: int  # samples [start, end)
    end: int
    theta: F64 | None
    stderr: F64 | None
    samples: int
    slope: F64 | None = None  # dθ per sample, when the segment was long enough to fit a drift
    cov: F64 | None = None  # (r, r) the covariance of the least-squares θ
    theta_ls: F64 | None = None  # the least-squares θ and its standard errors, when `theta` is
    stderr_ls: F64 | None = None  # the posterior within the mode's box (box_prior.py)
    box_distance: float | None = None  # ‖θ_ls − Ωσ‖ in Σ⁻¹ (0: inside); None: not computed


@dataclass
class Offline:
    sigma: I16  # per sample, -1: null
    sigma_future: I16  # the future-side reading (Algorithm 1 backwards on [t, t + T))
    switches: list[Switch]
    segments: list[OfflineSegment]
    undecided: B8  # outside gaps, neither side decided nor the span's own θ (`_decide_between`)


class _LocalFilter:
    """The exact (FOH) filtered regressors, made for a region when asked (`around`)."""

    def __init__(
        self,
        y: F64,
        u: F64,
        lambdas: F64,
        n: int,
        m: int,
        filt: DiscreteFilter,
        whole: tuple[F64, F64] | None,
    ) -> None:
        self.y, self.u, self.lambdas, self.n, self.m, self.filt = y, u, lambdas, n, m, filt
        self.whole = whole  # the log's own, when its discretization already is the exact one
        self.shape = (int(y.size), n + m + 2)

    def around(self, a: int, b: int) -> Stacked | _Shifted:
        if self.whole is not None:
            return Stacked(*self.whole)
        a0, b0 = max(0, a - 1), min(self.y.size, b + 1)
        Yl, psil = filtered_regressor(
            self.y[a0:b0], self.u[a0:b0], self.lambdas, self.n, self.m, self.filt
        )
        return _Shifted(Stacked(psil, Yl), a0, self.shape)


class _Shifted:
    """A Stacked view of [a0, a0 + len) indexed in the log's sample numbers."""

    def __init__(self, z: Stacked, a0: int, shape: tuple[int, int]) -> None:
        self.z, self.a0, self.shape = z, a0, shape

    def columns(self, a: int, b: int) -> tuple[F64, F64]:
        """Ψ and Y of the log's rows [a, b), as views."""
        lo, hi = self._local(a, b)
        return self.z.columns(lo, hi)

    def _local(self, start: int, stop: int) -> tuple[int, int]:
        if start < self.a0 or stop > self.a0 + self.z.shape[0]:
            raise IndexError(f"rows {start}:{stop} outside the filtered region")
        return start - self.a0, stop - self.a0

    def __getitem__(self, key: Any) -> F64:
        if isinstance(key, tuple):
            rows, cols = key
            return np.asarray(self[rows][..., cols], dtype=np.float64)
        if isinstance(key, (int, np.integer)):
            return self.z[int(key) - self.a0]
        start = 0 if key.start is None else key.start
        stop = self.shape[0] if key.stop is None else key.stop
        lo, hi = self._local(start, stop)
        return self.z[lo:hi]


LABEL_BLOCK = 1 << 20  # samples per block of the log-long labels made here


def _by_blocks(
    empty: Callable[[int, Any], np.ndarray],
    n: int,
    dtype: Any,
    part: Callable[[slice], Any],
    after_block: Callable[[], None] | None,
) -> np.ndarray:
    """The array of n (from `empty`) whose block k is part(k), made block by block, so that
    no log-long temporary (np.where, its astype, the masks: ≈ 170 MB on an 8-hour log) is
    ever on the heap."""
    out = empty(n, dtype)
    for k0 in range(0, n, LABEL_BLOCK):  # blocks of the log, not samples
        k = slice(k0, k0 + LABEL_BLOCK)
        out[k] = part(k)
        if after_block is not None:
            after_block()
    return out


def offline_estimate(
    y: F64,
    u: F64,
    missing: B8,
    Y: F64,
    psi: F64,
    sigma_past: I16,
    lambdas: F64,
    h: float,
    n: int,
    m: int,
    filt: DiscreteFilter,
    width: int,
    transient: int,
    lo_box: F64,
    hi_box: F64,
    confirm: int,
    min_excitation: float,
    max_condition: float,
    tick: Tick | None = None,
    after_block: Callable[[], None] | None = None,
    keep: Callable[[np.ndarray], np.ndarray] | None = None,
    empty: Callable[[int, Any], np.ndarray] | None = None,
    boxes: tuple[F64, F64] | None = None,
) -> Offline:
    """σ_offline, the located switches and per-segment θ (see the module docstring).
    `keep(a)` / `empty(n, dtype)`: where the log-long labels go, copied / made there (e.g.
    `Spill.copy` / `Spill.empty`; default: the heap).
    `tick(done, total)`: progress, when the readings are done (0), after each switch located and
    each segment refitted (total: the brackets and the segments the readings show; the
    relocation rounds tick nothing). `after_block()`: after each chunk of the future reading
    and each refit and split of the relocation rounds (e.g. to release a spilled log's pages;
    it may be called from the pool's threads). `boxes`: the modes' Ωσ, (lo, hi) stacked
    (q, r), where the relocation rounds hold the sides' θ (in_box.py)."""
    N = y.size
    r = n + m + 1
    p = len(lambdas)
    # the future reading only brackets the switches (they are located on the samples)
    every = eta_stride(width)
    # the output noise's level (medians over the whole log), beside the future reading
    noise = background(lambda: (noise_variance(y, missing), noise_kappa(y, missing)))
    future = future_reading(
        Y,
        psi,
        missing,
        sigma_past,
        filt,
        width,
        transient,
        lo_box,
        hi_box,
        confirm,
        min_excitation,
        max_condition,
        every,
        after_block=after_block,
    )
    keep = keep if keep is not None else np.asarray
    empty = empty if empty is not None else np.empty
    sigma_b, typical = keep(future.sigma), future.typical
    del future  # its σ is in sigma_b
    f = _by_blocks(
        empty, N, np.int16, lambda k: np.where(missing[k], -1, sigma_past[k]), after_block
    )
    b = _by_blocks(empty, N, np.int16, lambda k: np.where(missing[k], -1, sigma_b[k]), after_block)
    reach = width + transient
    # locating uses the exact first-order hold, whatever the classification used: its
    # regression is exact on noise-free data (ZOH's half-sample lag moves a located switch by
    # 0.1–0.3 s on the paper's system); it is filtered around each switch only (the free
    # responses absorb the state the local filter starts from)
    exact = filt if filt.method == "foh" else discretize(lambdas, h, "foh")
    local = _LocalFilter(y, u, lambdas, n, m, exact, None if exact is not filt else (psi, Y))
    g = free_response_basis(exact, max(width, 10 * transient))
    var_y, kappa = noise()  # white output noise, for the location's resolution, and κ
    rn_exact = regressor_noise(exact, lambdas, n, m, var_y, 0.0)
    # κ > 1 where the grid's noise is not white (resampling)
    ev = Evidence(y, u, missing, h, n, m, var_y, (rn_exact.psi_psi, rn_exact.psi_y), kappa)
    rn_conf = regressor_noise(filt, lambdas, n, m, var_y, 0.0)
    ev_conf = Evidence(y, u, missing, h, n, m, var_y, (rn_conf.psi_psi, rn_conf.psi_y), kappa)
    # the refits and the model comparisons use the configured discretization, the windows' own
    Zc = Stacked(psi, Y)
    gc = g if exact is filt else free_response_basis(filt, max(width, 10 * transient))
    Z = local
    min_len = max(4 * (r + p), width // 5)
    sigma = _by_blocks(empty, N, np.int16, lambda k: -1, after_block)
    switches: list[Switch] = []
    # across a gap shorter than T the mode on its other side is the context of a piece's start
    # (the piece before, planned first) and then of its end (the piece after, planned once)
    plans: list[PiecePlan] = []
    spans = pieces(missing)

    def lead(k: int, last: bool) -> int | None:  # plans[k]'s mode next to piece spans[k ± 1]
        if not 0 <= k < len(plans) or not plans[k].modes:
            return None
        gap = spans[k + 1][0] - spans[k][1] if last else spans[k][0] - spans[k - 1][1]
        return (plans[k].modes[-1] if last else plans[k].modes[0]) if gap < width else None

    for k, (s, e) in enumerate(spans):  # loop over gap-free pieces, not samples
        plans.append(plan_piece(f, b, s, e, reach, width, lead(k - 1, True)))
    for k in range(len(plans) - 1):
        if (lead_out := lead(k + 1, False)) is not None:
            s, e = spans[k]
            plans[k] = plan_piece(f, b, s, e, reach, width, lead(k - 1, True), lead_out)
    units = sum(len(pl_.brackets) + len(pl_.modes) for pl_ in plans if pl_.modes)
    count = 0
    if tick is not None and units:
        tick(0, units)  # the readings are done (a spilled Y, Ψ read whole are released)

    def step() -> None:  # one unit of progress (clamped: the final segments may differ)
        nonlocal count
        count += 1
        if tick is not None and units:
            tick(min(count, units), units)

    # each switch is located between the one before it (its located index: `left`) and the
    # next bracket; `left` only clamps spans that reach at most `free` samples before the
    # bracket (see `_locate`), so where the switch before surely lies further back (its
    # bracket's end + ξ, `_upper`) the switch is located without waiting for it, on the pool
    free = width + 2 * transient + min_len + 2

    def right_of(plan: PiecePlan, j: int) -> int:
        nxt = plan.brackets[j + 1].lo if j + 1 < len(plan.brackets) else plan.end
        return max(nxt, plan.brackets[j].hi + 1)

    def span_of(plan: PiecePlan, j: int, left: int | None = None) -> tuple[int, int]:
        """The bracket searched: its own, or where no candidate of it lies min_len from the
        switch before (`left`) and the next bracket (a reading's stale decision put its ends
        at the other's change: measured, n = 4 at 5 ms, noise-free, a bracket 0 s wide, 11 s
        before its switch), all of the span between its neighbours. Without `left`: the
        widest it can be (the bound of the early locations)."""
        br = plan.brackets[j]
        right = right_of(plan, j)
        if left is None:
            fits = br.hi - br.lo >= min_len
        else:
            fits = min(br.hi, right - min_len) >= max(br.lo, left + min_len)
        if fits or not WIDEN_NARROW:
            return br.lo, br.hi
        return plan.brackets[j - 1].hi if j > 0 else plan.start, right

    def locate_at(job: tuple[PiecePlan, int, int]) -> Located:
        plan, j, left = job
        lo_, hi_ = span_of(plan, j, left)
        return _locate(
            Z, g, ev, lo_, hi_, left, right_of(plan, j), width, min_len, transient, exact.Ad
        )

    ahead: dict[tuple[int, int], tuple[PiecePlan, int, int]] = {}  # a left end that will do
    for pk, plan in enumerate(plans):
        if not plan.modes:
            continue
        bound = plan.start  # ≥ the located index of the switch before (the piece's start)
        for j, br in enumerate(plan.brackets):  # loop over switches, not samples
            if j == 0 or bound <= br.lo - free:
                ahead[pk, j] = (plan, j, bound)
            bound = _upper(span_of(plan, j)[1], transient, bound)
    early = ordered_map(locate_at, ahead.values())  # in the order of the loop below
    done: list[tuple[PiecePlan, list[int]]] = []  # each piece with its cuts
    for pk, plan in enumerate(plans):
        if not plan.modes:
            continue
        cuts = [plan.start]
        for j, br in enumerate(plan.brackets):  # loop over switches, not samples
            left = cuts[-1]
            loc = next(early) if (pk, j) in ahead else locate_at((plan, j, left))
            idx = min(max(loc.index, left + 1), plan.end - 1)
            switches.append(Switch(idx, loc.lo, loc.hi, br.old, br.new, loc.method))
            cuts.append(idx)
            step()
        cuts.append(plan.end)
        for k, mode in enumerate(plan.modes):
            sigma[cuts[k] : cuts[k + 1]] = mode
        done.append((plan, cuts))
    # a change of mode between two pieces: in the gap, or just after it (the future side holds
    # the new mode back to the piece's start), or just before it (the past side holds the old)
    for (pa, ca), (pb, cb) in itertools.pairwise(done):
        old_m, new_m = pa.modes[-1], pb.modes[0]
        if old_m == new_m:
            continue
        # only within T + ξ of the gap can a side still hold a stale decision
        tail = (max(ca[-2], pa.end - reach), pa.end)
        head = (pb.start, min(cb[1], pb.start + reach))
        short = max(8 * (r + p), width // 20)
        where = _across_gap(Zc, gc, tail, head, short, filt.Ad)
        seen = None
        if GAP_LIKELIHOOD and (where is None or GAP_COMPARE):  # the likelihood, modes known
            seen = _gap_by_likelihood(
                Z, g, ev, tail, head, (pa.end, pb.start), (ca[-2], cb[1]), width, transient
            )
        by_fit: Located | None = None  # the change-point side's split
        if where is not None:
            a_, b_ = where
            by_fit = _locate(
                Z, g, ev, a_ + short, b_ - short, a_, b_, width, short, transient, Ad=exact.Ad
            )
            if (
                seen is not None
                and GAP_COMPARE
                and not _likelier_than(ev, seen, by_fit, width, transient)
            ):
                seen = None  # the change-point side's split: kept
        if seen is not None:  # (with a side found, only when it was likelier)
            clear, idx, lo, hi = seen.clear, seen.index, seen.lo, seen.hi
            # a split more than ξ/4 from the gap leaves it though its interval reaches into it
            away = idx < pa.end - transient // 4 or idx > pb.start + transient // 4
            if clear or where is not None or (GAP_SPLIT_AWAY and away):
                switches.append(Switch(idx, lo, hi, old_m, new_m, "fit"))
                if idx >= pb.start:
                    sigma[pb.start : idx] = old_m
                else:
                    sigma[idx : pa.end] = new_m
                continue
            where = None  # its interval holds the gap
        if where is None or by_fit is None:  # in the gap, or too close to it for the fit to see
            lo, hi = max(ca[-2], pa.end - short), min(cb[1], pb.start + short)
            if seen is not None:  # the interval holding the gap
                lo, hi = min(lo, seen.lo), max(hi, seen.hi)
            switches.append(Switch(pa.end, lo, hi, old_m, new_m, "gap"))
            continue
        a_, b_ = where
        switches.append(Switch(by_fit.index, by_fit.lo, by_fit.hi, old_m, new_m, by_fit.method))
        if a_ >= pb.start:  # in the head of the later piece
            sigma[pb.start : by_fit.index] = old_m
        else:  # in the tail of the earlier piece
            sigma[by_fit.index : pa.end] = new_m
    # the log's first and last T + ξ: one side's reading alone, held from further in — a switch
    # there is found by the change-point fit, the mode beyond it by which mode's typical θ fits
    # that short span best
    if done:
        short = max(8 * (r + p), width // 20)
        first, cuts0 = done[0]
        last, cuts1 = done[-1]
        edges = [
            ("head", (first.start, min(cuts0[1], first.start + reach)), first.modes[0]),
            ("tail", (max(cuts1[-2], last.end - reach), last.end), last.modes[-1]),
        ]
        for side, (a_, b_), known in edges:  # two edges
            if _across_gap(Zc, gc, (a_, a_), (a_, b_), short, filt.Ad) is None:
                continue
            loc = _locate(
                Z, g, ev, a_ + short, b_ - short, a_, b_, width, short, transient, Ad=exact.Ad
            )
            part = (a_, loc.index) if side == "head" else (loc.index, b_)
            other = _best_mode(Zc, gc, missing, part, typical, known)
            if other is None:
                continue  # no other mode fits the edge clearly better: keep the reading
            sigma[part[0] : part[1]] = other
            old_m, new_m = (other, known) if side == "head" else (known, other)
            switches.append(Switch(loc.index, loc.lo, loc.hi, old_m, new_m, loc.method))
    switches.sort(key=lambda sw: sw.index)
    undecided = _by_blocks(
        empty, N, np.bool_, lambda k: (f[k] < 0) & (b[k] < 0) & ~missing[k], after_block
    )
    fills: list[tuple[int, int, int]] = []  # spans no reading decided, their mode by the data
    if DECIDE_BETWEEN:
        fills = _decide_between(
            undecided, sigma, missing, Zc, gc, (lo_box, hi_box), transient, width
        )
    for k0 in range(0, N, LABEL_BLOCK):  # blocks of the log, not samples
        blk = slice(k0, k0 + LABEL_BLOCK)
        sigma[blk][undecided[blk] | missing[blk]] = -1
    if WIDE_CHECK:  # the switches found far from where their brackets put them
        moves = _wide_check(switches, sigma, missing, Z, g, ev, width, transient, min_len, exact.Ad)
        _move(switches, sigma, undecided, missing, moves)
    todo = set(range(len(switches)))
    models: dict[tuple[int, ...], SegmentFit | None] = {}  # the sides' refits, kept over rounds
    held: set[int] | None = None  # the modes whose sides are held in their boxes: judged once
    for _ in range(SEGMENT_ROUNDS):  # a few rounds, each over the switches
        bounds = _segment_bounds(sigma, missing)
        moved, held = _relocate_by_segments(
            switches,
            todo,
            bounds,
            ev,
            ev_conf,
            Zc,
            gc,
            width,
            transient,
            models,
            after_block,
            boxes,
            held,
        )
        if not moved:
            break
        # next round: the moved switches and their neighbours (whose sides may have changed)
        todo = {j for i in moved for j in (i - 1, i, i + 1)}
        _move(switches, sigma, undecided, missing, moved)
    # the undecided spans' modes, after the relocation rounds (measured: filled before them, a
    # 3.5 s dwell between two gaps 7.6 s apart had its switches moved 0.23 and 0.79 s off);
    # a span a switch has moved into stays null
    at = np.array([sw.index for sw in switches], dtype=np.int64)
    for a, b_, mode in fills:  # a few spans
        if not np.any((at > a) & (at < b_)):
            sigma[a:b_] = mode
            undecided[a:b_] = False
    segments = _segments(sigma, missing, switches, Zc, gc, transient, 2 * width, ev_conf, step)
    if tick is not None and units:
        tick(units, units)
    return Offline(
        sigma=sigma,
        sigma_future=sigma_b,  # int16 already (next_row_reading keeps the rows' dtype)
        switches=switches,
        segments=segments,
        undecided=undecided,
    )


def _relocate_by_segments(
    switches: list[Switch],
    todo: set[int],
    segments: list[tuple[int, int, int]],
    ev: Evidence,
    ev_fit: Evidence,
    Z: Any,
    g: F64,
    width: int,
    transient: int,
    models: dict[tuple[int, ...], SegmentFit | None],
    after_block: Callable[[], None] | None = None,
    boxes: tuple[F64, F64] | None = None,
    held: set[int] | None = None,
) -> tuple[dict[int, Switch], set[int]]:
    """Each located switch once more by the likelihood of y, searched within ξ of it, the
    two modes' θ now refitted on up to 2W of each segment beside it (to the next switch, θ
    drifting linearly where 2W are there; the likeliest of the plain and bias-compensated
    fits), instead of constant on up to W beyond the first interval; the switches of `todo`
    only (positions), skipping those whose two refits are in `models` already (the same
    samples as in an earlier round: the same answer). Each side's θ at the switch is held in
    its mode's box (in_box.py) for the modes of `held`, where `boxes` are given; without
    `held` (the first round, over every switch) the modes whose sides of this round mostly lie
    in their boxes (`_held_modes`). Returns the switches that moved, by position, and the
    modes held. `ev` locates (the exact discretization), `ev_fit` refits (the configured one,
    as `_segments`).

    Measured (bench/offline_accuracy.py, the paper's system, plain and jittered, seeds 0–9:
    20 logs): the mean location errors summed over the logs 2.27 → 1.74 s, logs over one of
    the issue's targets 8 → 2. The whole segment's refit as the model did about as well there
    (1.73 s, 1 log over) but worse on long segments, where a drift of low order no longer
    follows θ (the 1-hour log, 60 s segments: max error 0.35 → 0.79 s); judging the variants
    on the whole 2W rather than the 2ξ next to the switch, 1.80 s. SEGMENT_ROUNDS: 1 round
    gave 2.06 s (6 logs over), 3 rounds 1.90 s (4 over) — the count of 2 was picked on these
    same logs. The search within ξ (it was ξ/2): on the held-out seeds 10–19 the first
    location can be 2 s off and a round moved it ≤ ξ/2 (sum of the mean errors over those 20
    logs 3.11 → 2.55 s, logs over a target 11 → 8; seeds 0–9 1.71 → 1.63 s; ±1.5ξ, ±2ξ, ±3ξ
    gave 2.43, 2.54, 2.64 s there); ≈ 4 % more time on the hour."""
    excluded = _excluded(ev.missing, switches)
    grams = ev_fit.noises
    reach = 2 * width

    def near_key(a: int, b: int, at_end: bool, nbrs: list[Switch]) -> tuple[int, ...]:
        """The key of θ on [a, b) beside a switch (at b if `at_end`, else at a): only the
        intervals of `nbrs` (the switch and its neighbours) can reach into [a, b)."""
        cuts = [
            x
            for sw in nbrs
            if sw.method != "gap" and sw.lo < b and sw.hi >= a
            for x in (sw.lo, sw.hi)
        ]
        return (a, b, int(at_end), *cuts)

    def near(key: tuple[int, ...]) -> SegmentFit | None:
        """θ on [a, b) of the key, the variants judged on the 2ξ next to the switch (where
        the model is used)."""
        a, b, at_end = key[0], key[1], bool(key[2])
        spans = spans_without(excluded, a, b)
        orders = [1] if b - a >= reach else [0]
        probe = spans_without(
            excluded,
            *((max(a, b - 2 * transient), b) if at_end else (a, min(b, a + 2 * transient))),
        )

        def choose(fits: list[SegmentFit]) -> int:
            return likeliest(fits, probe, ev_fit, 2 * transient)

        fit = refit_chosen(Z, g, spans, transient, orders, grams, choose, stderr=False)
        if after_block is not None:
            after_block()  # the samples this refit read (a spilled log's pages)
        return fit

    starts = {a: b for _m, a, b in segments}  # (mode, start, end) → start: end
    ends = {b: a for _m, a, b in segments}
    # the switches to relocate, their two sides' keys and whether each was known (in `models`
    # from an earlier round, or asked by an earlier switch of this round), in order
    plan: list[tuple[int, int, int, tuple[int, ...], tuple[int, ...], bool, bool]] = []
    asked: dict[tuple[int, ...], None] = {}  # the keys to fit this round, in order
    for i, sw in enumerate(switches):  # loop over switches, not samples
        if i not in todo or sw.method != "fit" or sw.index not in starts or sw.index not in ends:
            continue
        first, last = ends[sw.index], starts[sw.index]  # the two segments' outer ends
        nbrs = switches[max(0, i - 1) : i + 2]
        k_old = near_key(max(first, sw.index - reach), sw.index, True, nbrs)
        k_new = near_key(sw.index, min(last, sw.index + reach), False, nbrs)
        known_old = k_old in models or k_old in asked
        asked.setdefault(k_old)
        known_new = k_new in models or k_new in asked
        asked.setdefault(k_new)
        plan.append((i, first, last, k_old, k_new, known_old, known_new))
    fresh = [k for k in asked if k not in models]
    for k, fit_k in zip(fresh, ordered_map(near, fresh), strict=True):  # independent refits
        models[k] = fit_k
    kept = held  # which modes' sides lie in their boxes: judged on the first round's sides
    if kept is None:
        kept = _held_modes(boxes, [(switches[it[0]], models[it[3]], models[it[4]]) for it in plan])

    def split(
        item: tuple[int, int, int, tuple[int, ...], tuple[int, ...], bool, bool],
    ) -> Switch | None:
        i, first, last, k_old, k_new, known_old, known_new = item
        sw = switches[i]
        fit_old, fit_new = models[k_old], models[k_new]
        if fit_old is None or fit_new is None or (known_old and known_new):
            return None
        span = (
            max(first + 1, sw.index - transient),
            min(last - 2, sw.index + transient),
            first,
            last,
            transient,
        )
        at_old = into_box(fit_old, sw.index, _box(boxes, sw.old, kept))
        at_new = into_box(fit_new, sw.index, _box(boxes, sw.new, kept))
        fit = split_by_drift(ev, *span, at_old, at_new, median=True)
        if after_block is not None:
            after_block()
        if fit is None or fit.index == sw.index:
            return None
        return Switch(fit.index, min(sw.lo, fit.lo), max(sw.hi, fit.hi), sw.old, sw.new, sw.method)

    out: dict[int, Switch] = {}
    for item, moved in zip(plan, ordered_map(split, plan), strict=True):  # independent splits
        if moved is not None:
            out[item[0]] = moved
    return out, kept


def _held_modes(
    boxes: tuple[F64, F64] | None, sides: list[tuple[Switch, SegmentFit | None, SegmentFit | None]]
) -> set[int]:
    """The modes whose sides may be held in their boxes: those whose sides' average θ (at
    their fits' centres) lie, by their median, within the box widened by OUTSIDE_WIDTH of its
    widths; a mode whose sides mostly lie beyond is not in its box (the user's box is wrong for
    it), and holding them there moved switches by up to a second (README). Judged at the
    switches instead, where the drift is extrapolated to, the slopes' errors put right boxes'
    b0 0.27 and 0.50 widths out (the paper's system, seeds 20 and 2). A mode without sides
    here is held (its box is all there is to go by)."""
    if boxes is None:
        return set()
    held = set(range(boxes[0].shape[0]))
    at: dict[int, list[F64]] = {}
    for sw, fit_old, fit_new in sides:  # loop over switches, not samples
        for mode, fit in ((sw.old, fit_old), (sw.new, fit_new)):
            if fit is not None and mode >= 0:
                at.setdefault(mode, []).append(fit.theta)
    for mode, values in at.items():  # a few modes
        mid = np.median(np.stack(values), axis=0)
        if np.max(widths_outside(mid, boxes[0][mode], boxes[1][mode])) > OUTSIDE_WIDTH:
            held.discard(mode)
    return held


def _box(boxes: tuple[F64, F64] | None, mode: int, held: set[int]) -> Box | None:
    """Mode `mode`'s Ωσ, (lo, hi), of the boxes stacked (q, r); None without them or where
    the mode is not held."""
    if boxes is None or mode not in held or not SIDES_IN_BOXES:
        return None
    return boxes[0][mode], boxes[1][mode]


def _move(
    switches: list[Switch], sigma: I16, undecided: B8, missing: B8, moved: dict[int, Switch]
) -> None:
    """Each switch of `moved` (by position) put in its new place: σ between the old and the new
    index relabelled with the mode that now holds there, null again where neither reading
    decided or the log has a gap (only those samples changed: no log-long mask)."""
    for i, sw in moved.items():  # the moved switches
        was = switches[i]
        a, b = sorted((was.index, sw.index))
        sigma[a:b] = sw.old if sw.index > was.index else sw.new
        sigma[a:b][undecided[a:b] | missing[a:b]] = -1
        switches[i] = sw


def _wide_check(
    switches: list[Switch],
    sigma: I16,
    missing: B8,
    Z: Any,
    g: F64,
    ev: Evidence,
    width: int,
    transient: int,
    min_len: int,
    Ad: F64 | None,
) -> dict[int, Switch]:
    """Each located switch searched for again over its two segments, up to 2W either side of
    it (no gap longer than ξ/8 within): `_locate` on that span, the change-point fit and then
    the likelihood of y, where the first search was bounded by the switch's bracket. Where
    both readings held a stale decision (windows in no box keep Algorithm 1's last mode), the
    anchors where they agree, and so the bracket, can lie seconds from the switch. The new
    location is taken when it is more than ξ from the first (nearer, the relocation rounds
    search anyway), the change-point fit (θ free on both sides) prefers it as well, and that
    split beats a single fit of the span by the BIC penalty. Returns the moved switches, by
    position.

    Measured (bench/offline_accuracy.py, the paper's system plain and jittered, seeds 0–29,
    and n2m1 seeds 0–9: 70 logs, none tuned to): see the README (offline estimate against
    simulated truth). Without the change-point condition a switch located 0.28 s off was
    moved 3.8 s away."""
    bounds = _segment_bounds(sigma, missing)
    starts = {a: b for _m, a, b in bounds}  # a segment's start: its end
    ends = {b: a for _m, a, b in bounds}
    reach = 2 * width
    # the span may hold short gaps (ξ/8, ≈ 1/ωc for the Butterworth filters: the grid's linear
    # interpolation across one barely disturbs the filtered regressors), not a longer one,
    # beyond which the switch may lie where this search cannot see it (bounded at a 61 ms
    # gap, it moved a jittered log's switch 7 s the wrong way); the gap's own search is there
    short = max(1, transient // 8)
    jobs: list[tuple[int, int, int]] = []
    for i, sw in enumerate(switches):  # loop over switches, not samples
        if sw.method != "fit" or sw.index not in starts or sw.index not in ends:
            continue
        a = max(ends[sw.index], sw.index - reach)
        b = min(starts[sw.index], sw.index + reach)
        g0, g1 = true_runs(missing[a:b])
        if b - a >= 4 * min_len and not np.any(g1 - g0 > short):
            jobs.append((i, a, b))

    def again(job: tuple[int, int, int]) -> Switch | None:  # one switch (a pure task)
        i, a, b = job
        sw = switches[i]
        Zr = Z.around(a, b) if isinstance(Z, _LocalFilter) else Z
        # first the change-point fit alone (one pass of sums): where it puts the switch within
        # ξ of its place, the search goes no further (most switches; ≈ 0.5 → 0.1 s an hour)
        step = max(1, transient // 64)
        cost, _, _, taus = free_split_costs(Zr, g, a, a + min_len, b - min_len, b, step, Ad)
        if abs(int(taus[int(np.argmin(cost))]) - sw.index) <= transient:
            return None
        loc = _locate(Z, g, ev, a + min_len, b - min_len, a, b, width, min_len, transient, Ad)
        if loc.method != "fit" or abs(loc.index - sw.index) <= transient:
            return None
        lo_, hi_ = sorted((sw.index, loc.index))
        cost, _, _, _ = free_split_costs(Zr, g, a, lo_, hi_, b, hi_ - lo_, Ad)  # at lo_, hi_
        at_new, at_old = (cost[1], cost[0]) if loc.index > sw.index else (cost[0], cost[1])
        if not at_new < at_old:
            return None
        # and the span must hold a change at all: the split beats one fit of it by more than
        # the BIC penalty, as in `_across_gap`
        M = b - a
        r, p = Zr.shape[1] - 1, g.shape[1]
        whole = _whole_rss(Zr, g, a, b)
        if (whole - at_new) <= (r + p) * math.log(M) * at_new / max(1, M - 2 * (r + p)):
            return None
        return Switch(loc.index, loc.lo, loc.hi, sw.old, sw.new, sw.method)

    out: dict[int, Switch] = {}
    at = [sw.index for sw in switches]  # where each switch is, the moves taken so far
    for (i, _a, _b), moved in zip(jobs, ordered_map(again, jobs), strict=True):
        # each span was bounded by the neighbours' first places: two neighbours moving
        # towards each other must not pass (the switches stay in order)
        if moved is None or (i > 0 and moved.index <= at[i - 1]):
            continue
        if i + 1 < len(at) and moved.index >= at[i + 1]:
            continue
        out[i] = moved
        at[i] = moved.index
    return out


def _upper(hi: int, transient: int, left: int) -> int:
    """A bound on the located index of a switch bracketed up to `hi` whose left end is at most
    `left`: `_locate` returns a sample of the bracket, or (output error) within ξ after the
    change-point fit's τ ≤ hi; the index is then kept after `left`."""
    return max(hi + transient, left + 1)


def _locate(
    Z: Any,
    g: F64,
    ev: Evidence,
    lo: int,
    hi: int,
    left: int,
    right: int,
    width: int,
    min_len: int,
    transient: int,
    Ad: F64 | None = None,
) -> Located:
    """A switch in [lo, hi]: (1) the change-point fit with both sides' θ free; (2) the
    likelihood of y (likelihood.relocate) from each of its CANDIDATES deepest local minima,
    the likeliest of those splits on a span holding them all kept, its interval reported;
    where that finds no model (a side without a fit), output error around the change-point
    fit with its θ (output_error.py), the interval widened by the resolution the noise
    allows."""
    # 1. the change-point fit: both sides' θ free, no prior needed
    c_lo = max(lo, left + min_len)
    c_hi = min(hi, right - min_len)
    if c_hi < c_lo:
        return Located((lo + hi) // 2, lo, hi, "bracket")
    if isinstance(Z, _LocalFilter):  # filtered on the region only (the free responses absorb
        Z = Z.around(  # the start); the sides' spans reach ξ further (stage 2)
            max(left, c_lo - width - 2 * transient), min(right, c_hi + width + 2 * transient)
        )
    start = max(left, c_lo - width)
    end = min(right, c_hi + width)
    # every `step`-th candidate (one pass of cumulative sums): a first estimate only, off by
    # up to ≈ ξ at the paper's noise, which the likelihood stage searches around
    step = max(1, transient // 64)
    cost, th_l, th_r, taus = free_split_costs(Z, g, start, c_lo, c_hi, end, step, Ad)
    best = int(np.argmin(cost))
    tau = int(taus[best])
    # 2. the likelihood of y, the state carried across the split (likelihood.py), from each
    # of the change-point fit's deepest minima more than ξ apart: its constant θ on spans of
    # up to W + bracket are biased by the output noise and the drift, and a narrow dip of its
    # cost can beat the switch's own minimum (the likelihood, its models fitted beside each
    # minimum, tells them apart on a span holding both)
    found: list[tuple[list[InnovationFit], tuple[F64, F64]]] = []
    for k in _minima(cost, max(1, transient // step), CANDIDATES):  # ≤ CANDIDATES
        got, sides = relocate(Z, g, ev, int(taus[k]), lo, hi, left, right, width, transient)
        if got and sides is not None and all(x[0][-1].index != got[-1].index for x in found):
            found.append((got, sides))
    if found:
        best_of = 0
        if len(found) > 1:  # the likeliest split on a span holding them all
            at = [x[0][-1].index for x in found]
            s_ = max(left, min(at) - transient)
            e_ = min(right, max(at) + transient + 1)
            ll = [split_loglik_at(ev, s_, e_, at[j], *x[1]) for j, x in enumerate(found)]
            best_of = int(np.argmax(ll))
        fits = found[best_of][0]
        # the interval: the last round's likelihood-ratio interval, widened to what the
        # rounds found with their different θ (the sides' θ are estimates too); not to the
        # other first estimates' splits (the refits leave the intervals out: measured, a
        # jittered log's switch 0.83 s off)
        lo_i = min(min(x.lo, x.index) for x in fits)
        hi_i = max(max(x.hi, x.index) for x in fits)
        return Located(fits[-1].index, lo_i, hi_i, "fit")
    # fallback: output error with the change-point fit's θ
    th_old, th_new = th_l[best], th_r[best]
    estimates = [tau]
    half = transient
    r_lo = max(tau - half, left + half // 2 + 1)
    r_hi = min(tau + half, right - half // 2 - 1)
    s_ = max(left, r_lo - half // 2)
    e_ = min(right, r_hi + half // 2)
    if r_hi > r_lo and spans_without(ev.missing, s_, e_) == [(s_, e_)]:
        res = refine_switch(
            ev.y, ev.u, ev.h, ev.n, ev.m, r_lo, r_hi, s_, e_, th_old, th_new, ev.noise_var
        )
        if res is not None:
            estimates.append(res[0])
    reach = _resolution(  # the evidence of correlated noise is κ times weaker
        Z, th_old, th_new, estimates[-1], ev.n, ev.m, ev.h, ev.noise_var * ev.noise_kappa
    )
    lo_i = max(lo, min(estimates) - reach)
    hi_i = min(hi, max(estimates) + reach)
    return Located(estimates[-1], min(lo_i, estimates[-1]), max(hi_i, estimates[-1]), "fit")


def _minima(cost: F64, sep: int, count: int) -> list[int]:
    """Up to `count` indices of `cost`'s deepest local minima, each the least within `sep` of
    it and more than `sep` from a deeper one chosen, the deepest first."""
    if cost.size == 0:
        return []
    padded = np.pad(cost, sep, mode="edge")
    least = np.lib.stride_tricks.sliding_window_view(padded, 2 * sep + 1).min(axis=1)
    local = np.flatnonzero(cost <= least)  # the least within sep of themselves: few
    out: list[int] = []
    for k in local[np.argsort(cost[local], kind="stable")]:  # local minima, not samples
        if len(out) < count and all(abs(int(k) - j) > sep for j in out):
            out.append(int(k))
    return out


def _resolution(
    Z: Any, th_old: F64, th_new: F64, tau: int, n: int, m: int, h: float, noise_var: float
) -> int:
    """Samples within which white output noise of variance σ² hides a switch whose onset is a
    jump J = (θ_new - θ_old)·φ(τ) in y⁽ⁿ⁾, i.e. J (t - τ)ⁿ / n! in y: the Δ at which the
    evidence J² Δ^(2n+1) / ((n!)² (2n+1) h σ²) reaches χ²₁(0.95). φ(τ) is read from the
    filtered regressors Ψ(τ) (the filter's low-pass view of y, y', …, u, …)."""
    r = Z.shape[1] - 1
    J = abs(float((th_new - th_old) @ Z[min(tau, Z.shape[0] - 1), :r]))
    if J <= 0 or noise_var <= 0:
        return 0
    fact = float(math.factorial(n))
    delta = (CHI2_1_95 * fact**2 * (2 * n + 1) * h * noise_var / J**2) ** (1.0 / (2 * n + 1))
    return math.ceil(float(delta) / h)


def _decide_between(
    undecided: B8,
    sigma: I16,
    missing: B8,
    Z: Any,
    g: F64,
    boxes: tuple[F64, F64],
    max_lag: int,
    short_gap: int,
) -> list[tuple[int, int, int]]:
    """The spans (start, end, mode) of `undecided` where the piece's plan in `sigma` gives the
    samples a mode — or, in a piece no reading decided, the mode across a gap shorter than
    `short_gap` beside it — and their own θ (eq. 5 by least squares on them, the free
    responses anchored at their start) lies nearer that mode's δ-inflated box Ωσδ than any
    other's, in the metric of its covariance (`box_projection`). A run neither reading decided
    — a piece between two gaps shorter than 2 (T + ξ) leaves one in its middle, the past
    reading blind for T + ξ after the first gap, the future one for T + ξ before the second —
    lies between decided samples and located switches, each part of it in one segment; the
    test leaves it null where its data say otherwise. (The modes' typical θ, as at the log's
    edges, misjudged such runs: θ drifts.)"""
    lo_b, hi_b = boxes
    out: list[tuple[int, int, int]] = []
    for s, e in zip(*(x.tolist() for x in true_runs(undecided)), strict=True):  # the runs
        lab = sigma[s:e]
        cuts = [s, *(s + np.flatnonzero(lab[1:] != lab[:-1]) + 1).tolist(), e]
        for a, b in itertools.pairwise(cuts):  # its parts between located switches
            mode = int(sigma[a])
            if mode < 0:  # a piece no reading decided: the mode across a short gap beside it
                mode = _across_short_gap(sigma, missing, a, b, short_gap)
            if mode < 0:
                continue
            spans = spans_without(missing, a, b)
            if not spans:
                continue
            fit = refit_chosen(Z, g, spans, max_lag, [0], [None], lambda _f: 0)
            if fit is None or fit.cov is None:
                continue
            try:
                P = np.asarray(np.linalg.inv(fit.cov), dtype=np.float64)
            except np.linalg.LinAlgError:
                continue
            dist = []
            for k in range(lo_b.shape[0]):  # a few modes
                x = box_projection(fit.theta, P, lo_b[k], hi_b[k]) - fit.theta
                dist.append(float(x @ P @ x))
            if int(np.argmin(dist)) == mode:
                out.append((a, b, mode))
    return out


def _across_short_gap(sigma: I16, missing: B8, a: int, b: int, short_gap: int) -> int:
    """The mode σ shows just across a gap of fewer than `short_gap` samples before `a` or
    after `b` (before first), -1 where neither has one."""
    N = sigma.size
    if a > 0 and missing[a - 1]:
        back = missing[max(0, a - short_gap - 1) : a][::-1]
        k = int(np.argmin(back))  # the first sample before the gap
        if not back[k] and sigma[a - 1 - k] >= 0:
            return int(sigma[a - 1 - k])
    if b < N and missing[b]:
        ahead = missing[b : min(N, b + short_gap + 1)]
        k = int(np.argmin(ahead))
        if not ahead[k] and sigma[b + k] >= 0:
            return int(sigma[b + k])
    return -1


def _best_mode(
    Z: Any,
    g: F64,
    missing: B8,
    part: tuple[int, int],
    typical: list[F64 | None],
    known: int,
) -> int | None:
    """The mode whose typical θ leaves the smallest residual of eq. (5) on `part` (free
    responses anchored at its start), if it is not `known` and beats it by the BIC penalty."""
    spans = spans_without(missing, *part)
    if not spans:
        return None
    r = Z.shape[1] - 1
    rss = []
    for th in typical:  # one per mode
        if th is None:
            rss.append(math.inf)
            continue
        total = 0.0
        for a_, b_ in spans:
            e = _residual_fixed(Z, g, a_, b_, th)
            total += float(e @ e)
        rss.append(total)
    best = int(np.argmin(rss))
    M = sum(b_ - a_ for a_, b_ in spans)
    if best == known or not math.isfinite(rss[best]) or 2 * r >= M:
        return None
    var = rss[best] / max(1, M - g.shape[1] * len(spans))
    if rss[known] - rss[best] <= r * math.log(M) * var:
        return None
    return best


def _residual_fixed(Z: Any, g: F64, a: int, b: int, theta: F64) -> F64:
    """Y - θΨ on [a, b) with the free responses anchored at a projected out."""
    z = Z[a:b]
    r = Z.shape[1] - 1
    e = z[:, r] - z[:, :r] @ theta
    k = min(b - a, g.shape[0])
    coef, *_ = np.linalg.lstsq(g[:k], e[:k], rcond=None)
    e = e.copy()
    e[:k] -= g[:k] @ coef
    return np.asarray(e, dtype=np.float64)


def _across_gap(
    Z: Any,
    g: F64,
    tail: tuple[int, int],
    head: tuple[int, int],
    min_len: int,
    Ad: F64 | None = None,
) -> tuple[int, int] | None:
    """Which span beside a gap holds the switch: the tail of the earlier piece or the head of
    the later one, the span whose change-point fit beats a single fit by more than the BIC
    penalty (r + p) ln M σ̂²; None when neither does (the switch is inside the gap)."""
    best: tuple[float, tuple[int, int]] | None = None
    r = Z.shape[1] - 1
    p = g.shape[1]
    for a_, b_ in (tail, head):  # two spans
        M = b_ - a_
        if 4 * min_len > M:
            continue
        cost, _, _, _ = free_split_costs(Z, g, a_, a_ + min_len, b_ - min_len, b_, 1, Ad)
        split = float(np.min(cost))
        whole = _whole_rss(Z, g, a_, b_)
        var = split / max(1, M - 2 * (r + p))
        score = (whole - split) / ((r + p) * np.log(M) * var)
        if score > 1.0 and (best is None or score > best[0]):
            best = (score, (a_, b_))
    return None if best is None else best[1]


def _gap_by_likelihood(
    Z: Any,
    g: F64,
    ev: Evidence,
    tail: tuple[int, int],
    head: tuple[int, int],
    gap: tuple[int, int],
    outer: tuple[int, int],
    width: int,
    transient: int,
) -> _GapSplit | None:
    """A change of mode across a gap located by the likelihood of y (innovation.py) over the
    tail before it, the gap and the head after it, the state carried across the gap by the
    models: first with the old mode's θ fitted on up to W before the tail and the new mode's
    on up to W after the head (the readings hold each mode there: a stale decision reaches
    T + ξ at most), then from that split as every switch is (likelihood.relocate: the sides
    refitted beside it, twice): the split and its interval (over the rounds), `clear` where
    that interval lies clear of the gap (`_GapSplit`); None where a side has too few
    samples to fit (`outer`: the switches before and after bound the sides)."""
    # not the filter's start-up ξ at the log's start (measured: a side fitted from t = 0 on the
    # first 2.5 s put a switch 1.6 s after a gap 6.9 s early); it was the first T + ξ, which
    # left a switch 0.6 s before a gap 10.6 s into the log to the change-point side, 4.2 s off
    skip = (transient if GAP_NEAR_START else width + transient) if outer[0] == 0 else 0
    a0 = max(outer[0], tail[0] - width, skip)
    b1 = min(outer[1], head[1] + width)
    if tail[0] - a0 < width // FAR_SIDE_MIN or b1 - head[1] < width // FAR_SIDE_MIN:
        return None
    Zr = Z.around(a0, b1) if isinstance(Z, _LocalFilter) else Z
    th_old = side_theta(Zr, g, ev, a0, tail[0], transient, SIDE_Q)
    th_new = side_theta(Zr, g, ev, head[1], b1, transient, SIDE_Q)
    if th_old is None or th_new is None:
        return None
    lo, hi = tail[0] + transient // 4, head[1] - transient // 4
    first = split_by_likelihood(
        ev, lo, hi, tail[0], head[1], transient // 4, th_old, th_new, Q_GRID, SIDE_Q
    )
    if first is None:
        return None
    fits, _ = relocate(Zr, g, ev, first.index, lo, hi, a0, b1, width, transient)
    if not fits:
        return None
    far = min(abs(fits[-1].index - gap[0]), abs(fits[-1].index - gap[1])) > transient
    if GAP_FROM_GAP and far:  # the likelihood's split more than ξ from the gap: relocated
        # from the gap too, the likelier of the two kept, each with its own sides (measured:
        # switches 0.34–0.5 s beside a gap split 2.4–4.5 s away from the far sides' first split)
        alt, _ = relocate(Zr, g, ev, (gap[0] + gap[1]) // 2, lo, hi, a0, b1, width, transient)
        if alt and abs(alt[-1].index - fits[-1].index) > transient:
            at = (fits[-1].index, alt[-1].index)
            ll = _own_side_logliks(ev, Zr, g, (a0, b1), (tail[0], head[1]), at, width, transient)
            if ll is not None and ll[1] > ll[0]:
                fits = alt
    lo_i = min(min(x.lo, x.index) for x in fits)
    hi_i = max(max(x.hi, x.index) for x in fits)
    clear = hi_i < gap[0] - 1 or lo_i > gap[1]
    span = (tail[0], head[1])
    return _GapSplit(clear, fits[-1].index, lo_i, hi_i, span, th_old, th_new, gap, Zr, g, (a0, b1))


@dataclass(frozen=True)
class _GapSplit:
    """`_gap_by_likelihood`'s split: where, its interval, whether that is clear of the gap, the
    span and far sides' θ it was first found with, and what more sides are fitted from."""

    clear: bool
    index: int
    lo: int
    hi: int
    span: tuple[int, int]
    th_old: F64
    th_new: F64
    gap: tuple[int, int]
    Z: Any  # the filtered log the sides are fitted on, and the sides' bounds
    g: F64
    bounds: tuple[int, int]


def _likelier_than(ev: Evidence, seen: _GapSplit, loc: Located, width: int, transient: int) -> bool:
    """Whether the likelihood's split beside a gap (`seen`) beats the change-point side's
    (`loc`) by the likelihood of y over the whole span beside the gap, each split with its own
    sides (θ on up to W beyond ξ either side of it, as relocate's first round; the far sides'
    θ for both where a side cannot be fitted) — asked only where that split lies outside the
    gap (its interval may touch it: a switch 0.71 s after a gap, the interval reaching 48 ms
    before it, was split 2 s early by the side) and the two lie more than ξ apart (nearer, the
    change-point side's is kept: measured on the jittered logs, switches 2–8 s from a gap,
    taking the likelihood's there moved them both ways, one log 0.27 → 0.50 s). The gap itself
    does not compete: where the interval held it, the gap was preferred over a side's split
    0.02 s off. With the far sides' θ for both (GAP_OWN_SIDES off) a side's split 0.04 s off
    lost to one 2.4 s away across the gap where the old mode's θ drifted out of its box."""
    at = seen.index
    outside = at < seen.gap[0] or at > seen.gap[1]
    if not (seen.clear or (GAP_OUTSIDE and outside)) or abs(at - loc.index) <= transient:
        return False
    splits = (at, loc.index)
    ll = None
    if GAP_OWN_SIDES:
        ll = _own_side_logliks(ev, seen.Z, seen.g, seen.bounds, seen.span, splits, width, transient)
    if ll is None:  # the far sides' θ for both
        s_, e_ = seen.span
        ll = [split_loglik_at(ev, s_, e_, k, seen.th_old, seen.th_new) for k in splits]
    return ll[0] > ll[1]


def _own_side_logliks(
    ev: Evidence,
    Z: Any,
    g: F64,
    bounds: tuple[int, int],
    span: tuple[int, int],
    at: tuple[int, int],
    width: int,
    transient: int,
) -> list[float] | None:
    """The log-likelihood of y on `span` with the switch at each of `at`, each split with the
    two modes' θ fitted beside it (up to W beyond ξ either side, within `bounds`: relocate's
    first round, `sides_beside`); None where a side of either cannot be fitted."""
    out: list[float] = []
    for k in at:  # two splits
        both = sides_beside(
            Z, g, ev, k - transient, k + transient, *bounds, width, transient, SIDE_Q
        )
        if both is None:
            return None
        out.append(split_loglik_at(ev, span[0], span[1], k, *both))
    return out


def _whole_rss(Z: Any, g: F64, a: int, b: int) -> float:
    """RSS of eq. (5) fitted on [a, b) with the free responses anchored at a."""
    z = Z[a:b]
    r = Z.shape[1] - 1
    k = min(b - a, g.shape[0])
    X = np.zeros((b - a, r + g.shape[1]))
    X[:, :r] = z[:, :r]
    X[:k, r:] = g[:k]
    coef, *_ = np.linalg.lstsq(X, z[:, r], rcond=None)
    e = z[:, r] - X @ coef
    return float(e @ e)


def _excluded(missing: B8, switches: list[Switch]) -> B8:
    """The samples no refit uses: the gaps and the switches' uncertainty intervals (a switch
    at a gap: the gap and the samples beside it where the change may be unseen)."""
    out = missing.copy()
    for sw in switches:  # loop over switches, not samples
        out[sw.lo : sw.hi + 1] = True
    return out


def _segment_bounds(sigma: I16, missing: B8) -> list[tuple[int, int, int]]:
    """The runs of one mode, (mode, start, end): a gap inside a run of the same mode does not
    split it; runs of null σ are left out."""
    N = sigma.size
    lab = sigma.astype(np.int16)  # a copy (σ's own dtype: 2 bytes a sample, not 8)
    # a gap with the same mode on both sides is transparent for the segments
    for a, e in zip(*(r.tolist() for r in true_runs(missing)), strict=True):  # the gaps
        if a > 0 and e < N and lab[a - 1] >= 0 and lab[a - 1] == lab[e]:
            lab[a:e] = lab[a - 1]
    starts = np.flatnonzero(np.concatenate([[True], lab[1:] != lab[:-1]]))
    ends = np.concatenate([starts[1:], [N]])
    return [
        (int(lab[a]), int(a), int(e))
        for a, e in zip(starts.tolist(), ends.tolist(), strict=True)
        if lab[a] >= 0
    ]


def _segments(
    sigma: I16,
    missing: B8,
    switches: list[Switch],
    Z: Any,
    g: F64,
    max_lag: int,
    long: int,
    ev: Evidence | None = None,
    each: Callable[[], None] | None = None,
) -> list[OfflineSegment]:
    """Runs of one mode (a gap inside a run of the same mode does not split it), each refitted
    on its samples outside gaps and outside the uncertainty intervals of its switches; segments
    of at least `long` samples with θ drifting linearly along them (refit.py). `each()` after
    every segment (progress); from `long` / 2 on, constant or drifting, the likelier."""
    excluded = _excluded(missing, switches)
    grams: list[tuple[F64, F64] | None] = [None] if ev is None else ev.noises

    def fit_one(seg: tuple[int, int, int]) -> OfflineSegment:  # one segment (a pure task)
        mode, s0, s1 = seg
        spans = spans_without(excluded, s0, s1)
        # long segments: θ drifting (LPV) linearly, or quadratically over more than 3T; plain
        # and bias-compensated; the likeliest model of y (likelihood.py). From T to 2T constant
        # or linear, the likelier (a constant θ fitted to a drifting one errs along the weakly
        # excited directions: n = 4 at 5 ms, noise-free, 10 s segments 3.2–3.4 off, 0.4–0.5
        # with the choice). Shorter ones: constant θ
        length = s1 - s0
        orders = [0] if length < long else ([1, 2] if 2 * length >= 3 * long else [1])
        if long // 2 <= length < long and SHORT_DRIFT:
            orders = [0, 1]

        def choose(fits: list[SegmentFit], spans: list[tuple[int, int]] = spans) -> int:
            return 0 if ev is None else likeliest(fits, spans, ev, 2 * max_lag)

        fit = refit_chosen(Z, g, spans, max_lag, orders, grams, choose)
        if fit is None and orders != [0]:
            fit = refit_chosen(Z, g, spans, max_lag, [0], [None], choose)
        return OfflineSegment(
            mode=mode,
            start=s0,
            end=s1,
            theta=None if fit is None else fit.theta,
            stderr=None if fit is None else fit.stderr,
            samples=0 if fit is None else fit.samples,
            slope=None if fit is None else fit.slope,
            cov=None if fit is None else fit.cov,
        )

    out: list[OfflineSegment] = []
    for seg in ordered_map(fit_one, _segment_bounds(sigma, missing)):  # segments, in order
        out.append(seg)
        if each is not None:
            each()
    return out


def switch_errors(
    switches: list[Switch], truth_idx: npt.NDArray[np.int16], t: F64, tolerance: float
) -> SwitchErrors:
    """Each true switch matched to the nearest located one with the same modes (within
    `tolerance` s): location errors, the missed and the invented."""
    change = np.flatnonzero(truth_idx[1:] != truth_idx[:-1]) + 1
    true = [(float(t[k]), int(truth_idx[k - 1]), int(truth_idx[k])) for k in change.tolist()]
    used: set[int] = set()
    rows: list[SwitchMatch] = []
    for i, s in enumerate(switches):
        ts = float(t[min(s.index, t.size - 1)])
        best, best_err = None, math.inf
        for j, (tt, a, b_) in enumerate(true):
            if j in used or (a, b_) != (s.old, s.new):
                continue
            err = ts - tt
            if abs(err) < abs(best_err):
                best, best_err = j, err
        if best is not None and abs(best_err) <= tolerance:
            used.add(best)
            lo, hi = float(t[s.lo]), float(t[min(s.hi, t.size - 1)])
            inside = bool(lo <= true[best][0] <= hi + (t[1] - t[0]))
            rows.append(SwitchMatch(i, true[best][0], best_err, inside))
    errors = [abs(r_.error) for r_ in rows]
    matched = {r_.located for r_ in rows}
    return SwitchErrors(
        matched=rows,
        mean_abs_error=float(np.mean(errors)) if errors else None,
        max_abs_error=float(np.max(errors)) if errors else None,
        missed=[true[j][0] for j in range(len(true)) if j not in used],
        invented=[i for i in range(len(switches)) if i not in matched],
    )

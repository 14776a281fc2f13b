"""The offline estimate of σ and θ over the whole log (past and future).

1. The future-side reading: anti-causal windows [t, t + T) (future.py), classified by the same
   inflated boxes and Algorithm 1 run backwards; the past-side reading is the causal σ̂.
2. Per gap-free piece, anchors where both agree, a bracket per switch between them
   (brackets.py), and the switch located inside it by the two-sided fit (locate.py).
3. σ_offline: the piece's modes between the located switches; null inside gaps and where
   neither side decided. A change of mode across a gap is a switch inside the gap.
4. θ refitted per segment on all its samples (refit.py), with standard errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.kernels import box_candidates
from slpv_cli.ident.svf import DiscreteFilter
from slpv_cli.ident.windowed_ls import WindowedLS
from slpv_cli.modes.algorithm1 import classify
from slpv_cli.offline.brackets import pieces, plan_piece
from slpv_cli.offline.freeresp import free_response_basis
from slpv_cli.offline.future import future_windows
from slpv_cli.offline.locate import Located, locate_switch
from slpv_cli.offline.refit import refit_segment

F64 = npt.NDArray[np.float64]
I16 = npt.NDArray[np.int16]
B8 = npt.NDArray[np.bool_]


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


@dataclass
class Offline:
    sigma: I16  # per sample, -1: null
    sigma_future: I16  # the future-side reading (Algorithm 1 backwards on [t, t + T))
    future: WindowedLS
    switches: list[Switch]
    segments: list[OfflineSegment]
    undecided: B8  # outside gaps, neither side decided
    notes: list[str] = field(default_factory=list)


def _spans_without(mask: B8, a: int, b: int) -> list[tuple[int, int]]:
    """Runs of ~mask inside [a, b)."""
    ok = ~mask[a:b]
    if not ok.any():
        return []
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return [
        (a + int(s), a + int(e))
        for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True)
    ]


def offline_estimate(
    y: F64,
    u: F64,
    missing: B8,
    Y: F64,
    psi: F64,
    sigma_past: I16,
    lambdas: F64,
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
) -> Offline:
    """σ_offline, the located switches and per-segment θ (see the module docstring)."""
    N = y.size
    r = n + m + 1
    p = len(lambdas)
    future = future_windows(Y, psi, missing, filt, width, min_excitation, max_condition)
    cand_b = box_candidates(future.theta, lo_box, hi_box, future.valid)
    sigma_b = classify(cand_b[::-1].copy(), confirm)[::-1].copy()
    f = np.where(missing, -1, sigma_past).astype(np.int16)
    b = np.where(missing, -1, sigma_b).astype(np.int16)
    reach = width + transient
    Z = np.ascontiguousarray(np.column_stack([psi, Y]))
    g = free_response_basis(filt, max(width, 10 * transient))
    min_len = max(4 * (r + p), width // 5)
    sigma = np.full(N, -1, dtype=np.int16)
    switches: list[Switch] = []
    notes: list[str] = []
    plans = [plan_piece(f, b, s, e, reach) for s, e in pieces(missing)]
    prev_last: tuple[int, int] | None = None  # (mode, end of the piece) of the last piece
    for plan in plans:
        if not plan.modes:
            prev_last = None
            continue
        if prev_last is not None and prev_last[0] != plan.modes[0]:
            # the mode changed while the log was silent: the switch is inside the gap
            switches.append(
                Switch(prev_last[1], prev_last[1], plan.start, prev_last[0], plan.modes[0], "gap")
            )
        cuts = [plan.start]
        located: list[Switch] = []
        for j, br in enumerate(plan.brackets):  # loop over switches, not samples
            left = cuts[-1]
            right = plan.brackets[j + 1].lo if j + 1 < len(plan.brackets) else plan.end
            right = max(right, br.hi + 1)
            th_old = _side_theta(Z, g, missing, max(left, br.lo - width), br.lo, transient)
            th_new = _side_theta(Z, g, missing, br.hi + 1, min(right, br.hi + 1 + width), transient)
            if th_old is None or th_new is None:
                mid = (br.lo + br.hi) // 2
                loc = Located(mid, br.lo, br.hi, "bracket")
            else:
                loc = locate_switch(
                    Z, g, br.lo, br.hi, left, right, width, min_len, transient, th_old, th_new
                )
            idx = min(max(loc.index, left + 1), plan.end - 1)
            located.append(Switch(idx, loc.lo, loc.hi, br.old, br.new, loc.method))
            cuts.append(idx)
        cuts.append(plan.end)
        for k, mode in enumerate(plan.modes):
            sigma[cuts[k] : cuts[k + 1]] = mode
        switches += located
        prev_last = (plan.modes[-1], plan.end)
    undecided = (f < 0) & (b < 0) & ~missing
    sigma[undecided | missing] = -1
    if undecided.any():
        notes.append("neither side decided")
    segments = _segments(sigma, missing, switches, Z, g, transient)
    return Offline(
        sigma=sigma,
        sigma_future=sigma_b.astype(np.int16),
        future=future,
        switches=switches,
        segments=segments,
        undecided=undecided,
        notes=notes,
    )


def _side_theta(Z: F64, g: F64, missing: B8, a: int, b: int, max_lag: int) -> F64 | None:
    """θ of one mode from the clean span [a, b) beside a bracket (its gap-free parts)."""
    fit = refit_segment(Z, g, _spans_without(missing, a, b), max_lag)
    return None if fit is None else fit.theta


def _segments(
    sigma: I16, missing: B8, switches: list[Switch], Z: F64, g: F64, max_lag: int
) -> list[OfflineSegment]:
    """Runs of one mode (a gap inside a run of the same mode does not split it), each refitted
    on its samples outside gaps and outside the uncertainty intervals of its switches."""
    N = sigma.size
    lab = sigma.astype(np.int64).copy()
    # a gap with the same mode on both sides is transparent for the segments
    d = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    for a, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
        if a > 0 and e < N and lab[a - 1] >= 0 and lab[a - 1] == lab[e]:
            lab[a:e] = lab[a - 1]
    excluded = missing.copy()
    for s in switches:
        if s.method != "gap":
            excluded[s.lo : s.hi + 1] = True
    starts = np.flatnonzero(np.concatenate([[True], lab[1:] != lab[:-1]]))
    ends = np.concatenate([starts[1:], [N]])
    out: list[OfflineSegment] = []
    for seg_start, seg_end in zip(starts.tolist(), ends.tolist(), strict=True):  # segments
        s0, s1 = int(seg_start), int(seg_end)
        if lab[s0] < 0:
            continue
        fit = refit_segment(Z, g, _spans_without(excluded, s0, s1), max_lag)
        out.append(
            OfflineSegment(
                mode=int(lab[s0]),
                start=s0,
                end=s1,
                theta=None if fit is None else fit.theta,
                stderr=None if fit is None else fit.stderr,
                samples=0 if fit is None else fit.samples,
            )
        )
    return out


def switch_errors(
    switches: list[Switch], truth_idx: npt.NDArray[np.int64], t: F64, tolerance: float
) -> dict[str, object]:
    """Each true switch matched to the nearest located one with the same modes (within
    `tolerance` s): location errors, the missed and the invented."""
    change = np.flatnonzero(truth_idx[1:] != truth_idx[:-1]) + 1
    true = [(float(t[k]), int(truth_idx[k - 1]), int(truth_idx[k])) for k in change.tolist()]
    used: set[int] = set()
    rows: list[dict[str, object]] = []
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
            rows.append(
                {
                    "located": i,
                    "true_time": true[best][0],
                    "error": best_err,
                    "inside_interval": lo <= true[best][0] <= hi + (t[1] - t[0]),
                }
            )
    errors = [abs(float(r_["error"])) for r_ in rows]  # type: ignore[arg-type]
    return {
        "matched": rows,
        "mean_abs_error": float(np.mean(errors)) if errors else None,
        "max_abs_error": float(np.max(errors)) if errors else None,
        "missed": [true[j][0] for j in range(len(true)) if j not in used],
        "invented": [
            i
            for i in range(len(switches))
            if i not in {int(r_["located"]) for r_ in rows}  # type: ignore[call-overload]
        ],
    }

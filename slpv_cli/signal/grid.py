"""Put a RawLog on one uniform time grid; find the gaps that must not be bridged.

Policy:
- the grid is t0 + k h over the span where both u and y were logged; h = `sample_time`, else the
  smaller of the two signals' median intervals (snapped to 3 significant digits within 0.5 %,
  since jitter and printed stamps blur the nominal rate);
- y is linearly interpolated; u is linearly interpolated (`u_policy = "linear"`) or held from its
  last message (`"hold"`: what an actuator does with a command) — both coincide on samples that
  were logged on the grid, as in a CSV;
- an interval between two samples of u or of y longer than `max_gap` (default 4 × the larger of h
  and that signal's median interval) is a gap: grid points inside it are marked missing, and every
  window that touches them is invalid downstream;
- a gap too long to bridge sample by sample (more grid points than the log has samples, or than
  a fixed budget) is not put on the grid: the grid jumps over it, keeping one missing point
  inside it, so the log is analyzed as separate segments (the pipeline sees an ordinary gap);
  a clock that jumps forward by more than the rest of the log's span is said so;
- the true mode (a label) is held from its last sample; true states are interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import polars as pl

from slpv_cli.errors import LogError
from slpv_cli.signal import blockwise as bw
from slpv_cli.spill import Spill, release, release_all
from slpv_cli.types import Gap, RawLog, Signals

F64 = npt.NDArray[np.float64]


def _labels(values: pl.Series | npt.NDArray[np.object_] | None) -> pl.Series | None:
    """The true mode labels as an Enum of their distinct values, sorted: 1 byte a sample for up
    to 255 labels (a Categorical takes 4, 115 MB on an 8-hour 1 kHz log; text ≈ 16)."""
    if values is None:
        return None
    if not isinstance(values, pl.Series):
        values = pl.Series("truth", np.asarray(values).astype(str), dtype=pl.Utf8)
    labels = values.unique().drop_nulls().cast(pl.Utf8).sort().to_list()
    return values.cast(pl.Enum(labels))  # from text or a Categorical alike


HUGE = 1e100  # a value beyond this is corrupted (its square, in the least squares, overflows)


@dataclass(frozen=True)
class _Clean:
    t: F64
    keep: npt.NDArray[np.intp] | None  # rows kept (None: all)
    median_dt: float
    max_dt: float


def _clean(
    source: str, what: str, t: F64, v: F64, same: _Clean | None = None
) -> tuple[_Clean, list[str]]:
    """Drop non-finite rows and repeated stamps (keep the last); refuse time going backwards.
    The passes over the stamps go by blocks (`blockwise`): a long log's N-length temporaries
    (masks, steps, the median's copy) are never made. `same`: another column's _Clean of the
    same stamps `t` (a CSV's u beside its y), whose checks and steps stand where both kept
    every row."""
    notes: list[str] = []
    nhuge = nbad = 0
    first_huge = -1
    for a, b in bw.spans(t.size):
        fin = np.isfinite(t[a:b]) & np.isfinite(v[a:b])
        huge = fin & (np.abs(v[a:b]) > HUGE)
        if first_huge < 0 and huge.any():
            first_huge = a + int(np.argmax(huge))
        nhuge += int(np.count_nonzero(huge))
        nbad += int(np.count_nonzero(~fin))
        release(t, v)  # a spilled t, v: a block's pages at a time
    release_all()
    if nhuge:
        k = first_huge
        notes.append(
            f"{nhuge} {what} samples larger than {HUGE:g} in magnitude (e.g. "
            f"{float(v[k]):g} at t = {float(t[k]):.6g} s) were skipped as corrupted: their "
            "squares overflow"
        )
    if nbad:
        notes.append(
            f"{nbad} {what} samples with a missing or non-finite value or time were skipped"
        )
    keep: npt.NDArray[np.intp] | None = None
    if same is not None and same.keep is None and not (nhuge or nbad):
        return _Clean(t=t, keep=None, median_dt=same.median_dt, max_dt=same.max_dt), notes
    if nhuge or nbad:  # rare: the kept rows' index (N-length) and their stamps
        keep = np.flatnonzero(np.isfinite(t) & np.isfinite(v) & ~(np.abs(v) > HUGE))
        t = t[keep]
    if t.size < 2:
        raise LogError(f"{source}: fewer than 2 usable {what} samples")
    steps = bw.stamp_steps(t)
    if steps.backs:
        i = steps.first_back
        k = i + 1 if keep is None else int(keep[i + 1])
        jump = float(t[i] - t[i + 1])
        own = float(np.max(t) - np.min(t)) - jump  # what the clock covers apart from the jump
        if jump > max(own, 0.0):
            raise LogError(
                f"{source}: the clock jumps back by {jump:.6g} s at {what} sample {k} (t = "
                f"{float(t[i + 1])!r} s after {float(t[i])!r} s), more than the log's own span "
                f"({max(own, 0.0):.6g} s): a reset clock or a replayed log; split the log there "
                "or choose another time source"
            )
        raise LogError(
            f"{source}: time goes backwards at {what} sample {k}: t = {float(t[i + 1])!r} s "
            f"after {float(t[i])!r} s ({steps.backs} such places); sort the log or choose "
            "another time source"
        )
    if steps.repeats:  # rare: the last row of each stamp
        dup = np.diff(t) == 0
        last = np.flatnonzero(np.concatenate([~dup, [True]]))
        keep = last if keep is None else keep[last]
        notes.append(f"{steps.repeats} {what} samples with a repeated time stamp were dropped")
        t = t[last]
        if t.size < 2:
            raise LogError(f"{source}: fewer than 2 distinct {what} time stamps")
    return _Clean(t=t, keep=keep, median_dt=bw.step_median(t), max_dt=bw.step_max(t)), notes


def _take(v: F64, c: _Clean) -> F64:
    return v if c.keep is None else v[c.keep]


def _snap(h: float) -> float:
    nice = float(f"{h:.3g}")
    return nice if abs(nice - h) <= 5e-3 * h else h


def _uniform(t: F64, grid: F64, h: float) -> bool:
    """The stamps already lie on the grid (to 1e-6 h): the grid is the log itself."""
    if t.size != grid.size or t[0] != grid[0]:
        return False
    return bool(bw.max_abs_diff(t, grid) <= 1e-6 * h)


# a gap is bridged point by point while all bridged gaps together hold at most this many grid
# points (or as many as the log has samples, if more); longer gaps split the log into segments
BRIDGE_BUDGET = 100_000


def _gap_spans(c: _Clean, limit: float) -> list[tuple[float, float]]:
    idx = bw.steps_over(c.t, limit * (1 + 1e-9))  # exactly max_gap is no gap
    return list(zip(c.t[idx].tolist(), c.t[idx + 1].tolist(), strict=True))


def _long_gaps(
    spans: list[tuple[float, float]], t0: float, t1: float, h: float, samples: int
) -> list[tuple[float, float]]:
    """The gaps (u's and y's merged, inside [t0, t1]) the grid jumps over: the longest ones,
    beyond what BRIDGE_BUDGET (or the log's sample count) allows to bridge point by point."""
    merged: list[list[float]] = []
    for a, b in sorted((max(a, t0), min(b, t1)) for a, b in spans if b > t0 and a < t1):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    if not merged:
        return []
    points = np.array([(b - a) / h for a, b in merged])
    order = np.argsort(points, kind="stable")
    bridged = np.cumsum(points[order]) <= max(BRIDGE_BUDGET, samples)
    jump = np.zeros(len(merged), dtype=bool)
    jump[order[~bridged]] = True
    return [(a, b) for (a, b), j in zip(merged, jump.tolist(), strict=True) if j]


def _lattice_ranges(
    t0: float, t1: float, h: float, long: list[tuple[float, float]]
) -> list[tuple[float, int, int]]:
    """(origin, k_start, k_end): the grid is origin + k h, k_start ≤ k < k_end, per segment. A
    segment ends one point into a long gap (kept, and marked missing, so no window spans the
    gap); the next starts where the gap ends, on its own origin (its stamps stay on the grid)."""
    ranges: list[tuple[float, int, int]] = []
    origin = t0
    tol = max(1e-9, 8 * np.finfo(float).eps * max(abs(t0), abs(t1)) / h)  # stamps' rounding
    for a, b in long:
        ka = int(np.floor((a - origin) / h + tol)) + 1  # the first point after the gap starts
        if origin + ka * h >= b:
            continue
        ranges.append((origin, 0, ka + 1))
        origin = b
    ranges.append((origin, 0, int(np.floor((t1 - origin) / h + tol)) + 1))
    return ranges


def _check_size(
    source: str,
    sample_time: float | None,
    h: float,
    count: int,
    span: float,
    ranges: list[tuple[float, int, int]],
    columns: int,
) -> None:
    """Refuse a grid of fewer than 2 points or more than fits in memory (for a model of
    `columns` regressors), before allocating it."""
    from slpv_cli.limits import grid_bytes_per_sample, max_samples

    what = (
        f"signals.sample_time = {h:g} s"
        if sample_time
        else f"the sample time inferred from the log's median interval ({h:g} s)"
    )
    if count < 2:
        raise LogError(
            f"{source}: {what} is longer than the span u and y share ({span:.6g} s): fewer "
            f"than 2 grid points (range of signals.sample_time: [1e-09, {span:.6g}] s)"
        )
    fits = max_samples(grid_bytes_per_sample(columns))
    if count > fits:
        covered = h * count
        raise LogError(
            f"{source}: {what} puts {count:.4g} grid points on the {covered:.6g} s of the log; "
            f"about {fits:.3g} fit in memory: set signals.sample_time in the range "
            f"[{covered / fits:.3g}, {span:.6g}] s"
        )


def _jump_notes(long: list[tuple[float, float]], t0: float, t1: float) -> list[str]:
    notes = []
    for a, b in long:
        own = (t1 - t0) - (b - a)
        if b - a > own:
            notes.append(
                f"the clock jumps forward by {b - a:.6g} s at t = {a:.6g} s, more than the rest "
                f"of the log's span ({own:.6g} s): a reset clock or a replayed log? The parts "
                "before and after are analyzed as separate segments"
            )
        else:
            notes.append(
                f"the gap {a:.6g}–{b:.6g} s is too long to put on the grid: the parts before "
                "and after it are analyzed as separate segments"
            )
    return notes


def _gaps(c: _Clean, grid: F64, limit: float, missing: npt.NDArray[np.bool_]) -> list[Gap]:
    out = []
    for a, b in _gap_spans(c, limit):
        out.append(Gap(a, b))
        lo = int(np.searchsorted(grid, a, side="right"))
        hi = int(np.searchsorted(grid, b, side="left"))
        missing[lo:hi] = True
    return out


def to_grid(
    raw: RawLog,
    sample_time: float | None,
    max_gap: float | None,
    u_policy: str = "linear",
    columns: int = 16,
) -> Signals:
    """The log on its uniform grid (see the module docstring); `columns`: the model's r, which
    sizes the memory each grid point costs the analysis (16, the most, when not known)."""
    yc, notes = _clean(raw.source, "y", raw.t, raw.y)
    notes = list(raw.notes) + notes
    u_t = raw.t if raw.u_t is None else raw.u_t
    uc, unotes = _clean(raw.source, "u", u_t, raw.u, yc if raw.u_t is None else None)
    notes += unotes
    y = _take(raw.y, yc)
    u = _take(raw.u, uc)
    release_all()  # the pages of a spilled read (io/csv_chunks.py) that the checks touched
    h = float(sample_time) if sample_time else _snap(min(yc.median_dt, uc.median_dt))
    if not h > 0:
        raise LogError(f"{raw.source}: cannot infer a sample time (median interval {h})")
    t0 = max(float(yc.t[0]), float(uc.t[0]))
    t1 = min(float(yc.t[-1]), float(uc.t[-1]))
    if t1 <= t0:
        raise LogError(
            f"{raw.source}: u ({uc.t[0]:.6g}–{uc.t[-1]:.6g} s) and y ({yc.t[0]:.6g}–"
            f"{yc.t[-1]:.6g} s) were not logged over a common time span"
        )
    ylim = float(max_gap) if max_gap else 4.0 * max(h, yc.median_dt)
    ulim = float(max_gap) if max_gap else 4.0 * max(h, uc.median_dt)
    long = _long_gaps(_gap_spans(yc, ylim) + _gap_spans(uc, ulim), t0, t1, h, yc.t.size)
    ranges = _lattice_ranges(t0, t1, h, long)
    count = int(sum(b - a for _, a, b in ranges))
    _check_size(raw.source, sample_time, h, count, t1 - t0, ranges, columns)
    spill = Spill()  # the grid's columns in the spill file when long (see slpv_cli.spill)
    grid = bw.lattice(h, ranges, spill)
    notes += _jump_notes(long, t0, t1)
    y_on = _uniform(yc.t, grid, h)
    yg = y if y_on else bw.interp(grid, yc.t, y, spill)
    if _uniform(uc.t, grid, h):
        ug = u
    elif u_policy == "hold":
        ug = bw.held(u, uc.t, grid, h, spill)
    else:
        ug = bw.interp(grid, uc.t, u, spill)
    release_all()
    missing = np.zeros(count, dtype=bool)
    limits = {"u": ulim, "y": ylim}
    gaps = _gaps(yc, grid, limits["y"], missing)
    gaps += _gaps(uc, grid, limits["u"], missing)
    gaps = sorted(set(gaps), key=lambda g: g.start)  # u and y of one row share their gaps
    truth_g = _labels(raw.truth)
    if truth_g is not None:
        tt = raw.t if raw.truth_t is None else raw.truth_t
        if not (tt.size == count and y_on and raw.truth_t is None and yc.keep is None):
            labels = truth_g
            truth_g = pl.concat(
                [labels.gather(bw.hold_index(tt, grid, h, a, b)) for a, b in bw.spans(count)],
                rechunk=True,
            )
    states_g = raw.truth_states
    if states_g is not None:
        st = raw.t if raw.states_t is None else raw.states_t
        if not (st.size == count and y_on and raw.states_t is None and yc.keep is None):
            states_g = spill.stack(
                [bw.interp(grid, st, states_g[:, j], spill) for j in range(states_g.shape[1])]
            )
    return Signals(
        source=raw.source,
        fmt=raw.fmt,
        t=grid,
        u=ug,
        y=yg,
        h=h,
        missing=missing,
        gaps=tuple(gaps),
        raw_samples=int(yc.t.size),
        raw_median_dt=yc.median_dt,
        raw_max_dt=yc.max_dt,
        dropped_nonfinite=int(raw.t.size - yc.t.size),
        truth=truth_g,
        truth_states=states_g,
        notes=notes,
        epoch_start_ns=raw.epoch_start_ns,
        gap_limits=limits,
        gap_limit_given=bool(max_gap),
    )


def max_gap_text(sig: Signals) -> str:
    """The gap limit as the config key and its value: `signals.max_gap = 0.064 s`, or the default
    it fell back to (for messages that must say what to change)."""
    if not sig.gap_limits:
        return "signals.max_gap"
    if sig.gap_limit_given:
        return f"signals.max_gap = {sig.gap_limits['y']:.4g} s"
    u, y = sig.gap_limits["u"], sig.gap_limits["y"]
    value = f"{y:.4g} s" if abs(u - y) <= 1e-12 * max(u, y) else f"{u:.4g} s for u, {y:.4g} s for y"
    return (
        f"signals.max_gap = {value} (not set: 4 x the larger of the sample time and the median "
        "interval of each signal)"
    )

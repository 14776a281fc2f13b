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
- the true mode (a label) is held from its last sample; true states are interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import polars as pl

from slpv_cli.errors import LogError
from slpv_cli.types import Gap, RawLog, Signals

F64 = npt.NDArray[np.float64]


def _labels(values: pl.Series | npt.NDArray[np.object_] | None) -> pl.Series | None:
    if values is None or isinstance(values, pl.Series):
        return values
    return pl.Series("truth", np.asarray(values).astype(str), dtype=pl.Utf8)


@dataclass(frozen=True)
class _Clean:
    t: F64
    keep: npt.NDArray[np.intp] | None  # rows kept (None: all)
    median_dt: float
    max_dt: float


def _clean(source: str, what: str, t: F64, v: F64) -> tuple[_Clean, list[str]]:
    """Drop non-finite rows and repeated stamps (keep the last); refuse time going backwards."""
    notes: list[str] = []
    finite = np.isfinite(t) & np.isfinite(v)
    keep: npt.NDArray[np.intp] | None = None
    if not finite.all():
        keep = np.flatnonzero(finite)
        notes.append(
            f"{int((~finite).sum())} {what} samples with a missing or non-finite value "
            "or time were skipped"
        )
        t = t[keep]
    if t.size < 2:
        raise LogError(f"{source}: fewer than 2 usable {what} samples")
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0])
        k = i + 1 if keep is None else int(keep[i + 1])
        raise LogError(
            f"{source}: time goes backwards at {what} sample {k}: t = {float(t[i + 1])!r} s "
            f"after {float(t[i])!r} s ({back.size} such places); sort the log or choose another "
            "time source"
        )
    dup = dt == 0
    if dup.any():
        last = np.flatnonzero(np.concatenate([~dup, [True]]))
        keep = last if keep is None else keep[last]
        notes.append(f"{int(dup.sum())} {what} samples with a repeated time stamp were dropped")
        t = t[last]
        if t.size < 2:
            raise LogError(f"{source}: fewer than 2 distinct {what} time stamps")
        dt = np.diff(t)
    return _Clean(t=t, keep=keep, median_dt=float(np.median(dt)), max_dt=float(dt.max())), notes


def _take(v: F64, c: _Clean) -> F64:
    return v if c.keep is None else v[c.keep]


def _snap(h: float) -> float:
    nice = float(f"{h:.3g}")
    return nice if abs(nice - h) <= 5e-3 * h else h


def _uniform(t: F64, t0: float, h: float, count: int) -> bool:
    """The stamps already lie on the grid t0 + k h (to 1e-6 h): the grid is the log itself."""
    if t.size != count or t[0] != t0:
        return False
    return bool(np.max(np.abs(t - (t0 + np.arange(count) * h))) <= 1e-6 * h)


def _gaps(c: _Clean, grid: F64, limit: float, missing: npt.NDArray[np.bool_]) -> list[Gap]:
    out = []
    dt = np.diff(c.t)
    for i in np.flatnonzero(dt > limit * (1 + 1e-9)).tolist():  # exactly max_gap is no gap
        a, b = float(c.t[i]), float(c.t[i + 1])
        out.append(Gap(a, b))
        lo = int(np.searchsorted(grid, a, side="right"))
        hi = int(np.searchsorted(grid, b, side="left"))
        missing[lo:hi] = True
    return out


def _hold(t: F64, grid: F64, h: float) -> npt.NDArray[np.intp]:
    """Index of the last sample at or before each grid point (the first before the log starts)."""
    return np.clip(np.searchsorted(t, grid + 1e-6 * h, side="right") - 1, 0, t.size - 1)


def to_grid(
    raw: RawLog, sample_time: float | None, max_gap: float | None, u_policy: str = "linear"
) -> Signals:
    yc, notes = _clean(raw.source, "y", raw.t, raw.y)
    notes = list(raw.notes) + notes
    u_t = raw.t if raw.u_t is None else raw.u_t
    uc, unotes = _clean(raw.source, "u", u_t, raw.u)
    notes += unotes
    y = _take(raw.y, yc)
    u = _take(raw.u, uc)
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
    count = int(np.floor((t1 - t0) / h + 1e-9)) + 1
    grid = np.asarray(t0 + np.arange(count) * h, dtype=np.float64)
    y_on = _uniform(yc.t, t0, h, count)
    yg = y if y_on else np.interp(grid, yc.t, y)
    if _uniform(uc.t, t0, h, count):
        ug = u
    elif u_policy == "hold":
        ug = u[_hold(uc.t, grid, h)]
    else:
        ug = np.interp(grid, uc.t, u)
    missing = np.zeros(count, dtype=bool)
    limits = {
        "u": float(max_gap) if max_gap else 4.0 * max(h, uc.median_dt),
        "y": float(max_gap) if max_gap else 4.0 * max(h, yc.median_dt),
    }
    gaps = _gaps(yc, grid, limits["y"], missing)
    gaps += _gaps(uc, grid, limits["u"], missing)
    gaps = sorted(set(gaps), key=lambda g: g.start)  # u and y of one row share their gaps
    truth_g = _labels(raw.truth)
    if truth_g is not None:
        tt = raw.t if raw.truth_t is None else raw.truth_t
        if not (tt.size == count and y_on and raw.truth_t is None and yc.keep is None):
            truth_g = truth_g.gather(_hold(tt, grid, h))
    states_g = raw.truth_states
    if states_g is not None:
        st = raw.t if raw.states_t is None else raw.states_t
        if not (st.size == count and y_on and raw.states_t is None and yc.keep is None):
            states_g = np.column_stack(
                [np.interp(grid, st, states_g[:, j]) for j in range(states_g.shape[1])]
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

"""Put a RawLog on a uniform time grid; find the gaps that must not be bridged.

Policy: u and y are linearly interpolated onto t0 + k h (this absorbs timestamp jitter and single
dropped samples); an interval between two logged samples longer than `max_gap` is a gap: the grid
points inside it are marked missing, and every window that touches them is invalid downstream.
The true mode (a label) is held from the last logged sample.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import polars as pl

from slpv_cli.errors import LogError
from slpv_cli.types import Gap, RawLog, Signals


def _labels(values: pl.Series | npt.NDArray[np.object_] | None) -> pl.Series | None:
    if values is None or isinstance(values, pl.Series):
        return values
    return pl.Series("truth", np.asarray(values).astype(str), dtype=pl.Utf8)


def _uniform(t: npt.NDArray[np.float64], h: float) -> bool:
    """The stamps already lie on t0 + k h (to 1e-6 h): the grid is the log itself."""
    k = np.arange(t.size)
    return bool(np.max(np.abs(t - (t[0] + k * h))) <= 1e-6 * h)


def to_grid(raw: RawLog, sample_time: float | None, max_gap: float | None) -> Signals:
    finite = np.isfinite(raw.t) & np.isfinite(raw.u) & np.isfinite(raw.y)
    dropped = int((~finite).sum())
    all_finite = dropped == 0
    t = raw.t if all_finite else raw.t[finite]
    u = raw.u if all_finite else raw.u[finite]
    y = raw.y if all_finite else raw.y[finite]
    truth = _labels(raw.truth)
    if truth is not None and not all_finite:
        truth = truth.filter(pl.Series(finite))
    states = raw.truth_states
    if states is not None and not all_finite:
        states = states[finite]
    notes: list[str] = []
    if dropped:
        notes.append(f"{dropped} rows with a missing or non-finite time, u or y were skipped")
    if t.size < 2:
        raise LogError(f"{raw.source}: fewer than 2 usable samples")
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0])
        raise LogError(
            f"{raw.source}: time goes backwards at sample {i + 1}: t = {float(t[i + 1])!r} s "
            f"after {float(t[i])!r} s ({back.size} such places); sort the log or choose another "
            "time source"
        )
    dup = dt == 0
    if dup.any():
        keep = np.concatenate([~dup, [True]])  # keep the last of equal stamps
        notes.append(f"{int(dup.sum())} samples with a repeated time stamp were dropped")
        t, u, y = t[keep], u[keep], y[keep]
        truth = truth.filter(pl.Series(keep)) if truth is not None else None
        states = states[keep] if states is not None else None
        dt = np.diff(t)
        if t.size < 2:
            raise LogError(f"{raw.source}: fewer than 2 distinct time stamps")
    median_dt = float(np.median(dt))
    nice = float(f"{median_dt:.3g}")  # jitter and printed stamps blur the nominal rate
    if abs(nice - median_dt) <= 5e-3 * median_dt:
        median_dt = nice
    h = float(sample_time) if sample_time else median_dt
    if not h > 0:
        raise LogError(f"{raw.source}: cannot infer a sample time (median interval {median_dt})")
    limit = float(max_gap) if max_gap else 4.0 * max(h, median_dt)
    count = int(np.floor((t[-1] - t[0]) / h + 1e-9)) + 1
    on_grid = count == t.size and _uniform(t, h)
    grid = t[0] + np.arange(count) * h
    ug = u if on_grid else np.interp(grid, t, u)
    yg = y if on_grid else np.interp(grid, t, y)
    missing = np.zeros(count, dtype=bool)
    gaps: list[Gap] = []
    for i in np.flatnonzero(dt > limit * (1 + 1e-9)).tolist():  # exactly max_gap is no gap
        a, b = float(t[i]), float(t[i + 1])
        gaps.append(Gap(a, b))
        lo = int(np.searchsorted(grid, a, side="right"))
        hi = int(np.searchsorted(grid, b, side="left"))
        missing[lo:hi] = True
    truth_g = truth
    if truth is not None and not on_grid:
        idx = np.clip(np.searchsorted(t, grid + 1e-6 * h, side="right") - 1, 0, t.size - 1)
        truth_g = truth.gather(idx)
    states_g = states
    if states is not None and not on_grid:
        states_g = np.column_stack(
            [np.interp(grid, t, states[:, j]) for j in range(states.shape[1])]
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
        raw_samples=int(t.size),
        raw_median_dt=median_dt,
        raw_max_dt=float(dt.max()),
        dropped_nonfinite=dropped,
        truth=truth_g,
        truth_states=states_g,
        notes=notes,
    )

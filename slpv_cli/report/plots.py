"""Inline-SVG plotting for the HTML report: numpy only, no JavaScript, no external resources.

Long logs stay light because nothing is drawn per sample: time series go through
`minmax_decimate` (the min and the max of every pixel column, so no extreme is lost), categorical
lanes through `categorical_runs` (exact runs, or the majority per column when there are more runs
than columns), spans are merged at pixel resolution and scatters are thinned by `thin_points`.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from slpv_cli.signal.runs import true_runs

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
B8 = npt.NDArray[np.bool_]

# Okabe–Ito (colour-blind safe), without black (kept for data lines); cycled beyond 7 modes
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442")
UNDEFINED = "#BBBBBB"
INK = "#222222"
GRID = "#E4E4E4"
FONT = 'font-family="DejaVu Sans, Segoe UI, Helvetica, Arial, sans-serif"'

_BREAK = -2  # slot marker of a line break in the decimation tables
_NONE = -1  # empty slot


def mode_colour(index: int) -> str:
    """The mode's fixed colour (index into the config's modes); grey for undefined (< 0)."""
    return UNDEFINED if index < 0 else PALETTE[index % len(PALETTE)]


def esc(text: object) -> str:
    return html.escape(str(text), quote=True)


# --------------------------------------------------------------------------- decimation


def _column_starts(t: F64, columns: int, t_range: tuple[float, float] | None) -> I64:
    """First sample index of every non-empty pixel column (t sorted); samples outside the range
    fall into the first or the last column."""
    lo, hi = (float(t[0]), float(t[-1])) if t_range is None else t_range
    if not hi > lo:
        return np.zeros(1, dtype=np.int64)
    edges = lo + (hi - lo) * np.arange(1, columns) / columns
    starts = np.concatenate([[0], np.searchsorted(t, edges, side="left")]).astype(np.int64)
    return np.asarray(np.unique(starts[starts < t.size]), dtype=np.int64)


def _group_arg(v: F64, starts: I64, extreme: F64) -> I64:
    """Index of the first sample of each contiguous group equal to the group's `extreme`
    (-1 when there is none, e.g. a group of NaN)."""
    lengths = np.diff(np.append(starts, v.size))
    hit = np.flatnonzero(v == np.repeat(extreme, lengths))
    out = np.full(starts.size, _NONE, dtype=np.int64)
    if hit.size:
        g = np.searchsorted(starts, hit, side="right") - 1
        first = np.concatenate([[True], g[1:] != g[:-1]])
        out[g[first]] = hit[first]
    return out


def _finish(slots: I64) -> I64:
    """The sample indices of the slot table in order, with single breaks between runs."""
    flat = slots.ravel()
    flat = flat[flat != _NONE]
    brk = flat == _BREAK
    flat = flat[~(brk & np.concatenate([[True], brk[:-1]]))]  # no leading or doubled breaks
    if flat.size and flat[-1] == _BREAK:
        flat = flat[:-1]
    return np.asarray(flat, dtype=np.int64)


def minmax_decimate(
    t: npt.ArrayLike,
    v: npt.ArrayLike,
    columns: int,
    t_range: tuple[float, float] | None = None,
) -> tuple[F64, F64]:
    """Decimate a time series for drawing while keeping its extremes.

    The time range (default t[0] … t[-1]; `t` sorted) is cut into `columns` equal pixel columns;
    each run of finite samples inside a column is replaced by its minimum and its maximum, in
    time order (one point when they coincide). A non-finite sample breaks the line: the output
    holds a NaN (in both arrays) where the polyline must be lifted. Output length
    ≤ 2 × columns + 3 × breaks. When the data flip between finite and NaN more often than there
    are columns, each column keeps its finite min and max and a column holding any NaN starts
    after a break (output ≤ 3 × columns).
    """
    tt = np.ascontiguousarray(t, dtype=np.float64)
    vv = np.ascontiguousarray(v, dtype=np.float64)  # a column of θ̂ is strided
    if tt.shape != vv.shape or tt.ndim != 1:
        raise ValueError("minmax_decimate: t and v must be 1-D arrays of the same length")
    if columns < 1:
        raise ValueError("minmax_decimate: columns must be ≥ 1")
    if tt.size == 0:
        return np.empty(0), np.empty(0)
    slots, _ = _slots(tt, vv, columns, t_range, None)
    return _gather(_finish(slots), tt, vv)


def _gather(idx: I64, t: F64, v: F64) -> tuple[F64, F64]:
    """The decimation's points: (t, v) of the sample indices, NaN at the breaks."""
    real = idx >= 0
    safe = np.where(real, idx, 0)
    return np.where(real, t[safe], np.nan), np.where(real, v[safe], np.nan)


def _slots(
    tt: F64, vv: F64, columns: int, t_range: tuple[float, float] | None, flicker: bool | None
) -> tuple[I64, I64]:
    """`minmax_decimate`'s slot table (sample indices, _BREAK, _NONE) and, per slot, the sample
    where a break's group (or, flickering, its column) starts. `flicker`: the pathological
    branch (None: when the data flip between finite and NaN more often than there are columns)."""
    bad = ~np.isfinite(vv)
    vf = vv  # only finite groups are read (a group holding ±inf counts as a break)
    cols = _column_starts(tt, columns, t_range)
    flips = np.flatnonzero(bad[1:] != bad[:-1]) + 1
    if not (flips.size > columns if flicker is None else flicker):
        # groups homogeneous in finiteness: columns cut further at every finite/NaN change
        starts = np.union1d(cols, flips).astype(np.int64)
        gbad = bad[starts]
        gmin = np.minimum.reduceat(vf, starts)
        gmax = np.maximum.reduceat(vf, starts)
        amin = _group_arg(vf, starts, gmin)
        amax = _group_arg(vf, starts, gmax)
        slots = np.full((starts.size, 2), _NONE, dtype=np.int64)
        fin = ~gbad
        first = np.minimum(amin, amax)
        second = np.maximum(amin, amax)
        slots[fin, 0] = first[fin]
        two = fin & (second != first)
        slots[two, 1] = second[two]
        slots[gbad, 0] = _BREAK
        where = np.repeat(starts, 2).reshape(-1, 2)
    else:
        # pathological flicker: per column, finite min and max, a break before a column with NaN
        if np.isinf(vv).any():
            vf = np.where(bad, np.nan, vv)
        cmin = np.fmin.reduceat(vf, cols)
        cmax = np.fmax.reduceat(vf, cols)
        amin = _group_arg(vf, cols, cmin)
        amax = _group_arg(vf, cols, cmax)
        anybad = np.add.reduceat(bad.astype(np.int64), cols) > 0
        slots = np.full((cols.size, 3), _NONE, dtype=np.int64)
        slots[anybad, 0] = _BREAK
        ok = amin >= 0
        first = np.minimum(amin, amax)
        second = np.maximum(amin, amax)
        slots[ok, 1] = first[ok]
        two = ok & (second != first)
        slots[two, 2] = second[two]
        where = np.repeat(cols, 3).reshape(-1, 3)
    return slots, where


def minmax_decimate_blocks(
    t: F64,
    values: Callable[[slice], F64],
    columns: int,
    t_range: tuple[float, float] | None = None,
    block: int = 1 << 18,
    after_block: Callable[[], None] | None = None,
) -> tuple[F64, F64]:
    """`minmax_decimate(t, v)` where `values(slice)` gives v block by block (e.g. a column of a
    spilled θ̂, with NaN where a mask says): the same points, a block's memory.

    Each block is decimated on the whole range's columns (the branch fixed for the whole
    series); the blocks' points, their breaks placed at their groups' first samples, are
    decimated once more: the min and max of a column's run are those of its parts' extremes,
    first occurrences kept."""
    n = int(t.size)
    if n <= block:
        return minmax_decimate(t, values(slice(0, n)), columns, t_range)
    rng = (float(t[0]), float(t[-1])) if t_range is None else t_range
    flips, last_bad = 0, None
    for k0 in range(0, n, block):  # blocks of the series, not samples
        bad = ~np.isfinite(values(slice(k0, k0 + block)))
        flips += int(np.count_nonzero(bad[1:] != bad[:-1]))
        flips += int(last_bad is not None and last_bad != bad[0])
        last_bad = bool(bad[-1])
        if after_block is not None:
            after_block()
    flicker = flips > columns
    picks, marks = [], []
    for k0 in range(0, n, block):  # blocks of the series, not samples
        k = slice(k0, min(n, k0 + block))
        slots, where = _slots(
            np.ascontiguousarray(t[k], dtype=np.float64),
            np.ascontiguousarray(values(k), dtype=np.float64),
            columns,
            rng,
            flicker,
        )
        used = slots != _NONE
        pick = slots[used]
        picks.append(np.where(pick >= 0, pick + k0, pick))
        marks.append(where[used] + k0)
        if after_block is not None:
            after_block()
    pick, mark = np.concatenate(picks), np.concatenate(marks)
    real = pick >= 0
    at = np.where(real, pick, mark)  # a point's sample: itself, or its break group's first
    order = np.argsort(at, kind="stable")
    tp = np.empty(at.size, dtype=np.float64)
    tp[order] = take_sorted(t, at[order], block, after_block)  # not t[at]: see take_sorted
    vp = np.full(pick.size, np.nan)
    vp[real] = _values_at(values, pick[real], block, after_block)
    slots, _ = _slots(tp, vp, columns, rng, flicker)
    return _gather(_finish(slots), tp, vp)  # a real point's (t, v) are its sample's


def _values_at(
    values: Callable[[slice], F64],
    at: I64,
    block: int,
    after_block: Callable[[], None] | None = None,
    dtype: npt.DTypeLike = np.float64,
) -> np.ndarray:
    """values at the sorted sample indices `at`, read block by block (`after_block()` after
    each)."""
    out = np.empty(at.size, dtype=dtype)
    if at.size == 0:
        return out
    edges = np.searchsorted(at, np.arange(0, int(at[-1]) + block + 1, block))
    for j in range(edges.size - 1):  # blocks of the series, not samples
        a, b = int(edges[j]), int(edges[j + 1])
        if b > a:
            out[a:b] = values(slice(j * block, (j + 1) * block))[at[a:b] - j * block]
            if after_block is not None:
                after_block()
    return out


def take_sorted(
    arr: np.ndarray, at: I64, block: int = 1 << 18, after_block: Callable[[], None] | None = None
) -> np.ndarray:
    """arr[at] for sorted indices `at`, gathered block by block (`after_block()` after each):
    each scattered read of a spilled array maps ≈ 64 kB of its pages (the kernel's
    fault-around), so 5,000 points of an 8-hour θ̂ read at once held 540 MB."""
    return _values_at(lambda k: arr[k], at, block, after_block, arr.dtype)


def thin_points(index: I64, x: F64, y: F64, max_points: int = 5000) -> I64:
    """At most ~max_points of the sample indices `index` (where x, y are finite): a uniform
    stride plus the extreme points of x and y, sorted."""
    if index.size <= max_points:
        return index
    stride = math.ceil(index.size / max_points)
    keep = [index[::stride]]
    for arr in (x, y):
        vals = arr[index]
        keep.append(index[[int(np.argmin(vals)), int(np.argmax(vals))]])
    return np.asarray(np.unique(np.concatenate(keep)), dtype=np.int64)


def thin_points_blocks(
    x: F64,
    y: F64,
    max_points: int = 5000,
    block: int = 1 << 18,
    after_block: Callable[[], None] | None = None,
) -> tuple[I64, int]:
    """`thin_points` of the samples where x and y are both finite, x and y read block by block
    (no log-long index array): the same indices, and how many samples were finite."""
    n = int(x.size)
    counts = []
    for k0 in range(0, n, block):  # blocks of the series, not samples
        k = slice(k0, k0 + block)
        counts.append(int(np.count_nonzero(np.isfinite(x[k]) & np.isfinite(y[k]))))
        if after_block is not None:
            after_block()
    total = sum(counts)
    stride = 1 if total <= max_points else math.ceil(total / max_points)
    keep: list[I64] = []
    best: list[tuple[float, int] | None] = [None] * 4  # min x, max x, min y, max y
    seen = 0
    for j, k0 in enumerate(range(0, n, block)):  # blocks of the series, not samples
        k = slice(k0, k0 + block)
        xb, yb = np.asarray(x[k], dtype=np.float64), np.asarray(y[k], dtype=np.float64)
        ok = np.flatnonzero(np.isfinite(xb) & np.isfinite(yb))
        keep.append(ok[(-seen) % stride :: stride] + k0)  # every stride-th finite sample
        seen += counts[j]
        if stride > 1 and ok.size:
            for slot, (vals, largest) in enumerate(
                ((xb, False), (xb, True), (yb, False), (yb, True))
            ):
                v = vals[ok]
                i = int(np.argmax(v) if largest else np.argmin(v))
                cur = best[slot]
                better = cur is None or (v[i] > cur[0] if largest else v[i] < cur[0])
                if better:
                    best[slot] = (float(v[i]), int(ok[i]) + k0)
        if after_block is not None:
            after_block()
    keep.append(np.array([b[1] for b in best if b is not None], dtype=np.int64))
    return np.asarray(np.unique(np.concatenate(keep)), dtype=np.int64), total


def categorical_runs(
    t: F64, codes: npt.NDArray[np.integer], t_end: float, columns: int
) -> tuple[F64, F64, I64]:
    """Runs of equal codes as (start, end, code) arrays in time units: exact when there are at
    most `columns` runs, else the majority code of every pixel column, merged."""
    c = np.asarray(codes)  # its own integer type: an int64 copy is 230 MB on an 8-hour log
    n = c.size
    if n == 0:
        return np.empty(0), np.empty(0), np.empty(0, dtype=np.int64)
    change = np.flatnonzero(c[1:] != c[:-1]) + 1
    if change.size + 1 > columns:
        c = c.astype(np.int64)
        cols = _column_starts(t, columns, (float(t[0]), t_end))
        lengths = np.diff(np.append(cols, n))
        gid = np.repeat(np.arange(cols.size, dtype=np.int64), lengths)
        lo = int(c.min())
        k = int(c.max()) - lo + 1
        counts = np.bincount(gid * k + (c - lo), minlength=cols.size * k).reshape(cols.size, k)
        major = counts.argmax(axis=1) + lo
        keep = np.concatenate([[True], major[1:] != major[:-1]])
        starts_i = cols[keep]
        vals = major[keep]
    else:
        starts_i = np.concatenate([[0], change]).astype(np.int64)
        vals = c[starts_i]
    t_start = t[starts_i]
    t_stop = np.append(t_start[1:], t_end)
    return t_start, t_stop, np.asarray(vals, dtype=np.int64)


def mask_spans(t: F64, mask: B8, t_end: float) -> tuple[F64, F64]:
    """Runs of True in `mask` as (start, end) arrays (an end past the last sample is t_end)."""
    if not mask.any():
        return np.empty(0), np.empty(0)
    a, b = true_runs(mask)
    ends = np.where(b < t.size, t[np.minimum(b, t.size - 1)], t_end)
    return t[a], ends


# --------------------------------------------------------------------------- axes and ticks


def nice_step(span: float, target: int) -> float:
    raw = span / max(target, 1)
    if not raw > 0 or not math.isfinite(raw):
        return 1.0
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if raw <= m * mag * (1 + 1e-9):
            return m * mag
    return 10.0 * mag


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    step = nice_step(hi - lo, target)
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return [k * step for k in range(first, last + 1)]


def log_ticks(lo: float, hi: float) -> list[float]:
    """Decades in [lo, hi] (thinned to ≤ 8); 1-2-5 steps when fewer than 3 decades fit."""
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    inside = lo * (1 - 1e-9), hi * (1 + 1e-9)
    ticks = [10.0**k for k in range(a, b + 1) if inside[0] <= 10.0**k <= inside[1]]
    if len(ticks) < 3:
        ticks = [
            m * 10.0**k
            for k in range(a, b + 1)
            for m in (1.0, 2.0, 5.0)
            if inside[0] <= m * 10.0**k <= inside[1]
        ]
    step = max(1, math.ceil(len(ticks) / 8))
    return ticks[::step]


def fmt_tick(v: float, step: float) -> str:
    if v == 0:
        return "0"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        text = f"{v:.3g}"
    else:
        decimals = max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0
        if step > 0 and round(step / 10.0 ** math.floor(math.log10(step)), 6) == 2.5:
            decimals += 1
        text = f"{v:.{decimals}f}"
    return text.replace("-", "\u2212")


def fmt_log_tick(v: float) -> str:
    k = math.log10(v)
    if abs(k - round(k)) < 1e-9:
        e = round(k)
        if -3 <= e <= 4:
            return f"{10.0**e:g}"
        return "10" + str(e).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
    return f"{v:.3g}"


def pad_range(lo: float, hi: float, frac: float = 0.05) -> tuple[float, float]:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return 0.0, 1.0
    if hi <= lo:
        w = abs(lo) * 0.1 or 1.0
        return lo - w, hi + w
    w = (hi - lo) * frac
    return lo - w, hi + w


@dataclass(frozen=True)
class Frame:
    """A plot area: data ranges and its place in the SVG (user units)."""

    left: float
    top: float
    width: float
    height: float
    x0: float
    x1: float
    y0: float
    y1: float
    log_y: bool = False

    @property
    def bottom(self) -> float:
        return self.top + self.height

    @property
    def right(self) -> float:
        return self.left + self.width

    def sx(self, x: F64) -> F64:
        span = (self.x1 - self.x0) or 1.0
        return np.asarray(self.left + (x - self.x0) / span * self.width, dtype=np.float64)

    def sy(self, y: F64) -> F64:
        if self.log_y:
            with np.errstate(divide="ignore", invalid="ignore"):
                ly = np.log10(np.where(y > 0, y, np.nan))
            a, b = math.log10(self.y0), math.log10(self.y1)
        else:
            ly, a, b = y, self.y0, self.y1
        span = (b - a) or 1.0
        return np.asarray(self.bottom - (ly - a) / span * self.height, dtype=np.float64)

    def px(self, x: float) -> float:
        return float(self.sx(np.array([x]))[0])

    def py(self, y: float) -> float:
        return float(self.sy(np.array([y]))[0])


def _f(x: float) -> str:
    return f"{x:.1f}"


@dataclass
class Svg:
    """An SVG document built from parts; `ident` keeps clip-path ids unique in the page."""

    width: float
    height: float
    ident: str
    title: str
    parts: list[str] = field(default_factory=list)
    _clips: int = 0

    def add(self, *parts: str) -> None:
        self.parts.extend(parts)

    def clip(self, fr: Frame) -> str:
        self._clips += 1
        cid = f"{self.ident}-c{self._clips}"
        self.add(
            f'<clipPath id="{cid}"><rect x="{_f(fr.left)}" y="{_f(fr.top)}" '
            f'width="{_f(fr.width)}" height="{_f(fr.height)}"/></clipPath>'
        )
        return cid

    def render(self) -> str:
        head = (
            f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {_f(self.width)} '
            f'{_f(self.height)}" width="100%" role="img" aria-labelledby="{self.ident}-t" '
            f'{FONT} font-size="12" style="max-width:{self.width:.0f}px">'
            f'<title id="{self.ident}-t">{esc(self.title)}</title>'
        )
        return head + "".join(self.parts) + "</svg>"


def text(
    x: float,
    y: float,
    content: str,
    anchor: str = "start",
    size: float = 12,
    colour: str = INK,
    extra: str = "",
) -> str:
    return (
        f'<text x="{_f(x)}" y="{_f(y)}" text-anchor="{anchor}" font-size="{size:g}" '
        f'fill="{colour}"{extra}>{esc(content)}</text>'
    )


def axes(
    svg: Svg,
    fr: Frame,
    ylabel: str,
    xlabel: str | None = None,
    x_ticks: bool = True,
    y_ticks: bool = True,
) -> None:
    """Grid, frame, ticks and labels of a frame (x ticks labelled only with an xlabel)."""
    out: list[str] = []
    xt = nice_ticks(fr.x0, fr.x1, max(3, int(fr.width / 90)))
    xstep = xt[1] - xt[0] if len(xt) > 1 else 1.0
    grid: list[str] = []
    for v in xt:
        x = fr.px(v)
        grid.append(f"M{_f(x)} {_f(fr.top)}V{_f(fr.bottom)}")
    ylab: list[str] = []
    if y_ticks:
        if fr.log_y:
            yt = log_ticks(fr.y0, fr.y1)
            labels = [fmt_log_tick(v) for v in yt]
        else:
            yt = nice_ticks(fr.y0, fr.y1, max(2, int(fr.height / 28)))
            ystep = yt[1] - yt[0] if len(yt) > 1 else 1.0
            labels = [fmt_tick(v, ystep) for v in yt]
        for v, lab in zip(yt, labels, strict=True):
            y = fr.py(v)
            grid.append(f"M{_f(fr.left)} {_f(y)}H{_f(fr.right)}")
            ylab.append(text(fr.left - 6, y + 4, lab, "end", 11))
            ylab.append(f'<path d="M{_f(fr.left - 4)} {_f(y)}H{_f(fr.left)}" stroke="{INK}"/>')
    out.append(f'<path d="{"".join(grid)}" stroke="{GRID}" stroke-width="1" fill="none"/>')
    out += ylab
    if x_ticks:
        for v in xt:
            x = fr.px(v)
            out.append(f'<path d="M{_f(x)} {_f(fr.bottom)}v4" stroke="{INK}"/>')
            if xlabel is not None:
                out.append(text(x, fr.bottom + 16, fmt_tick(v, xstep), "middle", 11))
    out.append(
        f'<rect x="{_f(fr.left)}" y="{_f(fr.top)}" width="{_f(fr.width)}" '
        f'height="{_f(fr.height)}" fill="none" stroke="#888888"/>'
    )
    if xlabel is not None:
        out.append(text(fr.left + fr.width / 2, fr.bottom + 32, xlabel, "middle", 12))
    cy = fr.top + fr.height / 2
    out.append(
        text(
            fr.left - 52,
            cy,
            ylabel,
            "middle",
            12,
            extra=f' transform="rotate(-90 {_f(fr.left - 52)} {_f(cy)})"',
        )
    )
    svg.add(*out)


def line_path(
    fr: Frame,
    t: F64,
    v: F64,
    colour: str,
    width: float = 1.0,
    clip: str | None = None,
    dash: str | None = None,
    opacity: float = 1.0,
) -> str:
    """A polyline through (t, v), lifted at NaN; expects an already decimated series."""
    if t.size == 0:
        return ""
    x = fr.sx(t)
    y = fr.sy(v)
    brk = ~(np.isfinite(x) & np.isfinite(y))
    pts = [f"{a:.1f} {b:.1f}" for a, b in zip(x.tolist(), y.tolist(), strict=True)]
    runs: list[str] = []
    cut = np.flatnonzero(brk).tolist()
    lo = 0
    for hi in [*cut, len(pts)]:
        if hi > lo:
            run = pts[lo:hi]
            runs.append("M" + run[0] + ("L" + " ".join(run[1:]) if len(run) > 1 else "h0"))
        lo = hi + 1
    if not runs:
        return ""
    attrs = f' stroke-dasharray="{dash}"' if dash else ""
    if clip:
        attrs += f' clip-path="url(#{clip})"'
    if opacity < 1:
        attrs += f' stroke-opacity="{opacity:g}"'
    return (
        f'<path d="{"".join(runs)}" fill="none" stroke="{colour}" stroke-width="{width:g}" '
        f'stroke-linejoin="round" stroke-linecap="round"{attrs}/>'
    )


def dots_path(fr: Frame, x: F64, y: F64, colour: str, size: float = 3.0, clip: str = "") -> str:
    """A scatter as one path of zero-length round-capped strokes (a few bytes per point)."""
    if x.size == 0:
        return ""
    px = fr.sx(x)
    py = fr.sy(y)
    d = "".join(f"M{a:.1f} {b:.1f}h0" for a, b in zip(px.tolist(), py.tolist(), strict=True))
    c = f' clip-path="url(#{clip})"' if clip else ""
    return (
        f'<path d="{d}" fill="none" stroke="{colour}" stroke-width="{size:g}" '
        f'stroke-linecap="round" stroke-opacity="0.75"{c}/>'
    )


def span_rects(
    fr: Frame,
    starts: F64 | Sequence[float],
    ends: F64 | Sequence[float],
    top: float,
    height: float,
    fill: str,
    opacity: float = 1.0,
    min_px: float = 1.0,
    extra: str = "",
) -> str:
    """Time spans as rectangles between `top` and `top + height`, merged at pixel resolution
    (each at least `min_px` wide, so a one-sample span stays visible)."""
    a = np.asarray(starts, dtype=np.float64)
    b = np.asarray(ends, dtype=np.float64)
    if a.size == 0:
        return ""
    xa = np.clip(fr.sx(a), fr.left, fr.right)
    xb = np.clip(fr.sx(b), fr.left, fr.right)
    xb = np.maximum(xb, np.minimum(xa + min_px, fr.right))
    order = np.argsort(xa, kind="stable")
    xa, xb = xa[order], xb[order]
    reach = np.maximum.accumulate(xb)
    new = np.concatenate([[True], xa[1:] > reach[:-1] + 0.05])
    ma = xa[new]
    mb = np.maximum.reduceat(xb, np.flatnonzero(new))
    d = "".join(
        f"M{p:.1f} {top:.1f}H{q:.1f}v{height:.1f}H{p:.1f}z"
        for p, q in zip(ma.tolist(), mb.tolist(), strict=True)
    )
    op = f' fill-opacity="{opacity:g}"' if opacity < 1 else ""
    return f'<path d="{d}" fill="{fill}"{op} stroke="none"{extra}/>'


def band_rect(
    fr: Frame, lo: float, hi: float, fill: str, opacity: float, clip: str, stroke: str = ""
) -> str:
    """A horizontal band [lo, hi] in data units across the whole frame."""
    ya, yb = fr.py(hi), fr.py(lo)
    s = f' stroke="{stroke}" stroke-width="0.8"' if stroke else ""
    return (
        f'<rect x="{_f(fr.left)}" y="{_f(ya)}" width="{_f(fr.width)}" height="{_f(yb - ya)}" '
        f'fill="{fill}" fill-opacity="{opacity:g}"{s} clip-path="url(#{clip})"/>'
    )


@dataclass(frozen=True)
class LegendItem:
    label: str
    colour: str
    kind: str = "line"  # line | dash | rect | dot | hatch
    opacity: float = 1.0


def legend(svg: Svg, items: Sequence[LegendItem], x: float, y: float, max_x: float) -> float:
    """One row (wrapping) of legend swatches starting at (x, y); returns the next free y."""
    cx, cy = x, y
    for it in items:
        w = 28 + 6.8 * len(it.label) + 14
        if cx + w > max_x and cx > x:
            cx, cy = x, cy + 18
        if it.kind in ("line", "dash"):
            dash = ' stroke-dasharray="5 3"' if it.kind == "dash" else ""
            svg.add(
                f'<path d="M{_f(cx)} {_f(cy - 4)}h22" stroke="{it.colour}" stroke-width="2"{dash}/>'
            )
        elif it.kind == "dot":
            svg.add(
                f'<path d="M{_f(cx + 11)} {_f(cy - 4)}h0" stroke="{it.colour}" '
                f'stroke-width="6" stroke-linecap="round"/>'
            )
        elif it.kind == "hatch":
            svg.add(
                f'<rect x="{_f(cx)}" y="{_f(cy - 10)}" width="22" height="12" fill="none" '
                f'stroke="{it.colour}" stroke-dasharray="3 2"/>'
            )
        else:
            svg.add(
                f'<rect x="{_f(cx)}" y="{_f(cy - 10)}" width="22" height="12" '
                f'fill="{it.colour}" fill-opacity="{it.opacity:g}" stroke="#888888" '
                f'stroke-width="0.5"/>'
            )
        svg.add(text(cx + 28, cy, it.label, "start", 11.5))
        cx += w
    return cy + 18

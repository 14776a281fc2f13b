"""`DIR/report.html`: one self-contained HTML page (inline CSS and SVG, no script, no network).

Every number in the tables comes from the summary dict that goes to summary.json; the plots draw
the Analysis arrays, decimated to the pixel (see `plots`), so a 1-hour log stays a light page.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

from slpv_cli.analysis import Analysis
from slpv_cli.report import plots
from slpv_cli.report.plots import F64, I64, Frame, LegendItem, Svg, esc
from slpv_cli.types import Candidate

WIDTH = 1100.0
LEFT = 84.0
RIGHT = 22.0
PLOT_W = WIDTH - LEFT - RIGHT
COLUMNS = 1000  # pixel columns of a time-series plot (min and max kept in each)
MAX_POINTS = 5000  # parameter-plane scatter
MAX_SEGMENT_ROWS = 200
TRUE_COLOUR = "#E69F00"
EST_COLOUR = "#0072B2"
STATUS_COLOUR = "#444444"
GAP_FILL = "#C8C8C8"
INK_LIGHT = "#7A7A7A"

_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_SUB = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")

CSS = """
:root { color-scheme: light; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", Arial,
  sans-serif; color: #222; background: #fff; max-width: 1140px; margin: 0 auto;
  padding: 14px 22px 48px; }
h1 { font-size: 1.55em; margin: .3em 0 .1em; }
h2 { font-size: 1.22em; margin: 1.7em 0 .5em; padding-bottom: .15em;
  border-bottom: 1px solid #d8d8d8; }
h3 { font-size: 1.02em; margin: 1.1em 0 .3em; }
p { margin: .4em 0; max-width: 1000px; }
.sub { color: #555; margin: 0 0 .8em; }
nav { font-size: 13.5px; margin: .6em 0 1em; }
nav a { margin-right: .9em; color: #0060a0; text-decoration: none; }
.cards { display: grid; grid-template-columns: repeat(auto-fill, minmax(165px, 1fr));
  gap: 8px; margin: .6em 0 1em; }
.card { border: 1px solid #d8d8d8; border-radius: 6px; padding: 6px 10px; }
.card span { color: #555; font-size: 12.5px; }
.card b { display: block; font-size: 1.22em; font-weight: 600; }
table { border-collapse: collapse; font-size: 13.5px; margin: .3em 0 1em; }
th, td { border-bottom: 1px solid #e4e4e4; padding: 3px 10px 3px 0; text-align: left;
  vertical-align: top; }
th { font-weight: 600; color: #333; border-bottom-color: #bbb; }
td.n, th.n { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap;
  padding-left: 10px; }
table.kv th { font-weight: 500; color: #444; white-space: nowrap; padding-right: 18px;
  border-bottom-color: #e4e4e4; }
.sw { display: inline-block; width: .85em; height: .85em; border-radius: 2px;
  vertical-align: -1px; margin-right: .35em; border: 1px solid rgba(0,0,0,.3); }
.warn { background: #fff5dc; border-left: 4px solid #E69F00; padding: 5px 10px;
  margin: .3em 0; max-width: 1000px; }
.ok { color: #2a6b2a; }
.note { color: #555; font-size: 13.5px; }
figure { margin: .8em 0 1.6em; }
figcaption { font-size: 13.5px; color: #333; max-width: 1040px; margin-top: .3em; }
svg { display: block; height: auto; }
code { font-family: "DejaVu Sans Mono", Consolas, Menlo, monospace; font-size: .9em;
  background: #f3f3f3; padding: 0 .25em; border-radius: 3px; }
ul { margin: .3em 0; }
.cols { display: flex; flex-wrap: wrap; gap: 0 36px; }
@media print {
  @page { size: A4; margin: 12mm; }
  body { max-width: none; padding: 0; font-size: 10pt; }
  nav { display: none; }
  figure, .cards, table.kv, .card, .warn { break-inside: avoid; page-break-inside: avoid; }
  h2, h3 { break-after: avoid; page-break-after: avoid; }
  tr { break-inside: avoid; page-break-inside: avoid; }
  svg { max-width: 100% !important; }
  a { color: inherit; text-decoration: none; }
}
"""


# --------------------------------------------------------------------------- formatting


def num(x: Any, fmt: str = ".6g") -> str:
    """A number as shown in the tables (HTML-escaped; '—' for null)."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return esc(format(x, fmt))
    return esc(x)


def td(x: Any, fmt: str = ".6g") -> str:
    """A numeric cell; the exact value of summary.json is in its tooltip."""
    if isinstance(x, float):
        return f'<td class="n" title="{esc(repr(x))}">{num(x, fmt)}</td>'
    return f'<td class="n">{num(x, fmt)}</td>'


def count(k: int) -> str:
    """An integer with thin-space thousands separators (captions and cards)."""
    return f"{k:,}".replace(",", "\u2009")


def pct(x: Any, digits: int = 2) -> str:
    return "—" if x is None else f"{100 * float(x):.{digits}f} %"


def swatch(index: int) -> str:
    return f'<span class="sw" style="background:{plots.mode_colour(index)}"></span>'


def vec(xs: Sequence[Any], fmt: str = ".6g") -> str:
    return "[" + ", ".join(num(v, fmt) for v in xs) + "]"


def sup(k: int) -> str:
    return str(k).translate(_SUP)


def sub(k: int) -> str:
    return str(k).translate(_SUB)


def param_unit(name: str, n: int) -> str:
    """a_i multiplies y^(i) in y^(n): s^-(n-i); b_j multiplies u^(j): (y/u)·s^-(n-j)."""
    k = n - int(name[1:])
    per = "s⁻" + sup(k)
    return per if name[0] == "a" else f"y/u·{per}"


def deriv_label(k: int) -> str:
    return ["y", "y′", "y″", "y‴"][k] if k < 4 else f"y⁽{k}⁾"


def deriv_unit(k: int) -> str:
    return "y" if k == 0 else ("y/s" if k == 1 else f"y/s{sup(k)}")


def _kv(rows: Sequence[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return f'<table class="kv">{body}</table>'


def _text_colour(hex_colour: str) -> str:
    r, g, b = (int(hex_colour[i : i + 2], 16) for i in (1, 3, 5))
    return "#000000" if 0.299 * r + 0.587 * g + 0.114 * b > 140 else "#FFFFFF"


# --------------------------------------------------------------------------- shared context


class _Ctx:
    """What the figures share: time axis, names, boxes, the true mode per sample."""

    def __init__(self, a: Analysis, s: dict[str, Any]) -> None:
        self.a = a
        self.s = s
        sig = a.signals
        self.t: F64 = sig.t
        self.h = float(sig.h)
        self.t0 = float(sig.t[0])
        self.t1 = float(sig.t[-1]) + self.h
        self.names = a.mode_names
        self.params = list(a.config.names)
        self.n = a.config.n
        self.delta = float(s["delta"])
        self.lo = np.array([[m["box"][p][0] for p in self.params] for m in s["modes"]])
        self.hi = np.array([[m["box"][p][1] for p in self.params] for m in s["modes"]])
        self.truth: I64 | None = None
        if sig.truth is not None:
            lookup = {nm: k for k, nm in enumerate(self.names)}
            self.truth = (
                sig.truth.replace_strict(lookup, default=-1, return_dtype=pl.Int64)
                .fill_null(-1)
                .to_numpy()
            )
        self.gaps = (
            np.array([g.start for g in sig.gaps], dtype=np.float64),
            np.array([g.end for g in sig.gaps], dtype=np.float64),
        )
        self.untrusted = (
            np.array([u[0] for u in a.untrusted_spans], dtype=np.float64),
            np.array([u[1] for u in a.untrusted_spans], dtype=np.float64),
        )

    def frame(self, top: float, height: float, y0: float, y1: float, log_y: bool = False) -> Frame:
        return Frame(LEFT, top, PLOT_W, height, self.t0, self.t1, y0, y1, log_y)

    def decimate(self, v: F64) -> tuple[F64, F64]:
        return plots.minmax_decimate(self.t, v, COLUMNS, (self.t0, self.t1))

    def legend_y(self, svg: Svg, items: Sequence[LegendItem], y: float = 18.0) -> float:
        return plots.legend(svg, items, LEFT, y, WIDTH - RIGHT)

    def truth_background(self, svg: Svg, fr: Frame, opacity: float = 0.07) -> None:
        """The true mode as a light background and a solid strip along the top."""
        if self.truth is None:
            return
        a, b, c = plots.categorical_runs(self.t, self.truth, self.t1, COLUMNS)
        for k in np.unique(c):
            if k < 0:
                continue
            sel = c == k
            col = plots.mode_colour(int(k))
            svg.add(plots.span_rects(fr, a[sel], b[sel], fr.top, fr.height, col, opacity, 0.0))
            svg.add(plots.span_rects(fr, a[sel], b[sel], fr.top, 5.0, col, 1.0, 0.0))


def _range(
    values: Sequence[F64], must: Sequence[float] = (), q: float = 0.002
) -> tuple[float, float, bool]:
    """An axis range holding `must` and the bulk of the (decimated) values; True if clipped."""
    finite = [v[np.isfinite(v)] for v in values]
    allv = np.concatenate(finite) if finite else np.empty(0)
    lo = min(must) if must else math.inf
    hi = max(must) if must else -math.inf
    clipped = False
    if allv.size:
        qlo, qhi = np.quantile(allv, [q, 1 - q])
        full_lo, full_hi = float(allv.min()), float(allv.max())
        span = max(float(qhi - qlo), hi - lo if must else 0.0, 1e-12)
        # keep the full range unless a few outliers would squash the plot
        use_lo = full_lo if full_lo >= qlo - 0.5 * span else float(qlo)
        use_hi = full_hi if full_hi <= qhi + 0.5 * span else float(qhi)
        clipped = use_lo > full_lo or use_hi < full_hi
        lo, hi = min(lo, use_lo), max(hi, use_hi)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = 0.0, 1.0
    a, b = plots.pad_range(lo, hi, 0.04)
    return a, b, clipped


# --------------------------------------------------------------------------- figures


def fig_signals(c: _Ctx) -> tuple[str, str]:
    sig = c.a.signals
    ph = 120.0
    svg = Svg(WIDTH, 44 + 2 * ph + 14 + 46, "f-sig", "input u and output y over time")
    items = [LegendItem("u (log, on the grid)", INK_LIGHT), LegendItem("y (log)", plots.INK)]
    if sig.gaps:
        items.append(LegendItem("gap (not bridged)", GAP_FILL, "rect"))
    top = c.legend_y(svg, items) + 4
    for k, (v, name, colour) in enumerate(((sig.u, "u", INK_LIGHT), (sig.y, "y", plots.INK))):
        tt, vv = c.decimate(np.where(sig.missing, np.nan, v))
        y0, y1, _ = _range([vv])
        fr = c.frame(top + k * (ph + 14), ph, y0, y1)
        clip = svg.clip(fr)
        svg.add(plots.span_rects(fr, *c.gaps, fr.top, fr.height, GAP_FILL, 0.8))
        plots.axes(svg, fr, f"{name} [log units]", "time [s]" if k == 1 else None)
        svg.add(plots.line_path(fr, tt, vv, colour, 0.9, clip))
    cap = (
        "<b>The log.</b> u and y on the uniform grid (h = "
        f"{num(c.s['log']['sample_time'])} s), min and max per pixel column; gaps are shaded "
        "and never bridged."
    )
    return svg.render(), cap


def fig_theta(c: _Ctx) -> tuple[str, str]:
    a = c.a
    r = len(c.params)
    ph = float(min(150, max(95, 840 / r)))
    gap = 12.0
    svg = Svg(WIDTH, 0, "f-theta", "parameter estimates over time with the mode boxes")
    items = []
    for k, nm in enumerate(c.names):
        col = plots.mode_colour(k)
        items.append(LegendItem(f"Ω{nm}", col, "rect", 0.38))
        items.append(LegendItem(f"Ω{nm}δ (inflated by δ)", col, "rect", 0.13))
    items.append(LegendItem("θ̂ (min/max per pixel)", plots.INK))
    segs = c.s.get("offline", {}).get("segments", [])
    if segs:
        items.append(LegendItem("θ per offline segment ± 2 stderr", "#555555", "rect", 0.45))
    if c.truth is not None:
        items.append(LegendItem("top strip and background: true mode", "#999999", "rect", 0.5))
    top = c.legend_y(svg, items) + 4
    clipped_any: list[str] = []
    for i, p in enumerate(c.params):
        tt, vv = c.decimate(a.ls.theta[:, i])
        must = [float(c.lo[:, i].min() - c.delta), float(c.hi[:, i].max() + c.delta)]
        y0, y1, clipped = _range([vv], must)
        if clipped:
            clipped_any.append(p)
        fr = c.frame(top + i * (ph + gap), ph, y0, y1)
        clip = svg.clip(fr)
        c.truth_background(svg, fr)
        for k in range(len(c.names)):
            col = plots.mode_colour(k)
            lo, hi = float(c.lo[k, i]), float(c.hi[k, i])
            svg.add(plots.band_rect(fr, lo - c.delta, hi + c.delta, col, 0.14, clip))
            svg.add(plots.band_rect(fr, lo, hi, col, 0.36, clip, stroke=col))
        plots.axes(svg, fr, f"{p} [{param_unit(p, c.n)}]", "time [s]" if i == r - 1 else None)
        svg.add(plots.line_path(fr, tt, vv, plots.INK, 1.0, clip))
        for seg in segs:  # the offline refit: a bar per segment, ±2 standard errors around it
            if seg["theta"] is None:
                continue
            k = c.names.index(seg["mode"]) if seg["mode"] in c.names else 0
            v, e = float(seg["theta"][p]), 2.0 * float(seg["theta_stderr"][p])
            xa, xb = fr.px(float(seg["start"])), fr.px(float(seg["end"]))
            ya, yb = fr.py(v + e), fr.py(v - e)
            svg.add(
                f'<rect x="{xa:.1f}" y="{ya:.1f}" width="{max(xb - xa, 1.0):.1f}" '
                f'height="{max(yb - ya, 1.0):.1f}" fill="{plots.mode_colour(k)}" '
                f'fill-opacity="0.35" clip-path="url(#{clip})"/>'
                f'<path d="M{xa:.1f} {fr.py(v):.1f}H{xb:.1f}" stroke="{plots.mode_colour(k)}" '
                f'stroke-width="2.4" clip-path="url(#{clip})"/>'
            )
    svg.height = top + r * (ph + gap) - gap + 46
    note = (
        f" Values of θ̂ beyond the axis of {', '.join(clipped_any)} are clipped at its edge."
        if clipped_any
        else ""
    )
    cap = (
        "<b>θ̂ over time</b>, one panel per parameter (eq. 6, window T = "
        f"{num(c.s['window']['T'])} s). Each mode's box Ω<sub>σ</sub> is the dark band, its "
        f"δ-inflated box Ω<sub>σδ</sub> (δ = {num(c.delta)}) the light band around it"
        + (
            "; the strip along the top and the background show the true mode"
            if c.truth is not None
            else ""
        )
        + ". θ̂ is absent where no trusted window exists (start, gaps, poor excitation)."
        + (
            " The coloured bars are θ refitted on each offline segment (its average when θ "
            "drifts), ± 2 standard errors."
            if segs
            else ""
        )
        + note
    )
    return svg.render(), cap


def best_pair(lo: F64, hi: F64, delta: float) -> tuple[int, int, float, bool]:
    """The pair of parameters (i < j) that best separates the modes in the plane: the largest,
    over pairs, of the smallest over mode pairs of the larger normalized gap between their boxes
    (gap / span of all boxes in that parameter); ties go to the pair whose smaller gap is
    larger, then to the first pair. Also whether every pair of δ-inflated boxes is
    disjoint in that plane."""
    q, r = lo.shape
    span = hi.max(axis=0) - lo.min(axis=0)
    span = np.where(span > 0, span, 1.0)
    pairs = [(k, m) for k in range(q) for m in range(k + 1, q)]
    gap = np.array([np.maximum(lo[m] - hi[k], lo[k] - hi[m]) for k, m in pairs])  # (pairs, r)
    norm = gap / span
    best: tuple[float, float, int, int] | None = None
    for i in range(r):
        for j in range(i + 1, r):
            sep = np.maximum(norm[:, i], norm[:, j])
            both = np.minimum(norm[:, i], norm[:, j])  # ties: the pair where both separate
            key = (float(sep.min()), float(both.min()), -i, -j)
            if best is None or key > best:
                best = key
    assert best is not None
    i, j = -best[2], -best[3]
    disjoint = bool(np.all(np.maximum(gap[:, i], gap[:, j]) > 2 * delta))
    return i, j, best[0], disjoint


def fig_plane(c: _Ctx) -> tuple[str, str]:
    a = c.a
    i, j, score, disjoint = best_pair(c.lo, c.hi, c.delta)
    pi, pj = c.params[i], c.params[j]
    x, y = a.ls.theta[:, i], a.ls.theta[:, j]
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    idx = plots.thin_points(ok, x, y, MAX_POINTS)
    W, H = 760.0, 600.0
    svg = Svg(W, H, "f-plane", f"theta-hat in the ({pi}, {pj}) plane with the mode boxes")
    items = [LegendItem(f"σ̂ = {nm}", plots.mode_colour(k), "dot") for k, nm in enumerate(c.names)]
    items.append(LegendItem("σ̂ undefined", plots.UNDEFINED, "dot"))
    items.append(LegendItem("Ωσ", "#666666", "rect", 0.35))
    items.append(LegendItem("Ωσδ", "#666666", "hatch"))
    top = plots.legend(svg, items, 84, 18, W - 20) + 6
    xs, ys = x[idx], y[idx]
    mx = [float(c.lo[:, i].min() - c.delta), float(c.hi[:, i].max() + c.delta)]
    my = [float(c.lo[:, j].min() - c.delta), float(c.hi[:, j].max() + c.delta)]
    x0, x1, cx = _range([xs], mx, 0.001)
    y0, y1, cy = _range([ys], my, 0.001)
    fr = Frame(84, top, W - 84 - 24, H - top - 48, x0, x1, y0, y1)
    clip = svg.clip(fr)
    plots.axes(svg, fr, f"{pj} [{param_unit(pj, c.n)}]", f"{pi} [{param_unit(pi, c.n)}]")
    for k in range(len(c.names)):
        col = plots.mode_colour(k)
        for d, fill, dash, width in (
            (c.delta, 0.08, ' stroke-dasharray="6 4"', 1.2),
            (0, 0.3, "", 1.6),
        ):
            xa, xb = fr.px(c.lo[k, i] - d), fr.px(c.hi[k, i] + d)
            ya, yb = fr.py(c.hi[k, j] + d), fr.py(c.lo[k, j] - d)
            svg.add(
                f'<rect x="{xa:.1f}" y="{ya:.1f}" width="{xb - xa:.1f}" height="{yb - ya:.1f}" '
                f'fill="{col}" fill-opacity="{fill:g}" stroke="{col}" stroke-width="{width:g}"'
                f'{dash} clip-path="url(#{clip})"/>'
            )
    sig = a.sigma[idx]
    for k in [-1, *range(len(c.names))]:
        sel = (sig < 0) if k < 0 else (sig == k)
        svg.add(plots.dots_path(fr, xs[sel], ys[sel], plots.mode_colour(k), 3.2, clip))
    for k, nm in enumerate(c.names):
        xa, ya = fr.px(c.lo[k, i]), fr.py(c.hi[k, j])
        if fr.left <= xa <= fr.right and fr.top <= ya <= fr.bottom:
            svg.add(
                plots.text(
                    xa + 4, ya + 14, f"Ω{nm}", "start", 12.5, plots.INK, ' font-weight="bold"'
                )
            )
    clipped = " Points beyond the axes are clipped." if (cx or cy) else ""
    cap = (
        f"<b>θ̂ in the ({esc(pi)}, {esc(pj)}) plane</b> (the paper's Fig. 5): "
        f"{count(idx.size)} of the {count(ok.size)} valid θ̂ (uniform stride plus the extreme "
        "points), coloured by σ̂; boxes "
        "Ωσ solid, δ-inflated boxes Ωσδ dashed. This pair was chosen because, of all parameter "
        "pairs, it maximizes the smallest over mode pairs of the larger normalized gap between "
        f"their boxes (gap / span of all boxes in that parameter): {score:.3g}"
        " (ties: the pair where the other parameter separates them best)"
        + (" (the boxes overlap in every pair)" if score <= 0 else "")
        + "; in this plane the inflated boxes are "
        + ("disjoint." if disjoint else "<b>not</b> all disjoint.")
        + clipped
    )
    return svg.render(), cap


def fig_modes(c: _Ctx) -> tuple[str, str]:
    a = c.a
    lanes: list[tuple[str, str, float]] = []
    if c.truth is not None:
        lanes.append(("true σ", "truth", 26.0))
    off = c.s.get("offline")
    if a.offline is not None and off is not None:
        lanes.append(("σ offline", "offline", 26.0))
        lanes.append(("located", "located", 14.0))
    lanes.append(("σ̂ causal" if off is not None else "σ̂", "sigma", 26.0))
    switches = c.s.get("truth", {}).get("switches", []) if c.truth is not None else []
    if switches:
        lanes.append(("", "delays", 22.0))
    status = [
        ("ambiguous", "ambiguous"),
        ("unfit", "unfit"),
        ("untrusted", "untrusted"),
        ("no window", "nowin"),
        ("gap", "gap"),
    ]
    lanes += [(lab, key, 12.0) for lab, key in status]
    svg = Svg(WIDTH, 0, "f-modes", "estimated and true mode over time")
    items = [LegendItem(f"mode {nm}", plots.mode_colour(k), "rect") for k, nm in enumerate(c.names)]
    items.append(LegendItem("σ̂ undefined", plots.UNDEFINED, "rect"))
    items.append(LegendItem("θ̂ status", STATUS_COLOUR, "rect"))
    if switches:
        items.append(LegendItem("true switch", plots.INK, "dash"))
        items.append(LegendItem("detection delay", "#555555"))
    top = c.legend_y(svg, items) + 6
    y = top
    rows: dict[str, tuple[float, float]] = {}
    for _, key, hgt in lanes:
        rows[key] = (y, hgt)
        y += hgt + 5
    bottom = y - 5
    fr = c.frame(top, bottom - top, 0.0, 1.0)
    plots.axes(svg, fr, "", "time [s]", y_ticks=False)

    def category_lane(codes: npt.NDArray[np.integer], key: str) -> None:
        ly, lh = rows[key]
        s0, s1, cc = plots.categorical_runs(c.t, codes, c.t1, COLUMNS)
        for k in np.unique(cc):
            sel = cc == k
            svg.add(
                plots.span_rects(fr, s0[sel], s1[sel], ly, lh, plots.mode_colour(int(k)), min_px=0)
            )
        for a0, a1, k in zip(s0.tolist(), s1.tolist(), cc.tolist(), strict=True):
            if k < 0:
                continue
            label = c.names[k]
            xa, xb = fr.px(a0), fr.px(a1)
            if xb - xa > 7.2 * len(label) + 10:
                svg.add(
                    plots.text(
                        (xa + xb) / 2,
                        ly + lh / 2 + 4.5,
                        label,
                        "middle",
                        12,
                        _text_colour(plots.mode_colour(k)),
                    )
                )

    if c.truth is not None:
        category_lane(c.truth, "truth")
    category_lane(a.sigma, "sigma")
    if a.offline is not None and off is not None:
        category_lane(a.offline.sigma, "offline")
        ly, lh = rows["located"]
        lo_t = [float(w["interval"][0]) for w in off["switches"]]
        hi_t = [float(w["interval"][1]) for w in off["switches"]]
        svg.add(plots.span_rects(fr, lo_t, hi_t, ly + 2, lh - 4, "#7A7A7A", 0.55, min_px=2.0))
        ticks = "".join(
            f"M{fr.px(float(w['time'])):.1f} {ly:.1f}v{lh:.1f}" for w in off["switches"]
        )
        if ticks:
            svg.add(f'<path d="{ticks}" stroke="{plots.INK}" stroke-width="1.6" fill="none"/>')
    masks = {
        "ambiguous": a.candidate == Candidate.AMBIGUOUS,
        "unfit": a.candidate == Candidate.NO_BOX,
        "nowin": ~a.ls.complete,
    }
    for key, mask in masks.items():
        ly, lh = rows[key]
        svg.add(plots.span_rects(fr, *plots.mask_spans(c.t, mask, c.t1), ly, lh, STATUS_COLOUR))
    for key, (s0, s1) in (("untrusted", c.untrusted), ("gap", c.gaps)):
        ly, lh = rows[key]
        svg.add(plots.span_rects(fr, s0, s1, ly, lh, STATUS_COLOUR))
    for label, key, hgt in lanes:
        ly, lh = rows[key]
        if label:
            size = 12.5 if hgt > 20 else 10.5
            svg.add(plots.text(LEFT - 8, ly + lh / 2 + size / 3, label, "end", size))
        if hgt < 20:
            svg.add(f'<path d="M{LEFT:.1f} {ly + lh:.1f}H{LEFT + PLOT_W:.1f}" stroke="#EEEEEE"/>')
    if switches:
        dy, dh = rows["delays"]
        mid = dy + dh / 2
        lines = []
        times = [float(w["time"]) for w in switches]
        dense = fr.width / len(switches) < 14
        for n_sw, w in enumerate(switches):
            x = fr.px(float(w["time"]))
            # dense switches (an hour of them): mark them in the delay row only
            lines.append(
                f"M{x:.1f} {dy:.1f}v{dh:.1f}" if dense else f"M{x:.1f} {top:.1f}V{bottom:.1f}"
            )
            nxt = fr.px(times[n_sw + 1]) if n_sw + 1 < len(times) else fr.right
            if w["delay"] is None:
                if nxt - x > 50:
                    svg.add(plots.text(x + 3, mid + 4, "missed", "start", 11, "#B00000"))
                continue
            xe = fr.px(float(w["time"]) + float(w["delay"]))
            svg.add(
                f'<path d="M{x:.1f} {mid:.1f}H{xe:.1f}M{xe - 4:.1f} {mid - 3.5:.1f}L{xe:.1f} '
                f'{mid:.1f}L{xe - 4:.1f} {mid + 3.5:.1f}" stroke="#555555" stroke-width="1.3" '
                'fill="none"/>'
            )
            label = f"{float(w['delay']):.3g} s"
            width = 6.6 * len(label) + 4
            if xe - x > width + 6:
                svg.add(plots.text((x + xe) / 2, mid - 3, label, "middle", 11))
            elif nxt - xe > width + 8:
                svg.add(plots.text(xe + 4, mid + 4, label, "start", 11))
        svg.add(
            f'<path d="{"".join(lines)}" stroke="{plots.INK}" stroke-width="1" '
            'stroke-dasharray="4 3" fill="none"/>'
        )
    svg.height = bottom + 46
    tf = c.s["time_fraction"]
    cap = (
        "<b>σ̂ over time</b> (the paper's Fig. 6)"
        + (", with the true mode above it" if c.truth is not None else "")
        + ". Undefined σ̂ is grey. Below: where θ̂ was in several inflated boxes (ambiguous: σ̂ "
        "held), in none (unfit: σ̂ held, never forced), not trusted (poor excitation), where no "
        "complete gap-free window existed yet, and the gaps. Short spans are widened to one "
        f"pixel. Undecided {pct(tf['undecided'])}, ambiguous {pct(tf['ambiguous'])}, unfit "
        f"{pct(tf['unfit'])} of the time."
    )
    if off is not None:
        ot = off["time_fraction"]
        cap += (
            " <b>σ offline</b> uses the whole log (past and future windows, each switch located "
            "by two-sided fits); <b>located</b>: each located switch (black tick) with the span "
            f"where it may be given the noise (grey). Offline undecided {pct(ot['undecided'])}"
            + (
                f", accuracy {pct(off['accuracy'])} of all samples outside gaps"
                if off.get("accuracy") is not None
                else ""
            )
            + ". σ̂ causal is the paper's online reading."
        )
    if switches:
        cap += (
            " Dashed lines: true switches; arrows: detection delay (from the switch to the "
            "first sample where σ̂ causal equals the new mode)."
        )
    return svg.render(), cap


def fig_observer(c: _Ctx) -> tuple[str, str]:
    a = c.a
    assert a.x_hat is not None
    n = a.x_hat.shape[1]
    truth = a.signals.truth_states
    ph = float(min(150, max(110, 700 / n)))
    gap = 12.0
    svg = Svg(WIDTH, 0, "f-obs", "observer estimates of y and its derivatives over time")
    items = [LegendItem("y (log)", INK_LIGHT), LegendItem("x̂ (hybrid observer)", EST_COLOUR)]
    if truth is not None:
        items.append(LegendItem("true state (from the log)", TRUE_COLOUR))
    top = c.legend_y(svg, items) + 4
    for k in range(n):
        series: list[tuple[F64, F64, str, float, float]] = []
        if k == 0:
            tt, vv = c.decimate(np.where(a.signals.missing, np.nan, a.signals.y))
            series.append((tt, vv, INK_LIGHT, 0.9, 1.0))
        if truth is not None:
            tt, vv = c.decimate(truth[:, k])
            series.append((tt, vv, TRUE_COLOUR, 3.6, 0.55))
        tt, vv = c.decimate(a.x_hat[:, k])
        series.append((tt, vv, EST_COLOUR, 1.1, 1.0))
        y0, y1, _ = _range([s[1] for s in series])
        fr = c.frame(top + k * (ph + gap), ph, y0, y1)
        clip = svg.clip(fr)
        label = "ŷ = x̂₀" if k == 0 else f"x̂{sub(k)} ≈ {deriv_label(k)}"
        plots.axes(svg, fr, f"{label} [{deriv_unit(k)}]", "time [s]" if k == n - 1 else None)
        for tt, vv, col, width, op in series:
            svg.add(plots.line_path(fr, tt, vv, col, width, clip, opacity=op))
    svg.height = top + n * (ph + gap) - gap + 46
    obs = c.s.get("observer", {})
    cap = (
        "<b>The continuous state</b> (the paper's Figs. 7–8): the hybrid observer (16)–(17) "
        "estimates x̂ = [y, y′, …] from the first decision of σ̂"
        f" (t = {num(obs.get('start'))} s)"
    )
    if "rmse" in obs:
        cap += (
            "; RMSE "
            + vec(obs["rmse"], ".3g")
            + " against state RMS "
            + vec(obs["state_rms"], ".3g")
        )
    cap += ". x̂ is absent before the first decision and inside gaps."
    return svg.render(), cap


def fig_excitation(c: _Ctx) -> tuple[str, str]:
    a = c.a
    e1 = np.where(a.ls.eta1 > 0, a.ls.eta1, np.nan)
    e2 = np.where(a.ls.eta2 > 0, a.ls.eta2, np.nan)
    t1, v1 = c.decimate(e1)
    t2, v2 = c.decimate(e2)
    floor = float(a.config.min_excitation)
    vals = np.concatenate([v1[np.isfinite(v1)], v2[np.isfinite(v2)]])
    if floor > 0:
        vals = np.append(vals, floor)
    if vals.size:
        lo, hi = float(vals.min()), float(vals.max())
    else:
        lo, hi = 1e-3, 1.0
    lo, hi = 10 ** (math.log10(lo) - 0.15), 10 ** (math.log10(hi) + 0.15)
    if hi / lo < 10:
        lo, hi = lo / 3, hi * 3
    ph = 210.0
    svg = Svg(WIDTH, 0, "f-eta", "excitation eta1 over time")
    items = [
        LegendItem("η1 = λmin(Υ/T)", EST_COLOUR),
        LegendItem("η2 = λmax(Υ/T)", INK_LIGHT, "dash"),
        LegendItem("untrusted window", STATUS_COLOUR, "rect", 0.35),
        LegendItem("gap", GAP_FILL, "rect"),
    ]
    if floor > 0:
        items.append(LegendItem(f"min_excitation = {floor:g}", "#D55E00", "dash"))
    top = c.legend_y(svg, items) + 4
    fr = c.frame(top, ph, lo, hi, log_y=True)
    clip = svg.clip(fr)
    svg.add(plots.span_rects(fr, *c.untrusted, fr.top, fr.height, STATUS_COLOUR, 0.35))
    svg.add(plots.span_rects(fr, *c.gaps, fr.top, fr.height, GAP_FILL, 0.9))
    plots.axes(svg, fr, "η [regressor units²]", "time [s]")
    svg.add(plots.line_path(fr, t2, v2, INK_LIGHT, 1.0, clip, dash="5 3"))
    svg.add(plots.line_path(fr, t1, v1, EST_COLOUR, 1.2, clip))
    if floor > 0:
        yf = fr.py(floor)
        svg.add(
            f'<path d="M{fr.left:.1f} {yf:.1f}H{fr.right:.1f}" stroke="#D55E00" '
            'stroke-dasharray="6 3" stroke-width="1.2"/>'
        )
    svg.height = top + ph + 46
    w = c.s["window"]
    cap = (
        "<b>Excitation</b>: the extreme eigenvalues of (1/T)Υ of each window (log scale; computed "
        f"every {num(c.s['bound'].get('eta_stride_samples'))} samples and held between). A "
        f"window with η1 ≤ {num(a.config.min_excitation, 'g')} or η2/η1 > "
        f"{num(a.config.max_condition, 'g')} is not trusted (shaded; "
        f"{len(w.get('untrusted_spans', []))} spans). Over the valid windows η1 ranges from "
        f"{num(w['eta1_min'], '.4g')} (median {num(w.get('eta1_median'), '.4g')}), η2 up to "
        f"{num(w['eta2_max'], '.4g')}."
    )
    return svg.render(), cap


# --------------------------------------------------------------------------- tables


_BOUND_LABELS = {
    "T": "T, window [s]",
    "f_l1": "‖f‖1 (L1 norm of the filter's impulse response)",
    "psi_norm": "‖Ψ‖2 (max over the log)",
    "eta1_min": "η1 min (valid windows)",
    "eta2_max": "η2 max (valid windows)",
    "eps_theta": "ε_θ (bound on ‖dθ/dt‖2)",
    "phi_plus": "φ+",
    "phi_plus_source": "φ+ from",
    "eps_plus": "ε+",
    "r": "r (parameters)",
    "theta_err_2": "‖θ̃‖2 bound, Theorem 1 as printed (η2)",
    "theta_err_2_eta1": "‖θ̃‖2 bound, the proof's own (η1)",
    "delta_inf_correct": "‖θ̃‖∞ bound, sound reading of Remark 2",
    "separability_limit": "separability limit (largest δ keeping inflated boxes disjoint)",
    "fraction": "fraction of the separability limit",
    "eta_stride_samples": "η1, η2 computed every … samples",
}


def settings_section(s: dict[str, Any]) -> str:
    log, flt, win, b = s["log"], s["filter"], s["window"], s["bound"]
    gaps = log["gaps"]
    rows = [
        ("log", f"<code>{esc(log['path'])}</code> ({esc(log['format'])})"),
        ("config", f"<code>{esc(s['config'])}</code>"),
        ("slpv", esc(s["slpv_version"])),
        (
            "model",
            f"n = {s['model']['n']}, m = {s['model']['m']}: θ = "
            f"[{', '.join(esc(p) for p in s['model']['parameters'])}] (plus-sign convention)",
        ),
        (
            "raw samples",
            f"{num(log.get('raw_samples'))} (median interval "
            f"{num(log.get('raw_median_interval'), '.6g')} s, max "
            f"{num(log.get('raw_max_interval'), '.6g')} s)",
        ),
        ("grid samples", f"{num(log['samples'])} × h = {num(log['sample_time'])} s"),
        (
            "time span",
            f"{num(log['start'], '.6g')} – {num(log['end'], '.6g')} s "
            f"({num(log['duration'], '.6g')} s)",
        ),
        ("gaps", f"{len(gaps)}" + (" (see the warnings)" if gaps else "")),
        (
            "filter λ",
            f"{vec(flt['lambdas'])} (order {flt['order']}"
            + (f", Butterworth cutoff {num(flt['cutoff'])} rad/s" if flt.get("cutoff") else "")
            + ")",
        ),
        ("discretization", esc(flt["discretization"])),
        ("ξ, filter transient", f"{num(flt['xi'], '.6g')} s ({esc(flt.get('xi_source', ''))})"),
        ("‖f‖1", num(flt["f_l1"], ".6g")),
        ("sup|f| (the paper's printed “‖f‖1”)", num(flt["f_sup"], ".6g")),
        (
            "window T",
            f"{num(win['T'])} s = {num(win['samples'])} samples; transient "
            f"{num(win['transient_samples'])} samples; first valid at "
            f"{num(win.get('first_valid'), '.6g')} s; valid {pct(win['valid_fraction'])}",
        ),
        (
            "classification",
            f"{esc(s['classification'].get('rule', ''))}, confirmed over "
            f"{num(s['classification'].get('confirm_samples'))} samples",
        ),
        (
            "δ",
            f'<b title="{esc(repr(s["delta"]))}">{num(s["delta"])}</b> = '
            f"{esc(repr(s['delta']))} (method <code>{esc(b['method'])}</code>)",
        ),
    ]
    out = ["<h2 id='settings'>Settings of the run</h2>", _kv(rows)]
    out.append("<h3>δ and the terms of its bound</h3>")
    brow: list[str] = []
    terms = b.get("terms", {})
    for k, v in terms.items():
        brow.append(f"<tr><th>{esc(_BOUND_LABELS.get(k, k))}</th>{_cell(v)}</tr>")
    for k, v in b.items():
        if k in ("terms", "caveats", "method"):
            continue
        label = (
            "δ used (Remark 2 as printed)"
            if k == "delta" and b["method"] == "theorem"
            else ("δ used" if k == "delta" else _BOUND_LABELS.get(k, k))
        )
        brow.append(f"<tr><th>{esc(label)}</th>{_cell(v)}</tr>")
    out.append(f'<table class="kv">{"".join(brow)}</table>')
    if b.get("caveats"):
        out.append("<p class='note'>Caveats:</p><ul class='note'>")
        out += [f"<li>{esc(cv)}</li>" for cv in b["caveats"]]
        out.append("</ul>")
    return "\n".join(out)


def _cell(v: Any) -> str:
    if isinstance(v, float | int) and not isinstance(v, bool):
        return td(v)
    if isinstance(v, list):
        return f"<td>{vec(v)}</td>"
    return f"<td>{esc(v)}</td>"


def boxes_section(s: dict[str, Any]) -> str:
    params = s["model"]["parameters"]
    head = "".join(f"<th class='n'>{esc(p)}</th>" for p in params)
    rows = []
    for k, m in enumerate(s["modes"]):
        for key, label in (("box", "Ωσ"), ("inflated_box", "Ωσδ")):
            cells = "".join(
                f"<td class='n'>[{num(m[key][p][0], '.5g')}, {num(m[key][p][1], '.5g')}]</td>"
                for p in params
            )
            name = f"{swatch(k)}{esc(m['name'])}" if key == "box" else ""
            rows.append(f"<tr><td>{name}</td><td>{label}</td>{cells}</tr>")
    return f"<h3>Mode boxes</h3><table><tr><th>mode</th><th></th>{head}</tr>{''.join(rows)}</table>"


def segments_section(s: dict[str, Any], names: list[str]) -> str:
    segs = s["segments"]
    index = {nm: k for k, nm in enumerate(names)}
    rows = []
    for i, g in enumerate(segs[:MAX_SEGMENT_ROWS]):
        k = index.get(g["mode"], -1)
        rows.append(
            f"<tr><td class='n'>{i}</td><td>{swatch(k)}{esc(g['mode'])}</td>"
            f"{td(g['start'], '.6g')}{td(g['end'], '.6g')}{td(g['end'] - g['start'], '.4g')}</tr>"
        )
    more = len(segs) - MAX_SEGMENT_ROWS
    if more > 0:
        rows.append(
            f"<tr class='more'><td colspan='5'>… {more} more (all in segments.csv)</td></tr>"
        )
    tf = s["time_fraction"]
    frac_rows = [
        (f"{swatch(index.get(nm, -1))}mode {esc(nm)}", pct(v)) for nm, v in tf["modes"].items()
    ]
    frac_rows += [
        ("undecided (σ̂ undefined)", pct(tf["undecided"])),
        ("θ̂ ambiguous (several boxes)", pct(tf["ambiguous"])),
        ("θ̂ unfit (no box)", pct(tf["unfit"])),
        ("window not trusted", pct(tf.get("untrusted"))),
        ("no complete window", pct(tf.get("no_window"))),
    ]
    ov = tf.get("of_valid_windows", {})
    if ov:
        frac_rows.append(
            (
                "of the valid windows",
                f"ambiguous {pct(ov.get('ambiguous'))}, unfit {pct(ov.get('unfit'))}",
            )
        )
    seg_table = (
        "<table><tr><th class='n'>#</th><th>mode</th><th class='n'>start [s]</th>"
        "<th class='n'>end [s]</th><th class='n'>duration [s]</th></tr>"
        + "".join(rows)
        + "</table>"
    )
    unfit = s.get("unfit_spans", [])
    spans = ""
    if unfit:
        shown = ", ".join(f"{num(a, '.6g')}–{num(b, '.6g')}" for a, b in unfit[:20])
        spans = (
            f"<p class='note'>θ̂ unfit spans [s] (first {min(20, len(unfit))} of the "
            f"{len(unfit)} in summary.json): {shown}</p>"
        )
    return (
        offline_segments_section(s, names)
        + f"<h2 id='segments'>Mode segments, causal ({len(segs)}, {s['switch_count']} switches)"
        "</h2>"
        f"<div class='cols'><div>{seg_table}</div><div><h3>Time fractions</h3>"
        f"{_kv(frac_rows)}</div></div>{spans}"
    )


def offline_segments_section(s: dict[str, Any], names: list[str]) -> str:
    """The offline segments (whole log) with θ ± standard error, and the located switches."""
    off = s.get("offline")
    if off is None:
        return ""
    params = s["model"]["parameters"]
    index = {nm: k for k, nm in enumerate(names)}
    head = "".join(f"<th class='n'>{esc(p)}</th>" for p in params)
    rows = []
    for i, g in enumerate(off["segments"][:MAX_SEGMENT_ROWS]):
        th, se = g["theta"], g["theta_stderr"]
        cells = (
            "".join(f"<td class='n'>{num(th[p], '.4g')} ± {num(se[p], '.2g')}</td>" for p in params)
            if th is not None
            else f"<td colspan='{len(params)}'>too short to refit</td>"
        )
        rows.append(
            f"<tr><td class='n'>{i}</td><td>{swatch(index.get(g['mode'], -1))}"
            f"{esc(g['mode'])}</td>{td(g['start'], '.6g')}{td(g['end'], '.6g')}{cells}</tr>"
        )
    more = len(off["segments"]) - MAX_SEGMENT_ROWS
    if more > 0:
        rows.append(
            f"<tr class='more'><td colspan='{4 + len(params)}'>… {more} more (all in "
            "segments.csv)</td></tr>"
        )
    sw_rows = [
        f"<tr><td>{esc(w['from'])} → {esc(w['to'])}</td>{td(w['time'], '.6g')}"
        f"<td class='n'>{num(w['interval'][0], '.6g')} – {num(w['interval'][1], '.6g')}</td>"
        f"<td>{esc(w['method'])}</td></tr>"
        for w in off["switches"][:MAX_SEGMENT_ROWS]
    ]
    return (
        f"<h2 id='offline'>Mode segments, offline ({len(off['segments'])} segments, "
        f"{len(off['switches'])} switches)</h2>"
        "<p class='note'>From the whole log: past and future readings, each switch located "
        "between them; θ refitted on each segment (± standard error).</p>"
        "<table><tr><th class='n'>#</th><th>mode</th><th class='n'>start [s]</th>"
        f"<th class='n'>end [s]</th>{head}</tr>" + "".join(rows) + "</table>"
        "<h3>Located switches</h3><table><tr><th>switch</th><th class='n'>time [s]</th>"
        "<th class='n'>interval [s]</th><th>how</th></tr>" + "".join(sw_rows) + "</table>"
    )


def truth_section(s: dict[str, Any], names: list[str]) -> str:
    tr = s.get("truth")
    if tr is None:
        return (
            "<h2 id='truth'>Accuracy</h2><p>The log has no true-mode column "
            "(<code>signals.truth</code>): accuracy and detection delays are not computed.</p>"
        )
    index = {nm: k for k, nm in enumerate(names)}
    rows = [
        ("true-mode column", f"<code>{esc(tr.get('column'))}</code>"),
        (
            "accuracy",
            f"<b>{pct(tr['accuracy'])}</b> outside the "
            f"{num(tr.get('excluded_after_switch'), '.4g')} s (T + ξ + ζ) after the start and "
            "after every switch "
            f"({pct(tr.get('excluded_fraction'))} of the samples excluded)",
        ),
        ("accuracy over all samples", pct(tr.get("accuracy_all"))),
    ]
    sw = tr["switches"]
    delays = [w["delay"] for w in sw if w["delay"] is not None]
    if sw:
        rows.append(
            (
                "detection delay",
                f"max {num(max(delays) if delays else None, '.4g')} s, mean "
                f"{num(sum(delays) / len(delays) if delays else None, '.4g')} s; "
                f"{sum(1 for w in sw if not w['detected'])} of {len(sw)} switches missed",
            )
        )
    body = [f"<h2 id='truth'>Accuracy and detection delays</h2>{_kv(rows)}"]
    if sw:
        trs = []
        for i, w in enumerate(sw[:MAX_SEGMENT_ROWS]):
            fk = index.get(w["from"], -1) if w["from"] is not None else -1
            tk = index.get(w["to"], -1) if w["to"] is not None else -1
            trs.append(
                f"<tr><td class='n'>{i}</td>{td(w['time'], '.6g')}"
                f"<td>{swatch(fk)}{esc(w['from'] if w['from'] is not None else '—')}</td>"
                f"<td>{swatch(tk)}{esc(w['to'] if w['to'] is not None else '—')}</td>"
                f"<td>{'yes' if w['detected'] else '<b>missed</b>'}</td>"
                f"{td(w['delay'], '.4g')}</tr>"
            )
        if len(sw) > MAX_SEGMENT_ROWS:
            trs.append(f"<tr><td colspan='6'>… {len(sw) - MAX_SEGMENT_ROWS} more</td></tr>")
        body.append(
            "<table><tr><th class='n'>#</th><th class='n'>true switch [s]</th><th>from</th>"
            "<th>to</th><th>detected</th><th class='n'>delay [s]</th></tr>"
            + "".join(trs)
            + "</table>"
        )
    return "".join(body)


def observer_section(s: dict[str, Any], names: list[str]) -> str:
    obs = s.get("observer")
    if obs is None:
        return ""
    index = {nm: k for k, nm in enumerate(names)}
    rows = [
        (f"L({swatch(index.get(nm, -1))}{esc(nm)})", vec(g, ".6g"))
        for nm, g in obs.get("gains", {}).items()
    ]
    rows += [
        ("policy", esc(obs.get("policy", ""))),
        ("starts at", f"{num(obs.get('start'), '.6g')} s"),
        ("running", pct(obs.get("running_fraction"))),
    ]
    out = ["<h3>Observer</h3>", _kv(rows)]
    if "rmse" in obs:
        n = len(obs["rmse"])
        trs = "".join(
            f"<tr><td>x̂{k} ({deriv_label(k)})</td>{td(obs['rmse'][k], '.4g')}"
            f"{td(obs['state_rms'][k], '.4g')}"
            f"{td(obs['rmse'][k] / obs['state_rms'][k] if obs['state_rms'][k] else None, '.3g')}"
            "</tr>"
            for k in range(n)
        )
        out.append(
            "<table><tr><th>component</th><th class='n'>RMSE</th><th class='n'>state RMS</th>"
            f"<th class='n'>ratio</th></tr>{trs}</table>"
            f"<p class='note'>RMSE over {esc(obs.get('rmse_over', ''))}.</p>"
        )
    return "".join(out)


def warnings_section(s: dict[str, Any]) -> str:
    ws = s["warnings"]
    if not ws:
        return "<h2 id='warnings'>Warnings</h2><p class='ok'>None.</p>"
    items = "".join(f"<div class='warn'>{esc(w)}</div>" for w in ws)
    return f"<h2 id='warnings'>Warnings ({len(ws)})</h2>{items}"


def cards(s: dict[str, Any]) -> str:
    log = s["log"]
    tf = s["time_fraction"]
    items = [
        ("duration", f"{num(log['duration'], '.5g')} s"),
        ("grid samples", f"{count(log['samples'])} × {num(log['sample_time'], 'g')} s"),
        ("δ", f"{num(s['delta'], '.5g')} ({esc(s['bound']['method'])})"),
        ("segments / switches (causal)", f"{len(s['segments'])} / {s['switch_count']}"),
        ("σ̂ undecided (causal)", pct(tf["undecided"], 1)),
        ("θ̂ unfit / ambiguous", f"{pct(tf['unfit'], 1)} / {pct(tf['ambiguous'], 1)}"),
    ]
    off = s.get("offline")
    if off is not None:
        items.insert(
            3, ("offline segments / switches", f"{len(off['segments'])} / {len(off['switches'])}")
        )
    if "truth" in s:
        items.append(("causal accuracy, outside T + ξ", pct(s["truth"]["accuracy"])))
    if off is not None and off.get("accuracy") is not None:
        items.append(("offline accuracy, all samples", pct(off["accuracy"])))
    if "observer" in s and "rmse" in s["observer"]:
        items.append(("RMSE of ŷ", num(s["observer"]["rmse"][0], ".3g")))
    items.append(("warnings", str(len(s["warnings"]))))
    body = "".join(f"<div class='card'><span>{k}</span><b>{v}</b></div>" for k, v in items)
    return f"<div class='cards'>{body}</div>"


def _figure(ident: str, title: str, svg_cap: tuple[str, str]) -> str:
    svg, cap = svg_cap
    return f"<h2 id='{ident}'>{title}</h2><figure>{svg}<figcaption>{cap}</figcaption></figure>"


def render_report(a: Analysis, summary: dict[str, Any]) -> str:
    """The whole report as one self-contained HTML document."""
    s = summary
    c = _Ctx(a, s)
    log = s["log"]
    names = c.names
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>slpv report — {esc(log['path'])}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>slpv analysis of <code>{esc(log['path'])}</code></h1>",
        f"<p class='sub'>config <code>{esc(s['config'])}</code> · slpv {esc(s['slpv_version'])}"
        f" · modes: " + ", ".join(f"{swatch(k)}{esc(nm)}" for k, nm in enumerate(names)) + "</p>",
        "<nav>"
        + " ".join(
            f"<a href='#{i}'>{t}</a>"
            for i, t in (
                ("warnings", "warnings"),
                ("modes", "σ̂(t)"),
                ("theta", "θ̂(t)"),
                ("plane", "θ̂ plane"),
                ("state", "x̂(t)"),
                ("excitation", "excitation"),
                ("log", "u, y"),
                ("segments", "segments"),
                ("truth", "accuracy"),
                ("settings", "settings"),
            )
        )
        + "</nav>",
        cards(s),
        warnings_section(s),
        _figure("modes", "Mode estimate σ̂ over time", fig_modes(c)),
        _figure("theta", "Parameter estimates θ̂ over time", fig_theta(c)),
        _figure("plane", "θ̂ in the parameter plane", fig_plane(c)),
    ]
    if a.x_hat is not None:
        parts.append(_figure("state", "Continuous state x̂ (hybrid observer)", fig_observer(c)))
    else:
        parts.append(
            "<h2 id='state'>Continuous state x̂</h2><p>The hybrid observer was not run (no "
            "gains were given), so there is no x̂. To run it, make per-mode gains with "
            f"<code>slpv synth --config {esc(s['config'])} --out GAINS.json</code> and analyze "
            f"again with <code>--gains GAINS.json</code>.</p>"
        )
    parts += [
        _figure("excitation", "Excitation", fig_excitation(c)),
        _figure("log", "The log", fig_signals(c)),
        segments_section(s, names),
        truth_section(s, names),
        settings_section(s),
        boxes_section(s),
        observer_section(s, names),
        "<p class='note'>Written by slpv; self-contained (no scripts, no external resources). "
        "Tables show the values of summary.json (hover a number for its full precision).</p>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"

"""The report's figures (report.html): σ̂, θ̂ over time and in the parameter plane, x̂, the
excitation and the log, as inline SVG drawn from the Analysis arrays decimated to the pixel
(see `plots`); each figure returns its SVG and its caption."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.analysis import Analysis
from slpv_cli.report import plots
from slpv_cli.report.html_format import (
    COLUMNS,
    EST_COLOUR,
    GAP_FILL,
    INK_LIGHT,
    LEFT,
    MAX_POINTS,
    PLOT_W,
    RIGHT,
    STATUS_COLOUR,
    TRUE_COLOUR,
    WIDTH,
    count,
    deriv_label,
    deriv_unit,
    num,
    param_unit,
    pct,
    sub,
    text_colour,
    vec,
)
from slpv_cli.report.plots import F64, Frame, LegendItem, Svg, esc
from slpv_cli.spill import release, release_all
from slpv_cli.types import Candidate

# --------------------------------------------------------------------------- shared context


class FigureContext:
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
        self.truth: npt.NDArray[np.int16] | None = a.truth_index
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

    def decimate(
        self, v: F64, hide: npt.NDArray[np.bool_] | None = None, positive: bool = False
    ) -> tuple[F64, F64]:
        """v (NaN where `hide`, and where v ≤ 0 when `positive`) decimated to the pixel
        columns, block by block: a spilled array is read a block at a time, its pages released
        after each (spill.py), and no log-long temporary is made."""

        def values(k: slice) -> F64:
            vb = np.array(v[k], dtype=np.float64)
            if hide is not None:
                vb[hide[k]] = np.nan
            if positive:
                vb[~(vb > 0)] = np.nan
            return vb

        return plots.minmax_decimate_blocks(
            self.t,
            values,
            COLUMNS,
            (self.t0, self.t1),
            after_block=lambda: release(self.t, v) if hide is None else release(self.t, v, hide),
        )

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


def axis_range(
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


def fig_signals(c: FigureContext) -> tuple[str, str]:
    sig = c.a.signals
    ph = 120.0
    svg = Svg(WIDTH, 44 + 2 * ph + 14 + 46, "f-sig", "input u and output y over time")
    items = [LegendItem("u (log, on the grid)", INK_LIGHT), LegendItem("y (log)", plots.INK)]
    if sig.gaps:
        items.append(LegendItem("gap (not bridged)", GAP_FILL, "rect"))
    top = c.legend_y(svg, items) + 4
    for k, (v, name, colour) in enumerate(((sig.u, "u", INK_LIGHT), (sig.y, "y", plots.INK))):
        tt, vv = c.decimate(v, hide=sig.missing)
        y0, y1, _ = axis_range([vv])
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


def fig_theta(c: FigureContext) -> tuple[str, str]:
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
        y0, y1, clipped = axis_range([vv], must)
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


def fig_plane(c: FigureContext) -> tuple[str, str]:
    a = c.a
    i, j, score, disjoint = best_pair(c.lo, c.hi, c.delta)
    pi, pj = c.params[i], c.params[j]
    x, y = a.ls.theta[:, i], a.ls.theta[:, j]
    done = lambda: release(x, y)  # noqa: E731  (a block's pages of the spilled θ̂)
    idx, finite = plots.thin_points_blocks(x, y, MAX_POINTS, after_block=done)
    W, H = 760.0, 600.0
    svg = Svg(W, H, "f-plane", f"theta-hat in the ({pi}, {pj}) plane with the mode boxes")
    items = [LegendItem(f"σ̂ = {nm}", plots.mode_colour(k), "dot") for k, nm in enumerate(c.names)]
    items.append(LegendItem("σ̂ undefined", plots.UNDEFINED, "dot"))
    items.append(LegendItem("Ωσ", "#666666", "rect", 0.35))
    items.append(LegendItem("Ωσδ", "#666666", "hatch"))
    top = plots.legend(svg, items, 84, 18, W - 20) + 6
    xs = plots.take_sorted(x, idx, after_block=done)
    ys = plots.take_sorted(y, idx, after_block=done)
    mx = [float(c.lo[:, i].min() - c.delta), float(c.hi[:, i].max() + c.delta)]
    my = [float(c.lo[:, j].min() - c.delta), float(c.hi[:, j].max() + c.delta)]
    x0, x1, cx = axis_range([xs], mx, 0.001)
    y0, y1, cy = axis_range([ys], my, 0.001)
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
    sig = plots.take_sorted(a.sigma, idx, after_block=lambda: release(a.sigma))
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
        f"{count(idx.size)} of the {count(finite)} valid θ̂ (uniform stride plus the extreme "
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


def fig_modes(c: FigureContext) -> tuple[str, str]:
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
        release_all()  # the spilled codes' pages the runs read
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
                        text_colour(plots.mode_colour(k)),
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
    masks: dict[str, Callable[[], npt.NDArray[np.bool_]]] = {  # made one at a time
        "ambiguous": lambda: a.candidate == Candidate.AMBIGUOUS,
        "unfit": lambda: a.candidate == Candidate.NO_BOX,
        "nowin": lambda: ~a.ls.complete,
    }
    for key, mask in masks.items():
        ly, lh = rows[key]
        svg.add(plots.span_rects(fr, *plots.mask_spans(c.t, mask(), c.t1), ly, lh, STATUS_COLOUR))
        release_all()  # the spilled labels' pages the mask read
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


def fig_observer(c: FigureContext) -> tuple[str, str]:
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
            tt, vv = c.decimate(a.signals.y, hide=a.signals.missing)
            series.append((tt, vv, INK_LIGHT, 0.9, 1.0))
        if truth is not None:
            tt, vv = c.decimate(truth[:, k])
            series.append((tt, vv, TRUE_COLOUR, 3.6, 0.55))
        tt, vv = c.decimate(a.x_hat[:, k])
        series.append((tt, vv, EST_COLOUR, 1.1, 1.0))
        y0, y1, _ = axis_range([s[1] for s in series])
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


def fig_excitation(c: FigureContext) -> tuple[str, str]:
    a = c.a
    t1, v1 = c.decimate(a.ls.eta1, positive=True)
    t2, v2 = c.decimate(a.ls.eta2, positive=True)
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

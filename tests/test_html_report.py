"""DIR/report.html: a self-contained page built from the Analysis and the summary dict.

Checks: the HTML parses with balanced tags, references nothing on the network, shows the
summary's segments and δ, has one <svg> per plot, escapes user strings, stays light for a
1-hour 3.6 M-sample log; `minmax_decimate` keeps every extreme per pixel column and breaks the
line at NaN; a headless Chromium (when installed) renders a non-blank page with the mode colours.
"""

from __future__ import annotations

import copy
import dataclasses
import html.parser
import os
import re
import shutil
import struct
import subprocess
import time
import zlib
from pathlib import Path
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
import polars as pl
import pytest
from conftest import PaperRuns, make_config, sim_columns

from slpv_cli.analysis import LogNote
from slpv_cli.config import Config
from slpv_cli.ident.windowed_ls import WindowedLS
from slpv_cli.modes.algorithm1 import accuracy, segments, spans
from slpv_cli.pipeline import Analysis, analyze
from slpv_cli.report.html_report import best_pair, render_report
from slpv_cli.report.plots import PALETTE, categorical_runs, minmax_decimate, thin_points
from slpv_cli.report.summary import build_summary
from slpv_cli.signal.grid import to_grid
from slpv_cli.types import Candidate, Gap, RawLog

F64 = npt.NDArray[np.float64]

# gains for the paper system (the paper's L(1), L(2)), rows in the config's mode order
PAPER_GAINS = np.array([[161.1886, 312.2134, -86.8298], [115.1206, 212.3914, -103.4344]])

VOID = {"meta", "br", "hr", "img", "input", "link", "col", "area", "base", "wbr", "source"}


# ------------------------------------------------------------------------------ HTML checking


class _Checker(html.parser.HTMLParser):
    """Balanced tags (void elements aside), the tables' rows as cell texts, every attribute."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.rows: list[list[str]] = []
        self._row: list[str] | None = None
        self._cell: list[str] | None = None
        self.svg_count = 0
        self.tags: dict[str, int] = {}
        self.attrs: list[tuple[str, str]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags[tag] = self.tags.get(tag, 0) + 1
        self.attrs += [(k, v or "") for k, v in attrs]
        if tag == "svg":
            self.svg_count += 1
        if tag == "tr":
            self._row = []
        if tag in ("td", "th"):
            self._cell = []
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags[tag] = self.tags.get(tag, 0) + 1
        self.attrs += [(k, v or "") for k, v in attrs]

    def handle_endtag(self, tag: str) -> None:
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
            return
        self.stack.pop()
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        if tag == "tr" and self._row is not None:
            self.rows.append(self._row)
            self._row = None

    def handle_data(self, data: str) -> None:
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def check_html(doc: str) -> _Checker:
    assert doc.startswith("<!DOCTYPE html>")
    p = _Checker()
    p.feed(doc)
    p.close()
    assert not p.errors, p.errors[:5]
    assert p.stack == [], f"unclosed tags: {p.stack[:10]}"
    return p


def network_refs(doc: str) -> list[str]:
    stripped = doc.replace('xmlns="http://www.w3.org/2000/svg"', "")
    return re.findall(r"https?://\S{0,40}", stripped)


def assert_report(doc: str, s: dict[str, Any], plots: int) -> _Checker:
    p = check_html(doc)
    assert network_refs(doc) == []
    for tag in ("script", "link", "img", "iframe", "object", "embed"):
        assert p.tags.get(tag, 0) == 0, tag
    assert not any(k in ("src", "href") and not v.startswith("#") for k, v in p.attrs)
    assert "@import" not in doc and "url(http" not in doc
    assert p.svg_count == plots
    assert "@media print" in doc and "break-inside: avoid" in doc
    # segments table: one row per segment (first 200), numbers as the summary has them
    seg_rows = [r for r in p.rows if len(r) == 5 and r[0].isdigit()]
    shown = s["segments"][:200]
    assert len(seg_rows) == len(shown)
    for row, g in zip(seg_rows, shown, strict=True):
        assert row[1] == g["mode"]
        assert row[2] == format(g["start"], ".6g")
        assert row[3] == format(g["end"], ".6g")
    # δ as in the summary: printed and exact
    assert format(s["delta"], ".6g") in doc
    assert repr(s["delta"]) in doc
    for w in s["warnings"]:
        assert w.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;") in doc
    return p


# ------------------------------------------------------------------------------ runs


def _signals(cols: dict[str, np.ndarray], cfg: Config, states: bool) -> Any:
    n = cfg.n
    raw = RawLog(
        source="simulated",
        fmt="array",
        t=np.asarray(cols["t"], dtype=np.float64),
        u=np.asarray(cols["u"], dtype=np.float64),
        y=np.asarray(cols["y"], dtype=np.float64),
        truth=np.asarray(cols["sigma"]).astype(object),
        truth_states=np.column_stack([cols[f"x{i}"] for i in range(n)]) if states else None,
    )
    return to_grid(raw, cfg.signals.sample_time, cfg.signals.max_gap)


@pytest.fixture(scope="module")
def observer_run(paper_runs: PaperRuns) -> tuple[Analysis, dict[str, Any]]:
    """The 40 s paper log with the true states, analyzed with the paper's gains."""
    doc = paper_runs.doc()
    cfg = make_config(doc)
    a = analyze(cfg, _signals(sim_columns(doc), cfg, states=True), PAPER_GAINS)
    return a, build_summary(a, "paper40.csv")


@pytest.fixture(scope="module")
def gap_run(paper_runs: PaperRuns) -> tuple[Analysis, dict[str, Any]]:
    _, a = paper_runs.get("gap", gaps=[[20.0, 21.5]])
    return a, build_summary(a, "paper_gap.csv")


def test_report_with_observer(observer_run: tuple[Analysis, dict[str, Any]]) -> None:
    a, s = observer_run
    assert a.x_hat is not None and "rmse" in s["observer"]
    doc = render_report(a, s)
    p = assert_report(doc, s, plots=6)
    text = "".join(p.text)
    for v in s["observer"]["gains"]["1"]:
        assert format(v, ".6g") in text
    assert format(s["observer"]["rmse"][0], ".4g") in text
    assert format(s["truth"]["switches"][0]["delay"], ".4g") in text  # the switch table
    assert "observer was not run" not in text
    assert "(a1, b0) plane" in text  # the pair that best separates the paper's boxes


def test_report_without_observer_and_with_a_gap(gap_run: tuple[Analysis, dict[str, Any]]) -> None:
    a, s = gap_run
    assert a.x_hat is None and s["log"]["gaps"]
    doc = render_report(a, s)
    p = assert_report(doc, s, plots=5)
    text = " ".join(p.text)
    assert "observer was not run" in text and "slpv synth" in text and "--gains" in text
    assert any("gap in the log" in w for w in s["warnings"])


def test_report_three_modes_and_escaping(three_mode_doc: dict[str, Any]) -> None:
    """User strings (mode names, paths) are escaped everywhere, in tables and in the SVGs."""
    doc = copy.deepcopy(three_mode_doc)
    evil = {"slow": "<b>slow</b>", "mid": 'mid & "q"', "fast": "fast'<script>"}
    for table in (doc["modes"], doc["simulation"]["modes"], doc["simulation"]["schedule"]):
        for item in table:
            key = "name" if "name" in item else "mode"
            item[key] = evil[item[key]]
    cfg = make_config(doc)
    a = analyze(cfg, _signals(sim_columns(doc), cfg, states=False))
    s = build_summary(a, "log <i>&</i>.csv")
    html = render_report(a, s)
    assert_report(html, s, plots=5)
    assert "<b>slow</b>" not in html and "<script>" not in html and "<i>&</i>" not in html
    assert "&lt;b&gt;slow&lt;/b&gt;" in html and "mid &amp; &quot;q&quot;" in html
    assert "log &lt;i&gt;&amp;&lt;/i&gt;.csv" in html
    for colour in PALETTE[:3]:
        assert colour in html


# ------------------------------------------------------------------------------ long log


def tile_analysis(a: Analysis, samples: int) -> tuple[Analysis, dict[str, Any]]:
    """A `samples`-long Analysis made by repeating a short one (no pipeline run), with a gap and
    an untrusted span put in; segments, spans, accuracy and summary recomputed from the arrays."""
    sig = a.signals
    N0 = sig.t.size
    reps = -(-samples // N0)

    def tile(x: np.ndarray) -> np.ndarray:
        return np.tile(x, (reps,) + (1,) * (x.ndim - 1))[:samples].copy()

    h = sig.h
    t = sig.t[0] + np.arange(samples) * h
    theta, eta1, eta2 = tile(a.ls.theta), tile(a.ls.eta1), tile(a.ls.eta2)
    valid, complete = tile(a.ls.valid), tile(a.ls.complete)
    sigma, cand = tile(a.sigma), tile(a.candidate)
    missing = np.zeros(samples, dtype=bool)
    g0, g1 = samples // 3, samples // 3 + 2000  # a 2 s gap
    missing[g0:g1] = True
    bad = slice(g0, g1 + a.window_samples + a.transient_samples)
    theta[bad] = np.nan
    eta1[bad] = np.nan
    eta2[bad] = np.nan
    valid[bad] = False
    complete[bad] = False
    cand[bad] = -3
    sigma[bad] = -1
    u0 = 2 * samples // 3  # 3 s of untrusted windows
    untrusted = np.zeros(samples, dtype=bool)
    untrusted[u0 : u0 + 3000] = True
    theta[untrusted] = np.nan
    valid[untrusted] = False
    cand[untrusted] = -3
    sigma[untrusted] = -1
    assert sig.truth is not None
    truth = sig.truth.gather(np.tile(np.arange(N0), reps)[:samples])
    signals = dataclasses.replace(
        sig,
        t=t,
        u=tile(sig.u),
        y=np.where(missing, np.nan, tile(sig.y)),
        missing=missing,
        gaps=(Gap(float(t[g0 - 1]), float(t[g1])),),
        raw_samples=samples,
        truth=truth,
        truth_states=None if sig.truth_states is None else tile(sig.truth_states),
    )
    names = a.mode_names
    lookup = {nm: k for k, nm in enumerate(names)}
    truth_idx = truth.replace_strict(lookup, default=-1, return_dtype=pl.Int64).to_numpy()
    settle = a.config.window + a.filter.xi + 3 * h
    x_hat = None if a.x_hat is None else tile(a.x_hat)
    if x_hat is not None:
        x_hat[missing] = np.nan
    long = dataclasses.replace(
        a,
        signals=signals,
        ls=WindowedLS(theta=theta, eta1=eta1, eta2=eta2, valid=valid, complete=complete),
        sigma=sigma,
        candidate=cand,
        segments=segments(sigma, t, h, names),
        unfit_spans=spans(cand == Candidate.NO_BOX, t, h),
        untrusted_spans=spans(untrusted, t, h),
        accuracy=accuracy(sigma, truth_idx, t, settle, names),
        x_hat=x_hat,
        warnings=[*a.warnings, LogNote("synthetic 1-hour log for the report size test")],
    )
    return long, build_summary(long, "one_hour.csv")


def test_report_of_a_one_hour_log_is_light(observer_run: tuple[Analysis, dict[str, Any]]) -> None:
    a, s = tile_analysis(observer_run[0], 3_600_000)
    assert len(s["segments"]) > 200  # exercises the "… N more" row
    start = time.perf_counter()
    doc = render_report(a, s)
    elapsed = time.perf_counter() - start
    size = len(doc.encode("utf-8"))
    print(f"\n1-hour report: {size / 1e6:.2f} MB, rendered in {elapsed:.2f} s")
    assert size < 5_000_000  # speed is measured by bench/, not asserted here
    p = assert_report(doc, s, plots=6)
    assert any(r and r[0].startswith("…") and "more" in r[0] for r in p.rows)


# ------------------------------------------------------------------------------ decimation


def _columns_of(t: F64, columns: int) -> npt.NDArray[np.int64]:
    """Independent column assignment: the same equal-width cut of [t0, t_end]."""
    span = t[-1] - t[0]
    edges = t[0] + span * np.arange(1, columns) / columns
    return np.searchsorted(edges, t, side="right").astype(np.int64)


def _check_decimation(t: F64, v: F64, columns: int, fallback: bool = False) -> None:
    to, vo = minmax_decimate(t, v, columns)
    assert to.shape == vo.shape
    brk = np.isnan(to)
    assert np.array_equal(brk, np.isnan(vo))
    assert not brk[0] and not brk[-1] and not (brk[1:] & brk[:-1]).any()
    finite = np.isfinite(v)
    # every output point is an original sample, in time order
    idx = np.searchsorted(t, to[~brk])
    assert np.array_equal(t[idx], to[~brk]) and np.array_equal(v[idx], vo[~brk])
    assert np.all(np.diff(idx) > 0)
    breaks = int(brk.sum())
    if fallback:
        assert to.size <= 3 * columns
    else:
        assert to.size <= 2 * columns + 3 * breaks
        # one break per interior NaN run, and no line drawn across a NaN
        d = np.diff(np.concatenate([[0], (~finite).astype(np.int8), [0]]))
        runs_a, runs_b = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        first, last = np.flatnonzero(finite)[[0, -1]]
        interior = int(np.sum((runs_a > first) & (runs_b <= last)))
        assert breaks == interior
        pos = np.cumsum(~brk) - 1  # output point number → position in idx
        for k in range(1, to.size):
            if not brk[k] and not brk[k - 1]:
                i0, i1 = idx[pos[k - 1]], idx[pos[k]]
                assert finite[i0 : i1 + 1].all()
    # every column's extremes are kept
    col = _columns_of(t, columns)
    out_col = col[idx]
    for c in np.unique(col[finite]):
        sel = finite & (col == c)
        kept = vo[~brk][out_col == c]
        assert v[sel].min() in kept and v[sel].max() in kept


def test_minmax_decimate_keeps_every_extreme() -> None:
    rng = np.random.default_rng(1)
    for n, columns in ((50_000, 1000), (10_000, 37), (999, 1000), (5, 2), (1, 3)):
        t = np.sort(rng.uniform(0, 100, n)) if n > 1 else np.array([0.0])
        v = np.cumsum(rng.normal(size=n)) + 5 * (rng.random(n) < 0.001)
        _check_decimation(t, v, columns)


def test_minmax_decimate_breaks_at_nan() -> None:
    rng = np.random.default_rng(2)
    t = np.arange(200_000) * 1e-3
    v = np.sin(7 * t) + rng.normal(scale=0.1, size=t.size)
    v[:500] = np.nan  # leading NaN: no break
    v[50_000:52_000] = np.nan  # gaps shorter and longer than a column
    v[90_000:90_010] = np.nan
    v[120_000] = np.inf
    v[-300:] = np.nan  # trailing: no break
    _check_decimation(t, v, 1000)
    to, _ = minmax_decimate(t, v, 1000)
    assert np.isnan(to).sum() == 3


def test_minmax_decimate_flicker_is_bounded() -> None:
    t = np.arange(100_000) * 1.0
    v = np.cos(t / 500)
    v[::3] = np.nan
    _check_decimation(t, v, 500, fallback=True)


def test_minmax_decimate_edge_cases() -> None:
    e = np.empty(0)
    assert minmax_decimate(e, e, 10)[0].size == 0
    t = np.arange(10.0)
    assert minmax_decimate(t, np.full(10, np.nan), 4)[0].size == 0
    _, vo = minmax_decimate(np.zeros(4), np.array([3.0, 1.0, 4.0, 1.0]), 5)  # zero time span
    assert sorted(vo.tolist()) == [1.0, 4.0]
    with pytest.raises(ValueError):
        minmax_decimate(t, t[:5], 4)


def test_thin_points_keeps_extremes() -> None:
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=100_000), rng.normal(size=100_000)
    ok = np.flatnonzero(rng.random(100_000) < 0.9)
    keep = thin_points(ok, x, y, 5000)
    assert keep.size <= 5004 and np.all(np.isin(keep, ok))
    for arr in (x, y):
        assert ok[np.argmin(arr[ok])] in keep and ok[np.argmax(arr[ok])] in keep


def test_categorical_runs_exact_and_per_column() -> None:
    t = np.arange(1000.0)
    codes = np.repeat([0, 1, -1, 0], 250)
    a, b, c = categorical_runs(t, codes, 1000.0, 100)
    assert c.tolist() == [0, 1, -1, 0] and a.tolist() == [0, 250, 500, 750]
    assert b.tolist() == [250, 500, 750, 1000]
    flicker = np.where(np.arange(1000) % 10 == 0, 1, 0)  # 200 runs > 50 columns
    a, b, c = categorical_runs(t, flicker, 1000.0, 50)
    assert c.tolist() == [0] and b.tolist() == [1000.0]


def test_best_pair_for_the_paper_boxes() -> None:
    lo = np.array([[-7, -3, -12, 3], [-13, -7, -20, 13]], dtype=float)
    hi = np.array([[-3, -1, -6, 5], [-9, -5, -14, 15]], dtype=float)
    i, j, score, disjoint = best_pair(lo, hi, 3.8)
    assert (i, j) == (1, 3) and score == pytest.approx(8 / 12) and disjoint
    assert not best_pair(lo, hi, 5.0)[3]


# ------------------------------------------------------------------------------ Chromium


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@numba.njit(cache=False)
def _unfilter(raw: npt.NDArray[np.uint8], ch: int) -> npt.NDArray[np.uint8]:
    h, stride = raw.shape[0], raw.shape[1] - 1
    out = np.zeros((h, stride), dtype=np.uint8)
    for y in range(h):
        f = raw[y, 0]
        for x in range(stride):
            a = np.int64(out[y, x - ch]) if x >= ch else 0
            b = np.int64(out[y - 1, x]) if y > 0 else 0
            c = np.int64(out[y - 1, x - ch]) if (x >= ch and y > 0) else 0
            if f == 0:
                pred = 0
            elif f == 1:
                pred = a
            elif f == 2:
                pred = b
            elif f == 3:
                pred = (a + b) >> 1
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                pred = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
            out[y, x] = (np.int64(raw[y, x + 1]) + pred) & 255
    return out


def png_pixels(path: Path) -> npt.NDArray[np.uint8]:
    """A tiny PNG decoder (8-bit RGB/RGBA, no interlace): zlib + the five row filters."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat = 8, b""
    w = h = ch = 0
    while pos < len(data):
        (ln,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + ln]
        pos += 12 + ln
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, lace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and lace == 0 and ctype in (2, 6)
            ch = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, w * ch + 1)
    return _unfilter(raw, ch).reshape(h, w, ch)[:, :, :3]


# CI installs chromium (.ci/run): there a missing browser is a failure, not a skip
@pytest.mark.skipif(
    chromium() is None and os.environ.get("CI") != "true", reason="chromium is not installed"
)
def test_chromium_renders_the_report(
    observer_run: tuple[Analysis, dict[str, Any]], tmp_path: Path
) -> None:
    a, s = observer_run
    report = tmp_path / "report.html"
    report.write_text(render_report(a, s), encoding="utf-8")
    shot = tmp_path / "shot.png"
    exe = chromium()
    assert exe is not None
    common = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]
    subprocess.run(
        [*common, f"--screenshot={shot}", "--window-size=1280,4000", report.as_uri()],
        check=True,
        capture_output=True,
        timeout=120,
    )
    assert shot.exists() and shot.stat().st_size > 50_000  # a blank page is a few kB
    px = png_pixels(shot)
    assert px.shape[:2] == (4000, 1280)
    colours = np.unique(px[::4, ::4].reshape(-1, 3), axis=0)
    assert len(colours) > 50
    found = {tuple(int(c[i : i + 2], 16) for i in (1, 3, 5)) for c in PALETTE[:2]}
    present = {tuple(int(v) for v in c) for c in colours}
    assert found <= present, "the mode colours are not on the page"
    dom = subprocess.run(
        [*common, "--dump-dom", report.as_uri()],
        check=True,
        capture_output=True,
        timeout=120,
        text=True,
    ).stdout
    assert dom.count("<svg") == 6 and dom.count("<path") > 50


@pytest.mark.parametrize("seed", range(40))
def test_minmax_decimate_by_blocks_is_the_whole_series(seed: int) -> None:
    """Blocks of a few samples to a few columns: the same points as one pass, with runs of NaN
    across block and column edges, ±inf, ties (rounded values), the flicker branch (more NaN
    runs than columns) and a range wider than the series."""
    from slpv_cli.report.plots import minmax_decimate_blocks

    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 5000))
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    v = np.round(rng.normal(size=n), seed % 3)
    runs, longest = [(0, 1), (30, 40), (2000, 3)][seed % 3]
    for a in rng.integers(0, n, runs):
        v[a : a + int(rng.integers(1, longest + 1))] = np.nan
    if seed % 4 == 3:
        v[rng.integers(0, n, 5)] = np.inf
    columns = int(rng.choice([3, 17, 100, 400]))
    block = int(rng.choice([7, 50, 333, 1024]))
    t_range = None if seed % 2 else (float(t[0]) - 5.0, float(t[-1]) + 5.0)
    whole = minmax_decimate(t, v, columns, t_range)
    calls: list[int] = []
    blocks = minmax_decimate_blocks(
        t, lambda k: v[k], columns, t_range, block, after_block=lambda: calls.append(1)
    )
    for a, b in zip(whole, blocks, strict=True):
        np.testing.assert_array_equal(a, b)
    # two passes over every block, then a release per block that holds a block's extreme, for
    # its time and for its value
    blocks_n = -(-n // block)
    if n <= block:
        assert not calls
    else:
        assert 2 * blocks_n < len(calls) <= 4 * blocks_n


@pytest.mark.parametrize("seed", range(12))
def test_thin_points_by_blocks_is_thin_points(seed: int) -> None:
    from slpv_cli.report.plots import thin_points_blocks

    rng = np.random.default_rng(seed)
    n = int(rng.integers(10, 20_000))
    x, y = np.round(rng.normal(size=(2, n)), 1)
    x[rng.integers(0, n, n // 7)] = np.nan
    y[rng.integers(0, n, n // 9)] = np.inf
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    max_points = int(rng.choice([5, 100, 5000]))
    got, finite = thin_points_blocks(x, y, max_points, int(rng.choice([3, 97, 4096])))
    np.testing.assert_array_equal(got, thin_points(ok, x, y, max_points))
    assert finite == ok.size


def test_take_sorted_is_fancy_indexing_block_by_block() -> None:
    from slpv_cli.report.plots import take_sorted

    rng = np.random.default_rng(3)
    for dtype in (np.float64, np.int16, np.bool_):
        arr = rng.integers(-5, 5, 10_000).astype(dtype)
        for size in (0, 1, 7, 3000):
            at = np.sort(rng.integers(0, arr.size, size))
            calls = [0]

            def count(calls: list[int] = calls) -> None:
                calls[0] += 1

            got = take_sorted(arr, at, block=333, after_block=count)
            assert got.dtype == arr.dtype
            np.testing.assert_array_equal(got, arr[at])
            assert calls[0] == np.unique(at // 333).size

"""`slpv init`: read a log, draft a config from it (draft/*), validate it and write it atomically.

The choices are made by the pure modules of `slpv_cli.draft`; this module reads the signals,
runs the trial identification with the project's own filter and LS, and writes the file.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slpv_cli.config import SignalsConfig, parse_config
from slpv_cli.draft.boxes import placeholder_boxes
from slpv_cli.draft.pick import Pick, pick_signals
from slpv_cli.draft.render import Draft, Line, render
from slpv_cli.draft.timing import Timing, default_max_gap, sample_time, suggest_max_gap, timing
from slpv_cli.draft.tuning import (
    MIN_EXCITED,
    Trial,
    suggest_cutoff,
    trial,
    window_ceiling,
    window_start,
)
from slpv_cli.errors import ConfigError, DataError, LogError, SlpvError
from slpv_cli.filter_design import filter_lambdas, transient
from slpv_cli.ident.discretization_rule import choose_discretization
from slpv_cli.io.atomic import check_writable, write_text
from slpv_cli.io.read_log import inspect_log, read_log
from slpv_cli.signal.grid import max_gap_text, to_grid
from slpv_cli.types import RawLog, param_names

NO_TIME_STEP = 1.0  # a CSV without a time column: rows are taken 1 s apart until told otherwise
MIN_SAMPLES = 20  # on the common grid: below this no window can be judged
MAX_TRIES = 8  # pairs of candidates read before giving up on a non-constant pair


@dataclass(frozen=True)
class InitOptions:
    u: str | None = None
    y: str | None = None
    n: int = 1
    m: int = 0
    modes: int = 2
    force: bool = False


def _r(x: float, digits: int = 3) -> float:
    return float(f"{x:.{digits}g}")


def _signals_cfg(pick: Pick, u: str, y: str) -> SignalsConfig:
    return SignalsConfig(
        u=u,
        y=y,
        time=pick.time,
        sample_time=None if pick.time else NO_TIME_STEP,
        max_gap=None,
        truth=None,
        truth_states=(),
    )


def _read_pair(log: Path, pick: Pick, opts: InitOptions) -> tuple[str, str, RawLog, list[str]]:
    """Read u and y; when they were not given, skip candidates that are constant in the log."""
    notes: list[str] = []
    us = [pick.u] if opts.u else [pick.u, *pick.u_candidates]
    ys = [pick.y] if opts.y else [pick.y, *pick.y_candidates]
    tries = 0
    iu = iy = 0
    while True:
        u, y = us[iu], ys[iy]
        raw = read_log(log, _signals_cfg(pick, u, y))
        tries += 1
        flat_u = not np.ptp(raw.u[np.isfinite(raw.u)]) > 0 if raw.u.size else True
        flat_y = not np.ptp(raw.y[np.isfinite(raw.y)]) > 0 if raw.y.size else True
        if not (flat_u or flat_y) or tries >= MAX_TRIES:
            break
        moved = False
        if flat_u and iu + 1 < len(us):
            notes.append(f"{u} is constant in the log: not used as u")
            iu += 1
            moved = True
        if flat_y and iy + 1 < len(ys):
            notes.append(f"{y} is constant in the log: not used as y")
            iy += 1
            moved = True
        while us[iu] == ys[iy] and iy + 1 < len(ys):
            iy += 1
        if not moved:
            break
    if flat_u or flat_y:
        which = u if flat_u else y
        notes.append(f"{which} is constant in the log: it cannot identify anything")
    return u, y, raw, notes


def _others(label: str, paths: list[str]) -> list[str]:
    if not paths:
        return []
    shown = paths[:8]
    more = (
        f" (and {len(paths) - len(shown)} more: `slpv inspect --paths`)" if len(paths) > 8 else ""
    )
    return [f"other candidates for {label}: " + ", ".join(shown) + more]


def _pct(x: float) -> str:
    return "0 %" if abs(x) < 1e-6 else f"{100 * x:.3g} %"


def _timing_text(name: str, tm: Timing) -> str:
    return (
        f"{name}: {tm.count} samples, median interval {tm.median_dt:.4g} s, longest "
        f"{tm.max_dt:.4g} s, jitter {_pct(tm.jitter)}"
    )


def draft(log: Path, opts: InitOptions) -> Draft:
    """Everything `slpv init` decides about `log`, with the reasons (no file is written)."""
    if opts.m >= opts.n:
        raise ConfigError(f"--m: m = {opts.m} must be smaller than n = {opts.n} (proper system)")
    if opts.modes < 2:
        raise ConfigError(f"--modes: {opts.modes} given, at least 2 modes are needed")
    info = inspect_log(log)
    pick = pick_signals(info, opts.u, opts.y)
    u, y, raw, notes = _read_pair(log, pick, opts)
    reason = {
        "u": "given" if opts.u else "likeliest by name",
        "y": "given" if opts.y else "likeliest by name",
    }
    pick = pick_signals(info, u, y)
    tu = timing(raw.t if raw.u_t is None else raw.u_t)
    ty = timing(raw.t)
    n, m = opts.n, opts.m
    p, r = max(n, m + 1), n + m + 1
    warnings: list[str] = []
    no_time = pick.time is None
    if no_time:
        h = NO_TIME_STEP
        h_why = (
            f"the log has no time column: rows are taken {NO_TIME_STEP:g} s apart. SET THE REAL "
            "SAMPLE TIME (the cut-off and window below are in units of this one)"
        )
        gap, gap_why = None, "no time column: there are no gaps"
    else:
        h = sample_time(tu, ty)
        h_why = (
            "grid step, s: the faster signal's typical interval ("
            + "; ".join([_timing_text("u", tu), _timing_text("y", ty)])
            + ")"
        )
        gap, gap_why = suggest_max_gap(h, tu, ty)
    hold = not no_time and tu.event_driven
    policy = "hold" if hold or raw.fmt != "csv" else "linear"
    sig = to_grid(raw, h, gap, policy)
    duration = float(sig.t[-1] - sig.t[0])
    if sig.t.size < MIN_SAMPLES:
        raise DataError(
            f"{log}: u and y share only {sig.t.size} samples of {h:.3g} s ({duration:.3g} s); "
            f"a first config needs at least {MIN_SAMPLES}"
        )
    cut = suggest_cutoff(sig.y, h, p, duration)
    # the config's own defaults (discretization, ξ, excitation limits) for the trial
    probe = _doc(pick, h, gap, hold, n, m, cut.cutoff, None, [])
    base = parse_config(probe, Path("<draft>"))
    lambdas = filter_lambdas(base.filter)
    xi = transient(base)
    t_win, t_why = window_start(sig.u, h, duration, cut.cutoff, xi, r)
    ceiling = window_ceiling(duration, xi)
    tried: list[Trial] = []
    if ceiling <= xi:
        warnings.append(
            f"the log spans {duration:.4g} s: too short for a window longer than the filter "
            f"transient ξ = {xi:.3g} s; `slpv analyze` will refuse it"
        )
        t_win = _r(max(1.5 * xi, 2 * r * h), 4)
    else:
        t_win = min(t_win, ceiling)
        disc = str(base.filter.discretization)
        if disc == "auto":
            disc, _ = choose_discretization(lambdas, h, n)
        while True:
            tr = trial(sig.y, sig.u, sig.missing, h, lambdas, disc, n, m,
                       t_win, xi, base.min_excitation, base.max_condition)  # fmt: skip
            tried.append(tr)
            if tr.fraction >= MIN_EXCITED or t_win >= ceiling:
                break
            t_win = min(1.5 * t_win, ceiling)
    best = max(tried, key=lambda t: (t.fraction, -t.window)) if tried else None
    ident_notes: list[str] = []
    if best is not None:
        t_win = best.window
        if best.window > tried[0].window:
            t_why += f"; lengthened to {t_win:.3g} s by the excitation check"
        elif len(tried) > 1:
            t_why += "; longer windows were tried and were not better excited"
        ident_notes += [
            f"trial run (this filter, T = {tr.window:.3g} s): {100 * tr.fraction:.3g} % of "
            f"{tr.complete} complete windows excited (eta1 > 0)"
            + (f", median eta1 = {tr.eta1_median:.3g}" if tr.eta1_median is not None else "")
            for tr in tried
        ]
        if best.complete == 0:
            warnings.append(
                f"no window of T = {t_win:.3g} s is free of gaps ({max_gap_text(sig)}); raise "
                "signals.max_gap if the silences are normal"
            )
        elif best.excited == 0:
            warnings.append(
                f"no window is exciting (eta1 > 0) with these signals and n = {n}, m = {m}: "
                "choose another u / y, a lower n, or a log where u varies more"
            )
    t_win = _r(t_win, 3)
    if t_win <= xi:
        t_win = _r(xi * 1.05 + h, 3)
    names = param_names(n, m)
    theta = best.theta if best is not None else np.empty((0, r))
    boxes = placeholder_boxes(theta, names, opts.modes)
    doc = _doc(pick, h, gap, hold, n, m, cut.cutoff, t_win, boxes)
    parse_config(doc, Path("<draft>"))  # the draft must validate
    return Draft(
        log=str(log),
        fmt=info.format,
        model=[
            Line("n", n, "order of the output derivative y^(n) (slpv init --n N to change)"),
            Line("m", m, "order of the input derivative (m < n)"),
        ],
        signals=_signal_lines(
            pick,
            reason,
            h,
            h_why,
            gap,
            gap_why,
            hold,
            _r(max(default_max_gap(h, tu), default_max_gap(h, ty))),
        ),
        signal_notes=_others("u", pick.u_candidates) + _others("y", pick.y_candidates) + notes,
        filter=[
            Line(
                "cutoff",
                cut.cutoff,
                f"rad/s: {cut.reason}. omega_c*h = {cut.cutoff * h:.3g}, filter order p = {p}, "
                f"transient xi = {xi:.3g} s",
            )
        ],
        identification=[Line("window", t_win, f"T, s: {t_why}")],
        ident_notes=ident_notes,
        boxes=boxes,
        warnings=warnings,
    )


def _signal_lines(
    pick: Pick,
    reason: dict[str, str],
    h: float,
    h_why: str,
    gap: float | None,
    gap_why: str,
    hold: bool,
    default_gap: float,
) -> list[Line]:
    lines = [
        Line("u", pick.u, f"input ({reason['u']})"),
        Line("y", pick.y, f"output ({reason['y']})"),
    ]
    if pick.time is not None:
        what = "log/receive time of each message" if pick.time == "log" else "time column"
        lines.append(Line("time", pick.time, what))
    if pick.time_unit is not None:  # written out, so a wrong guess is seen and set right here
        lines.append(Line("time_unit", pick.time_unit, "its unit, from its name or values"))
    lines.append(Line("sample_time", _r(h, 6), h_why))
    if gap is not None:
        lines.append(Line("max_gap", gap, f"s: {gap_why}"))
    else:
        lines.append(Line("# max_gap", default_gap, gap_why))
    if hold:
        lines.append(
            Line("u_interpolation", "hold", "u is published on change: held between its messages")
        )
    return lines


def _doc(
    pick: Pick,
    h: float,
    gap: float | None,
    hold: bool,
    n: int,
    m: int,
    cutoff: float,
    window: float | None,
    boxes: list[dict[str, list[float]]],
) -> dict[str, object]:
    """The config as a document (what the rendered text parses to)."""
    sig: dict[str, object] = {"u": pick.u, "y": pick.y, "sample_time": _r(h, 6)}
    if pick.time is not None:
        sig["time"] = pick.time
    if pick.time_unit is not None:
        sig["time_unit"] = pick.time_unit
    if gap is not None:
        sig["max_gap"] = gap
    if hold:
        sig["u_interpolation"] = "hold"
    names = param_names(n, m)
    if not boxes:  # a probe: any two disjoint boxes
        boxes = [{nm: [-2.0 + k, -1.5 + k] for nm in names} for k in range(2)]
    return {
        "model": {"n": n, "m": m},
        "signals": sig,
        "filter": {"cutoff": cutoff},
        "identification": {"window": window if window is not None else 1e9},
        "bound": {"method": "separable"},
        "modes": [{"name": f"placeholder_{k + 1}", **b} for k, b in enumerate(boxes)],
    }


def run_init(log: Path, out: Path, opts: InitOptions) -> tuple[Draft, str]:
    """Draft the config of `log` and write it to `out` (never over a file without --force)."""
    check_writable([out], opts.force, [log])
    d = draft(log, opts)
    text = render(d)
    try:
        parse_config(tomllib.loads(text), out)
    except (tomllib.TOMLDecodeError, SlpvError) as err:  # pragma: no cover - a bug, not the user
        raise LogError(f"{log}: the drafted config does not validate ({err})") from err
    write_text(out, text)
    return d, text

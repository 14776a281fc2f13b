"""Rich tables for the terminal, rendered from the same summary dict as summary.json."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table


def _f(x: Any, fmt: str = ".4g") -> str:
    return "—" if x is None else format(x, fmt)


def print_summary(console: Console, s: dict[str, Any], written: list[str]) -> None:
    log, flt, win = s["log"], s["filter"], s["window"]
    off = s.get("offline")
    if off is not None:
        params = s["model"]["parameters"]
        boxed = off.get("segment_theta") == "box"
        seg = Table(
            title=f"Mode segments (offline: past and future) — {log['path']}",
            caption="θ: the posterior within the mode's box" if boxed else None,
        )
        for col in ("#", "mode", "start [s]", "end [s]", "duration [s]", "θ ± stderr"):
            seg.add_column(col, justify="left" if col in ("mode", "θ ± stderr") else "right")
        rows = off["segments"][:40]
        for i, g in enumerate(rows):
            th, se = g["theta"], g["theta_stderr"]
            theta = "—" if th is None else ", ".join(f"{p} {th[p]:.3g}±{se[p]:.2g}" for p in params)
            seg.add_row(
                str(i),
                g["mode"],
                _f(g["start"], ".3f"),
                _f(g["end"], ".3f"),
                _f(g["end"] - g["start"], ".3f"),
                theta,
            )
        if len(off["segments"]) > len(rows):
            seg.add_row("…", f"{len(off['segments']) - len(rows)} more", "", "", "", "")
        console.print(seg)
    seg = Table(
        title=f"Mode segments (causal: the paper's Algorithm 1) — {log['path']}", show_lines=False
    )
    for col in ("#", "mode", "start [s]", "end [s]", "duration [s]"):
        seg.add_column(col, justify="right" if col != "mode" else "left")
    shown = s["segments"][: 40 if off is None else 12]
    for i, g in enumerate(shown):
        seg.add_row(
            str(i),
            g["mode"],
            _f(g["start"], ".3f"),
            _f(g["end"], ".3f"),
            _f(g["end"] - g["start"], ".3f"),
        )
    if len(s["segments"]) > len(shown):
        seg.add_row("…", f"{len(s['segments']) - len(shown)} more", "", "", "")
    console.print(seg)

    key = Table(title="Key figures", show_header=False)
    key.add_column("what")
    key.add_column("value")
    key.add_row(
        "samples",
        f"{log['samples']} × {log['sample_time']:g} s = {log['duration']:.4g} s"
        f" ({len(log['gaps'])} gaps)",
    )
    key.add_row(
        "filter",
        f"λ = [{', '.join(f'{v:.5g}' for v in flt['lambdas'])}], "
        f"{flt['discretization']}, ξ = {flt['xi']:.4g} s, ‖f‖1 = {flt['f_l1']:.4g}",
    )
    key.add_row(
        "window",
        f"T = {win['T']:g} s, valid {100 * win['valid_fraction']:.1f} %, "
        f"η1 min {_f(win['eta1_min'])}, η2 max {_f(win['eta2_max'])}",
    )
    b = s["bound"]
    key.add_row("δ", f"{s['delta']:.4g} ({b['method']})")
    tf = s["time_fraction"]
    modes = ", ".join(f"{k}: {100 * v:.1f} %" for k, v in tf["modes"].items())
    key.add_row("time in mode", f"{modes}; undecided {100 * tf['undecided']:.1f} %")
    key.add_row("θ̂ ambiguous / unfit", f"{100 * tf['ambiguous']:.1f} % / {100 * tf['unfit']:.1f} %")
    if "truth" in s:
        tr = s["truth"]
        delays = [w["delay"] for w in tr["switches"] if w["delay"] is not None]
        missed = sum(1 for w in tr["switches"] if not w["detected"])
        key.add_row(
            "accuracy",
            f"{_pct(tr['accuracy'])} outside {tr['excluded_after_switch']:.4g}"
            f" s after switches ({_pct(tr['accuracy_all'])} overall)",
        )
        if tr["switches"]:
            key.add_row(
                "detection delay",
                f"max {_f(max(delays) if delays else None, '.3f')} s, "
                f"{missed} of {len(tr['switches'])} switches missed",
            )
    if off is not None:
        ot = off["time_fraction"]
        key.add_row(
            "offline",
            f"{len(off['switches'])} switches located; undecided {100 * ot['undecided']:.1f} %,"
            f" gaps {100 * ot['gaps']:.1f} %",
        )
        if off.get("accuracy") is not None:
            key.add_row(
                "offline accuracy",
                f"{100 * off['accuracy']:.2f} % of all samples outside gaps; switch location "
                f"error mean {_f(off['mean_abs_error'], '.3f')} s, max "
                f"{_f(off['max_abs_error'], '.3f')} s",
            )
    console.print(key)
    for w in s["warnings"]:
        console.print(f"[yellow]warning:[/yellow] {w}", highlight=False)
    for path in written:
        console.print(f"wrote {path}", highlight=False)


def print_gains(console: Console, doc: dict[str, Any], written: str) -> None:
    table = Table(title=f"Observer gains ({doc['design']} design, δA = {doc['delta_A']:g})")
    for col in ("mode", "L", "max Re eig(A_i − L C)", "ϖ / α", "worst LMI eig", "solver", "time"):
        table.add_column(col)
    for m in doc["modes"]:
        worst = m["margin"].get("lmi_max_eig", m["margin"].get("lyapunov_max_eig"))
        extra = m["varpi"] if m["design"] == "paper" else m.get("decay_rate")
        table.add_row(
            m["name"],
            "[" + ", ".join(f"{v:.5g}" for v in m["L"]) + "]",
            f"{m['closed_loop_max_real']:.4g}",
            _f(extra),
            _f(worst, ".3g"),
            m["solver"],
            f"{m['solve_time_s']:.2f} s",
        )
    console.print(table)
    console.print(f"normalization: {doc['modes'][0]['normalization']}", highlight=False)
    console.print(f"wrote {written}", highlight=False)


def print_index(console: Console, doc: dict[str, Any], written: list[str]) -> None:
    table = Table(title=f"{len(doc['logs'])} logs")
    for col in ("log", "format", "duration [s]", "switches", "undecided", "accuracy", "warnings"):
        table.add_column(col)
    for r in doc["logs"]:
        if not r["ok"]:
            table.add_row(escape(r["log"]), "[red]failed[/red]", escape(r["error"]), "", "", "", "")
            continue
        acc = "—" if r["accuracy"] is None else f"{100 * r['accuracy']:.1f} %"
        table.add_row(escape(r["log"]), r["format"], f"{r['duration']:.4g}",
                      str(r["switch_count"]), f"{100 * r['undecided']:.1f} %", acc,
                      str(len(r["warnings"])))  # fmt: skip
    console.print(table)
    for path in written:
        console.print(f"wrote {path}", highlight=False)


def _pct(x: float | None) -> str:
    """A fraction as a percentage; None (no sample to judge) as a dash."""
    return "—" if x is None else f"{100 * x:.2f} %"

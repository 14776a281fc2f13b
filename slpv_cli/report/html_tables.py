"""The report's tables and text sections (report.html): settings and the bound, mode boxes,
segments, accuracy against the truth, the observer, warnings and the summary cards; every
number comes from the summary dict that goes to summary.json."""

from __future__ import annotations

from typing import Any

from slpv_cli.report.html_format import (
    MAX_SEGMENT_ROWS,
    count,
    deriv_label,
    kv,
    num,
    pct,
    swatch,
    td,
    vec,
)
from slpv_cli.report.plots import esc

_BOUND_LABELS = {
    "T": "T, window [s]",
    "f_l1": "‖f‖1 (L1 norm of the filter's impulse response)",
    "psi_norm": "‖Ψ‖2 (max over the log)",
    "psi_norm_at": "… at t [s]",
    "eta1_min": "η1 min (valid windows)",
    "eta1_min_at": "… at t [s] (the window's end)",
    "eta2_max": "η2 max (valid windows)",
    "eta2_max_at": "… at t [s] (the window's end)",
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
    out = ["<h2 id='settings'>Settings of the run</h2>", kv(rows)]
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
        f"{kv(frac_rows)}</div></div>{spans}"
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
        f"between them; θ refitted on each segment (± standard error){_theta_note(off)}.</p>"
        "<table><tr><th class='n'>#</th><th>mode</th><th class='n'>start [s]</th>"
        f"<th class='n'>end [s]</th>{head}</tr>" + "".join(rows) + "</table>"
        "<h3>Located switches</h3><table><tr><th>switch</th><th class='n'>time [s]</th>"
        "<th class='n'>interval [s]</th><th>how</th></tr>" + "".join(sw_rows) + "</table>"
    )


def _theta_note(off: dict[str, Any]) -> str:
    """How the segments' θ was made, when it is the box's posterior."""
    if off.get("segment_theta", "least_squares") != "box":
        return ""
    return (
        ", within the mode's box: the posterior mean given the least-squares fit and θ uniform "
        "on the box (the least squares are in summary.json)"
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
    body = [f"<h2 id='truth'>Accuracy and detection delays</h2>{kv(rows)}"]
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
    out = ["<h3>Observer</h3>", kv(rows)]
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

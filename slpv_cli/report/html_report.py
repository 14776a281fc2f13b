"""`DIR/report.html`: one self-contained HTML page (inline CSS and SVG, no script, no network).

Every number in the tables comes from the summary dict that goes to summary.json; the plots draw
the Analysis arrays, decimated to the pixel (see `plots`), so a 1-hour log stays a light page.
"""

from __future__ import annotations

from typing import Any

from slpv_cli.analysis import Analysis
from slpv_cli.report.html_figures import (
    FigureContext,
    best_pair,
    fig_excitation,
    fig_modes,
    fig_observer,
    fig_plane,
    fig_signals,
    fig_theta,
)
from slpv_cli.report.html_format import (
    CSS,
    swatch,
)
from slpv_cli.report.html_tables import (
    boxes_section,
    cards,
    observer_section,
    segments_section,
    settings_section,
    truth_section,
    warnings_section,
)
from slpv_cli.report.plots import esc

__all__ = ["best_pair", "render_report"]


def _figure(ident: str, title: str, svg_cap: tuple[str, str]) -> str:
    svg, cap = svg_cap
    return f"<h2 id='{ident}'>{title}</h2><figure>{svg}<figcaption>{cap}</figcaption></figure>"


def render_report(a: Analysis, summary: dict[str, Any]) -> str:
    """The whole report as one self-contained HTML document."""
    s = summary
    c = FigureContext(a, s)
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

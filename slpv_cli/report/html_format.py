"""The report page's look (report.html): sizes, colours, the inline CSS, and how numbers, units
and small tables are written in it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from slpv_cli.report import plots
from slpv_cli.report.plots import esc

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


def kv(rows: Sequence[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return f'<table class="kv">{body}</table>'


def text_colour(hex_colour: str) -> str:
    r, g, b = (int(hex_colour[i : i + 2], 16) for i in (1, 3, 5))
    return "#000000" if 0.299 * r + 0.587 * g + 0.114 * b > 140 else "#FFFFFF"

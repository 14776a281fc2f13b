"""DIR/index.json and DIR/index.html: several analyzed logs compared (time in each mode, switch
count, warnings, accuracy), each linking to its own report."""

from __future__ import annotations

import html
from typing import Any

from slpv_cli import __version__


def index_document(entries: list[dict[str, Any]], config: str) -> dict[str, Any]:
    logs = []
    for e in entries:
        row: dict[str, Any] = {"log": e["log"], "folder": e["folder"], "ok": e["ok"]}
        if not e["ok"]:
            row["error"] = e["error"]
        else:
            s = e["summary"]
            row |= {
                "format": s["log"]["format"],
                "duration": s["log"]["duration"],
                "delta": s["delta"],
                "time_in_mode": s["time_fraction"]["modes"],
                "undecided": s["time_fraction"]["undecided"],
                "unfit": s["time_fraction"]["unfit"],
                "switch_count": s["switch_count"],
                "warnings": s["warnings"],
                "accuracy": s["truth"]["accuracy"] if "truth" in s else None,
                "report": f"{e['folder']}/report.html" if "report.html" in s["outputs"] else None,
            }
        logs.append(row)
    return {
        "slpv_version": __version__,
        "config": config,
        "logs": logs,
        "failed": sum(1 for r in logs if not r["ok"]),
    }


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def render_index(doc: dict[str, Any]) -> str:
    modes = sorted({m for r in doc["logs"] if r["ok"] for m in r["time_in_mode"]})
    head = "".join(f"<th>time in {html.escape(m)}</th>" for m in modes)
    rows = []
    for r in doc["logs"]:
        name = html.escape(r["log"])
        if not r["ok"]:
            rows.append(
                f'<tr class="bad"><td>{name}</td><td colspan="{len(modes) + 6}">'
                f"{html.escape(r['error'])}</td></tr>"
            )
            continue
        link = f'<a href="{html.escape(r["report"])}">{name}</a>' if r["report"] else name
        cells = "".join(f"<td>{_pct(r['time_in_mode'].get(m))}</td>" for m in modes)
        warn = "<br>".join(html.escape(w) for w in r["warnings"][:5])
        rows.append(
            f"<tr><td>{link}</td><td>{html.escape(r['format'])}</td>"
            f"<td>{r['duration']:.4g} s</td>{cells}<td>{_pct(r['undecided'])}</td>"
            f"<td>{r['switch_count']}</td><td>{_pct(r['accuracy'])}</td>"
            f"<td>{len(r['warnings'])}<div class=w>{warn}</div></td></tr>"
        )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>slpv — {len(doc["logs"])} logs</title>
<style>
body {{ font: 14px system-ui, sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; }} td, th {{ border: 1px solid #ccc; padding: 4px 8px; }}
th {{ background: #f3f3f3; }} tr.bad td {{ background: #fde8e8; }}
.w {{ font-size: 11px; color: #8a5a00; max-width: 40em; }}
</style></head><body>
<h1>slpv analyze — {len(doc["logs"])} logs</h1>
<p>config {html.escape(doc["config"])}; {doc["failed"]} failed; slpv {__version__}</p>
<table><tr><th>log</th><th>format</th><th>duration</th>{head}<th>undecided</th>
<th>switches</th><th>accuracy</th><th>warnings</th></tr>
{"".join(rows)}
</table></body></html>
"""

"""`slpv inspect`: one dict for --json and the rich table, from a LogInfo."""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections import Counter
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from slpv_cli.io.messages import LogInfo
from slpv_cli.report.jsonsafe import json_safe as _clean

MAX_FIELDS = 12
MAX_ROWS = 200  # a wider log's table shows the first 200 columns or topics (rich is slow)


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    return dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC).isoformat()


def info_dict(info: LogInfo) -> dict[str, Any]:
    """LogInfo as JSON: times in ns and ISO-8601 UTC, duration in s."""
    topics = []
    for t in info.topics:
        d = {f.name: getattr(t, f.name) for f in dataclasses.fields(t)}  # flat: asdict is slow
        d["start"] = _iso(t.start_ns)
        d["end"] = _iso(t.end_ns)
        topics.append(d)
    out: dict[str, Any] = {
        "path": info.path,
        "format": info.format,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "start": _iso(info.start_ns),
        "end": _iso(info.end_ns),
        "duration_s": info.duration_s,
        "details": info.details,
        "topics": topics,
        "notes": info.notes,
    }
    cleaned: dict[str, Any] = _clean(out)
    return cleaned


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def print_info(console: Console, d: dict[str, Any]) -> None:
    head = Table(show_header=False, title=escape(str(d["path"])))
    head.add_column("what")
    head.add_column("value")
    head.add_row("format", d["format"])
    head.add_row("duration", _fmt(d["duration_s"], ".6g") + " s")
    head.add_row("start / end", f"{d['start'] or '—'} / {d['end'] or '—'}")
    for k, v in d["details"].items():
        head.add_row(escape(str(k)), escape(str(v)))
    console.print(head)
    kind = "column" if d["format"] == "csv" else "topic"
    table = Table(title=f"{len(d['topics'])} {kind}s")
    for col in (kind, "type", "count", "rate [Hz]", "jitter", "numeric field paths"):
        table.add_column(
            col, justify="right" if col in ("count", "rate [Hz]", "jitter") else "left"
        )
    topics = d["topics"]
    shown_topics = topics if len(topics) <= MAX_ROWS else topics[:MAX_ROWS]
    for t in shown_topics:
        fields = t["numeric_fields"]
        shown = escape(", ".join(fields[:MAX_FIELDS]))
        if len(fields) > MAX_FIELDS:
            shown += f", … ({len(fields)} in all; --json lists them)"
        if t.get("note"):
            shown = (shown + " " if shown else "") + f"[dim]({escape(str(t['note']))})[/dim]"
        jitter = t["jitter"]
        table.add_row(
            escape(str(t["name"])),
            escape(str(t["type"])),
            str(t["count"]),
            _fmt(t["rate_hz"], ".4g"),
            "—" if jitter is None else f"{100 * jitter:.1f} %",
            shown,
        )
    if len(shown_topics) < len(topics):
        rest = topics[len(shown_topics) :]
        kinds = Counter(str(t["type"]) for t in rest)
        summary = ", ".join(f"{n} {escape(k)}" for k, n in kinds.most_common(4))
        table.add_row(
            f"… {len(rest)} more", "", "", "", "", f"[dim]({summary}; --json lists them)[/dim]"
        )
    console.print(table)
    for note in d["notes"]:
        console.print(f"[yellow]note:[/yellow] {escape(str(note))}", highlight=False)

"""`slpv inspect`: one dict for --json, a block per topic for people, and --paths for grep.

Nothing is ever truncated: a field path is printed whole (relative to its topic when that is
shorter, e.g. ``.orientation.x`` under ``/imu``), several to a line only when they fit.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from typing import Any

from rich.console import Console
from rich.markup import escape

from slpv_cli.io.messages import LogInfo
from slpv_cli.report.jsonsafe import json_safe as _clean

INDENT = "    "
SEP = "  "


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


def relative_path(topic: str, path: str) -> str:
    """`path` without its topic (``.orientation.x``) when it starts with it, else whole."""
    if path.startswith(topic) and path[len(topic) : len(topic) + 1] in (".", "["):
        return path[len(topic) :]
    return path


def pack(items: list[str], width: int, indent: str = INDENT) -> list[str]:
    """`items` in aligned columns (row by row, as many as fit in `width`); an item is never
    split or cut: one longer than the line gets a line of its own."""
    if not items:
        return []
    cell = max(len(it) for it in items) + len(SEP)
    per_line = max(1, (width - len(indent) + len(SEP)) // cell)
    lines = []
    for k in range(0, len(items), per_line):
        row = items[k : k + per_line]
        lines.append(indent + "".join(it.ljust(cell) for it in row[:-1]) + row[-1])
    return lines


def topic_lines(t: dict[str, Any], kind: str, width: int) -> list[str]:
    """One topic's block as plain text lines: name and type, then counts, then its paths."""
    jitter = t["jitter"]
    unit = "rows" if kind == "column" else "messages"
    stats = (
        f"{t['count']} {unit} · {_fmt(t['rate_hz'], '.4g')} Hz · jitter "
        f"{'—' if jitter is None else f'{100 * jitter:.1f} %'}"
    )
    lines = [f"{t['name']}  [{t['type']}]", INDENT + stats]
    if t.get("note"):
        lines.append(INDENT + f"({t['note']})")
    fields = [str(f) for f in t["numeric_fields"]]
    if fields == [t["name"]]:
        return lines  # a CSV column: its name is the path
    rel = [relative_path(str(t["name"]), f) for f in fields]
    lines += pack(rel, width)
    return lines


def print_info(console: Console, d: dict[str, Any]) -> None:
    """The readable listing: the log's head, then one block per topic (or CSV column)."""

    buf: list[str] = []  # printed at once: one print per line takes ~1 ms (20,000 columns)

    def out(text: str, style: str = "") -> None:
        body = escape(text)
        buf.append(f"[{style}]{body}[/{style}]" if style else body)

    width = max(40, console.width)
    out(str(d["path"]), "bold")
    out(f"{INDENT}format    {d['format']}")
    out(f"{INDENT}duration  {_fmt(d['duration_s'], '.6g')} s")
    if d["start"] or d["end"]:
        out(f"{INDENT}start     {d['start'] or '—'}")
        out(f"{INDENT}end       {d['end'] or '—'}")
    for k, v in d["details"].items():
        out(f"{INDENT}{k}: {v}")
    kind = "column" if d["format"] == "csv" else "topic"
    n = len(d["topics"])
    tail = "" if kind == "column" else "; a path is the topic followed by the field shown"
    out("")
    out(f"{n} {kind}{'' if n == 1 else 's'}{tail} (`slpv inspect --paths` lists them whole)")
    for t in d["topics"]:
        lines = topic_lines(t, kind, width)
        out("")
        out(lines[0], "bold")
        for line in lines[1:]:
            out(line)
    console.print("\n".join(buf), highlight=False, soft_wrap=True)
    for note in d["notes"]:
        console.print(
            f"[yellow]note:[/yellow] {escape(str(note))}", highlight=False, soft_wrap=True
        )


def signal_paths(d: dict[str, Any]) -> list[str]:
    """Every numeric signal path of the log, whole, in listing order."""
    return [str(f) for t in d["topics"] for f in t["numeric_fields"]]

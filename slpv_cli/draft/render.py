"""The drafted config as commented TOML text (pure: a Draft in, text out)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Line:
    key: str
    value: object
    comment: str = ""


@dataclass
class Draft:
    """What `slpv init` decided, with the reason for each choice."""

    log: str
    fmt: str
    model: list[Line]
    signals: list[Line]
    signal_notes: list[str]
    filter: list[Line]
    identification: list[Line]
    ident_notes: list[str]
    boxes: list[dict[str, list[float]]]
    warnings: list[str] = field(default_factory=list)


def toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _comment(text: str, prefix: str = "# ") -> list[str]:
    """`text` as comment lines of at most ~96 characters (never cutting a word)."""
    out: list[str] = []
    line = ""
    for word in text.split():
        if line and len(prefix) + len(line) + 1 + len(word) > 96:
            out.append(prefix + line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    if line:
        out.append(prefix + line)
    return out


def _table(name: str, lines: list[Line]) -> list[str]:
    out = [f"[{name}]"]
    for ln in lines:
        if ln.comment:
            out += _comment(ln.comment)
        out.append(f"{ln.key} = {toml_value(ln.value)}")
    return out


def render(d: Draft) -> str:
    """The config file's text."""
    out = [
        f"# Drafted by `slpv init` from {d.log} ({d.fmt}).",
        "# Every choice below says why; check them, then REPLACE THE PLACEHOLDER [[modes]] BOXES",
        "# at the end with your modes' parameter intervals (plus-sign convention:",
        "# y^(n) = a0 y + ... + a_{n-1} y^(n-1) + b0 u + ...).",
        f"# Then: slpv analyze {d.log} --config <this file> --out <folder>",
        "",
    ]
    for w in d.warnings:
        out += _comment(w, "# WARNING: ")
    if d.warnings:
        out.append("")
    out += [*_table("model", d.model), ""]
    out += _table("signals", d.signals)
    for note in d.signal_notes:
        out += _comment(note)
    out += ["", *_table("filter", d.filter), ""]
    out += _table("identification", d.identification)
    for note in d.ident_notes:
        out += _comment(note)
    out += [
        "",
        "[bound]",
        "# delta = fraction (0.5) x the largest delta that keeps every pair of inflated boxes",
        "# disjoint: needs no noise figures (see the README for 'theorem' and 'fixed')",
        'method = "separable"',
        "",
        "# " + "=" * 92,
        "# PLACEHOLDER MODES - REPLACE THESE BOXES. They only split the range of the trial run's",
        "# theta-hat so that a first `slpv analyze` runs; they say nothing about your machine's",
        "# modes. Give each mode a name and one [lo, hi] interval per parameter.",
        "# " + "=" * 92,
    ]
    for k, box in enumerate(d.boxes):
        out += ["", "[[modes]]", f'name = "placeholder_{k + 1}"  # REPLACE']
        out += [f"{nm} = {toml_value(iv)}" for nm, iv in box.items()]
    return "\n".join(out) + "\n"

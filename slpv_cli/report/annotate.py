"""`DIR/annotated.mcap`: the log's u and y with the estimates, for Foxglove or PlotJuggler.

JSON messages with a JSON Schema on every channel (MCAP's standard "json" message encoding: the
mcap library and the viewers decode them with their stock decoders), stamped with the log's own
time (message logs: their epoch stamps; CSV: its time column, as ns):

- /slpv/u, /slpv/y — {"value"} (and "y_hat" = x̂₀ on /slpv/y when the observer ran)
- /slpv/mode — {"mode", "segment", "status"}: σ̂ (null when undecided), the index of its segment
  in summary.json, and what θ̂ did: assigned (its only box is σ̂'s), held (one other box, not
  yet confirmed), ambiguous, unfit, untrusted, no_window
- /slpv/theta — {"a0", …, "b{m}", "eta1"} (null without a valid window)
- /slpv/x_hat — {"x0", …} (only when the observer ran)

Samples are written at most at `max_rate` Hz (every sample of a slower log); /slpv/mode is also
written at every change of σ̂, so switches are exact.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

from slpv_cli.analysis import Analysis
from slpv_cli.io.mcap_writer import BatchWriter
from slpv_cli.spill import TRIM_EVERY_S, release_all
from slpv_cli.types import Candidate

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]
Packed = tuple[U8, I64]

STATUS = {
    Candidate.NO_BOX: "unfit",
    Candidate.AMBIGUOUS: "ambiguous",
    Candidate.INVALID: "untrusted",
}
STATUS_LABELS = ("assigned", "held", "no_window", "unfit", "ambiguous", "untrusted")


def _schema(title: str, props: dict[str, Any]) -> bytes:
    doc = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
           "type": "object", "properties": props}  # fmt: skip
    return json.dumps(doc).encode()


# The payloads are built in bulk: each message's JSON text is one row of a polars string column
# (numbers formatted by polars, which round-trips every float64 exactly), then packed into one
# byte buffer for the writer. One Python encode per message took 8.9 s for the 1.8 M messages
# of a one-hour 1 kHz log; this way 1.6–1.7 s, compression included (in-process, warm).


def _objects(fields: dict[str, pl.Expr]) -> pl.Expr:
    """One JSON object text per row, ``{"key":value,…}``; the values are JSON texts already."""
    parts: list[pl.Expr] = []
    for i, (key, value) in enumerate(fields.items()):  # a few fields
        parts += [pl.lit(("{" if i == 0 else ",") + json.dumps(key) + ":"), value]
    return pl.concat_str([*parts, pl.lit("}")])


def _number(col: str) -> pl.Expr:
    """A float column as JSON numbers, null where not finite."""
    c = pl.col(col)
    return pl.when(c.is_finite()).then(c.cast(pl.String)).otherwise(pl.lit("null"))


def _integer(col: str, valid: str) -> pl.Expr:
    """An integer column as JSON, null where `valid` is false."""
    return pl.when(pl.col(valid)).then(pl.col(col).cast(pl.String)).otherwise(pl.lit("null"))


def _choice(texts: list[str], index: npt.NDArray[np.int64]) -> pl.Series:
    """`texts` (JSON texts) picked by `index`, one per row."""
    return pl.Series(texts, dtype=pl.String).gather(index)


def _names(labels: list[str] | tuple[str, ...]) -> list[str]:
    """Labels as JSON strings, and null last (the index len(labels))."""
    return [json.dumps(x) for x in labels] + ["null"]


def _packed(df: pl.DataFrame, fields: dict[str, pl.Expr]) -> Packed:
    """The rows of `df` as JSON objects: one byte buffer and each message's length."""
    rows = df.select(_objects(fields)).to_series()
    lengths = rows.str.len_bytes().to_numpy().astype(np.int64)
    flat = np.frombuffer(rows.str.join("").item().encode("ascii"), dtype=np.uint8)
    return flat, lengths


def _numbers(names: list[str], cols: list[F64]) -> Packed:
    df = pl.DataFrame({f"c{i}": np.asarray(c, np.float64) for i, c in enumerate(cols)})
    return _packed(df, {name: _number(f"c{i}") for i, name in enumerate(names)})


def sample_indices(n: int, h: float, max_rate: float) -> npt.NDArray[np.intp]:
    stride = max(1, round(1.0 / (max_rate * h)))
    return np.arange(0, n, stride)


def _mode_payloads(a: Analysis, midx: npt.NDArray[np.intp], modes: list[str]) -> Packed:
    """/slpv/mode at the rows `midx`: σ̂, its segment in summary.json and θ̂'s status."""
    sig = a.signals
    s = a.sigma.astype(np.int64)[midx]
    c = a.candidate.astype(np.int64)[midx]
    complete = np.asarray(a.ls.complete, dtype=bool)[midx]
    seg_start = np.array([sg.start for sg in a.segments], dtype=np.float64)
    seg = np.searchsorted(seg_start, sig.t[midx] + 1e-9 * sig.h, side="right") - 1
    status = np.full(midx.size, -1, dtype=np.int64)  # an index into STATUS_LABELS
    status[(c >= 0) & (s == c)] = 0
    status[(c >= 0) & (s != c)] = 1
    invalid = c == Candidate.INVALID
    status[invalid & ~complete] = 2  # warm-up, or a window touching a gap
    for code, label in STATUS.items():  # three codes
        status[(c == code) & ~(invalid & ~complete)] = STATUS_LABELS.index(label)
    if np.any(status < 0):
        raise ValueError(f"unknown candidate codes {sorted(set(c[status < 0].tolist()))}")
    df = pl.DataFrame(
        {
            "mode": _choice(_names(modes), np.where(s >= 0, s, len(modes))),
            "seg": seg,
            "ok": s >= 0,
            "status": _choice(_names(STATUS_LABELS), status),
        }
    )
    fields = {"mode": pl.col("mode"), "segment": _integer("seg", "ok"), "status": pl.col("status")}
    return _packed(df, fields)


def _offline_payloads(
    a: Analysis, rows: npt.NDArray[np.intp], modes: list[str], near: npt.NDArray[np.bool_]
) -> Packed:
    """/slpv/mode_offline at `rows`: σ_offline, its offline segment index (summary.json
    offline.segments) and whether the sample lies inside a located switch's uncertainty
    interval (`near`)."""
    off = a.offline
    assert off is not None
    starts = np.array([s.start for s in off.segments], dtype=np.int64)
    seg = np.searchsorted(starts, rows, side="right") - 1
    m = off.sigma.astype(np.int64)[rows]
    df = pl.DataFrame(
        {
            "mode": _choice(_names(modes), np.where(m >= 0, m, len(modes))),
            "seg": seg,
            "ok": (m >= 0) & (seg >= 0),
            "near": _choice(["false", "true"], near[rows].astype(np.int64)),
        }
    )
    fields = {
        "mode": pl.col("mode"),
        "segment": _integer("seg", "ok"),
        "in_switch_interval": pl.col("near"),
    }
    return _packed(df, fields)


def _with_changes(idx: npt.NDArray[np.intp], sigma: npt.NDArray[Any]) -> npt.NDArray[np.intp]:
    """The sampled rows and every row where σ changes, in order (a mask: no sort)."""
    rows = np.zeros(sigma.size, dtype=bool)
    rows[idx] = True
    rows[1:] |= sigma[1:] != sigma[:-1]
    return np.flatnonzero(rows)


@dataclass(frozen=True)
class _Channel:
    topic: str
    title: str  # the JSON Schema's title
    props: dict[str, Any]  # its properties
    rows: npt.NDArray[np.intp]  # the grid rows it is written at
    payloads: Callable[[npt.NDArray[np.intp]], Packed]  # its messages at some of them


BLOCK = 1 << 18  # grid samples per block written (≈ 4.4 min at 1 kHz; ≈ 2.6 k rows per topic)


def write_annotated(path: Path, a: Analysis, max_rate: float = 100.0, block: int = BLOCK) -> int:
    """Write the annotated MCAP block by block (`block` grid samples at a time, so its memory
    is set by the block, not by the log); returns the number of messages."""
    sig = a.signals
    idx = sample_indices(sig.t.size, sig.h, max_rate)
    origin = sig.epoch_start_ns if sig.epoch_start_ns is not None else 0
    modes = [b.name for b in a.config.modes]
    names = a.config.names
    num = {"type": ["number", "null"]}
    label = {"mode": {"type": ["string", "null"]}, "segment": {"type": ["integer", "null"]}}
    y_names, y_cols = ["value"], [sig.y]
    if a.x_hat is not None:
        y_names.append("y_hat")
        y_cols.append(a.x_hat[:, 0])
    theta_cols = [a.ls.theta[:, i] for i in range(len(names))] + [a.ls.eta1]

    def numbers(keys: list[str], cols: list[F64]) -> Callable[[npt.NDArray[np.intp]], Packed]:
        return lambda rows: _numbers(keys, [c[rows] for c in cols])

    topics = [
        _Channel("/slpv/u", "slpv.Input", {"value": num}, idx, numbers(["value"], [sig.u])),
        _Channel("/slpv/y", "slpv.Output", dict.fromkeys(y_names, num), idx,
                 numbers(y_names, y_cols)),
        _Channel("/slpv/theta", "slpv.Theta", dict.fromkeys([*names, "eta1"], num), idx,
                 numbers([*names, "eta1"], theta_cols)),
    ]  # fmt: skip
    if a.x_hat is not None:
        xh = a.x_hat
        xn = [f"x{i}" for i in range(xh.shape[1])]
        cols = [xh[:, i] for i in range(len(xn))]
        topics.append(
            _Channel("/slpv/x_hat", "slpv.State", dict.fromkeys(xn, num), idx, numbers(xn, cols))
        )
    # σ̂ at the sampled rows and at every change, with its segment index in summary.json
    topics.append(
        _Channel(
            "/slpv/mode",
            "slpv.Mode",
            label | {"status": {"type": "string"}},
            _with_changes(idx, a.sigma),
            lambda rows: _mode_payloads(a, rows, modes),
        )
    )
    if a.offline is not None:
        near = np.zeros(sig.t.size, dtype=bool)
        for sw in a.offline.switches:  # loop over switches, not samples
            near[sw.lo : sw.hi + 1] = True
        topics.append(
            _Channel(
                "/slpv/mode_offline",
                "slpv.ModeOffline",
                label | {"in_switch_interval": {"type": "boolean"}},
                _with_changes(idx, a.offline.sigma),
                lambda rows: _offline_payloads(a, rows, modes, near),
            )
        )
    w = BatchWriter(profile="")
    cids = [
        w.add_channel(
            c.topic, "json", w.add_schema(c.title, "jsonschema", _schema(c.title, c.props))
        )
        for c in topics
    ]
    total = 0
    with w.streaming(path, level=1) as out:
        for k0 in range(0, sig.t.size, block):  # blocks of the log, not samples
            for cid, c in zip(cids, topics, strict=True):  # a few topics
                rows = c.rows[np.searchsorted(c.rows, k0) : np.searchsorted(c.rows, k0 + block)]
                if rows.size:
                    stamps = origin + np.round(sig.t[rows] * 1e9).astype(np.int64)
                    out.add_packed(cid, stamps, *c.payloads(rows))
                    total += int(rows.size)
            out.flush()
            release_all(TRIM_EVERY_S)  # a spilled log's pages read for this block (spill.py)
    return total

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
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.analysis import Analysis
from slpv_cli.io.mcap_writer import BatchWriter
from slpv_cli.types import Candidate

STATUS = {
    Candidate.NO_BOX: "unfit",
    Candidate.AMBIGUOUS: "ambiguous",
    Candidate.INVALID: "untrusted",
}


def _num(v: float) -> str:
    return "null" if not math.isfinite(v) else repr(float(v))


def _schema(title: str, props: dict[str, Any]) -> bytes:
    doc = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
           "type": "object", "properties": props}  # fmt: skip
    return json.dumps(doc).encode()


def _payloads(names: list[str], cols: list[npt.NDArray[np.float64]]) -> list[bytes]:
    keys = [json.dumps(n) for n in names]
    rows = zip(*(c.tolist() for c in cols), strict=True)
    return [
        ("{" + ",".join(f"{k}:{_num(v)}" for k, v in zip(keys, row, strict=True)) + "}").encode()
        for row in rows
    ]


def sample_indices(n: int, h: float, max_rate: float) -> npt.NDArray[np.intp]:
    stride = max(1, round(1.0 / (max_rate * h)))
    return np.arange(0, n, stride)


def _add_offline(
    add: Any, a: Analysis, idx: npt.NDArray[np.intp], stamps_all: Any, modes: list[str]
) -> None:
    """/slpv/mode_offline: σ_offline at the sampled rows and at every change, with its offline
    segment index (summary.json offline.segments) and whether the sample lies inside a located
    switch's uncertainty interval."""
    off = a.offline
    assert off is not None
    sigma = off.sigma.astype(np.int64)
    change = np.flatnonzero(np.diff(sigma)) + 1
    midx = np.union1d(idx, change)
    starts = np.array([s.start for s in off.segments], dtype=np.int64)
    seg = np.searchsorted(starts, midx, side="right") - 1
    near = np.zeros(sigma.size, dtype=bool)
    for sw in off.switches:  # loop over switches, not samples
        near[sw.lo : sw.hi + 1] = True
    pays = []
    for k, sg in zip(midx.tolist(), seg.tolist(), strict=True):  # messages, ≤ 100 Hz
        m = int(sigma[k])
        body = {
            "mode": modes[m] if m >= 0 else None,
            "segment": int(sg) if m >= 0 and sg >= 0 else None,
            "in_switch_interval": bool(near[k]),
        }
        pays.append(json.dumps(body).encode())
    props = {"mode": {"type": ["string", "null"]}, "segment": {"type": ["integer", "null"]},
             "in_switch_interval": {"type": "boolean"}}  # fmt: skip
    add("/slpv/mode_offline", "slpv.ModeOffline", props, stamps_all[midx], pays)


def write_annotated(path: Path, a: Analysis, max_rate: float = 100.0) -> int:
    """Write the annotated MCAP; returns the number of messages."""
    sig = a.signals
    n = sig.t.size
    idx = sample_indices(n, sig.h, max_rate)
    origin = sig.epoch_start_ns if sig.epoch_start_ns is not None else 0
    stamps_all = origin + np.round(sig.t * 1e9).astype(np.int64)
    stamps = stamps_all[idx]
    w = BatchWriter(profile="")
    num = {"type": ["number", "null"]}
    total = 0

    def add(topic: str, title: str, props: dict[str, Any], times: Any, pays: list[bytes]) -> None:
        nonlocal total
        cid = w.add_channel(topic, "json", w.add_schema(title, "jsonschema", _schema(title, props)))
        w.add_messages(cid, times, pays)
        total += len(pays)

    add("/slpv/u", "slpv.Input", {"value": num}, stamps, _payloads(["value"], [sig.u[idx]]))
    y_names, y_cols = ["value"], [sig.y[idx]]
    if a.x_hat is not None:
        y_names.append("y_hat")
        y_cols.append(a.x_hat[idx, 0])
    add("/slpv/y", "slpv.Output", dict.fromkeys(y_names, num), stamps, _payloads(y_names, y_cols))

    names = a.config.names
    cols = [a.ls.theta[idx, i] for i in range(len(names))] + [a.ls.eta1[idx]]
    add("/slpv/theta", "slpv.Theta", dict.fromkeys([*names, "eta1"], num), stamps,
        _payloads([*names, "eta1"], cols))  # fmt: skip
    if a.x_hat is not None:
        xn = [f"x{i}" for i in range(a.x_hat.shape[1])]
        add("/slpv/x_hat", "slpv.State", dict.fromkeys(xn, num), stamps,
            _payloads(xn, [a.x_hat[idx, i] for i in range(len(xn))]))  # fmt: skip

    # σ̂ at the sampled rows and at every change, with its segment index in summary.json
    change = np.flatnonzero(np.diff(a.sigma.astype(np.int64))) + 1
    midx = np.union1d(idx, change)
    seg_start = np.array([s.start for s in a.segments])
    modes = [b.name for b in a.config.modes]
    pays = []
    for k in midx.tolist():
        s = int(a.sigma[k])
        c = int(a.candidate[k])
        if s >= 0:
            seg = int(np.searchsorted(seg_start, sig.t[k] + 1e-9 * sig.h, side="right") - 1)
            body = {"mode": modes[s], "segment": seg}
        else:
            body = {"mode": None, "segment": None}
        if c >= 0:
            body["status"] = "assigned" if s == c else "held"
        elif c == Candidate.INVALID and not a.ls.complete[k]:
            body["status"] = "no_window"  # warm-up, or a window touching a gap
        else:
            body["status"] = STATUS[Candidate(c)]
        pays.append(json.dumps(body).encode())
    props = {"mode": {"type": ["string", "null"]}, "segment": {"type": ["integer", "null"]},
             "status": {"type": "string"}}  # fmt: skip
    add("/slpv/mode", "slpv.Mode", props, stamps_all[midx], pays)
    if a.offline is not None:
        _add_offline(add, a, idx, stamps_all, modes)
    w.write(path)
    return total

"""Any supported log → RawLog: format detection and the message-log signal extraction.

The formats and, for message logs, the config's signal paths (`signals.u`, `y`, `truth`,
`truth_states`) and time sources (`signals.time`): the README's "Logs" section.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from slpv_cli.errors import LogError
from slpv_cli.io.messages import (
    BAG_MAGIC,
    MCAP_MAGIC,
    SQLITE_MAGIC,
    LogInfo,
    Series,
    SignalRequest,
    parse_signal_path,
    read_head,
)
from slpv_cli.spill import Spill
from slpv_cli.types import RawLog

if TYPE_CHECKING:  # `slpv inspect` must start fast: no config (scipy, numba) or polars import
    from slpv_cli.config import SignalsConfig

MESSAGE_FORMATS = ("mcap", "ros1bag", "ros2bag")


def detect_format(path: Path) -> str:
    """'csv', 'mcap', 'ros1bag' or 'ros2bag' from the path and the file's first bytes."""
    if not path.exists():
        raise LogError(f"{path}: no such file or folder")
    # a folder is a ROS 2 bag, or `ros2_bag` says why not; metadata.yaml: the bag is its folder
    if path.is_dir() or path.name == "metadata.yaml":
        return "ros2bag"
    suffix = path.suffix.lower()
    if suffix == ".mcap":  # the MCAP container says best what is wrong with it
        return "mcap"
    head = read_head(path)
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(BAG_MAGIC):
        return "ros1bag"
    if head.startswith(SQLITE_MAGIC) or suffix in {".db3", ".zstd"}:
        return "ros2bag"
    if suffix == ".bag":
        raise LogError(f"{path}: not a ROS 1 bag (bad magic bytes {head[:9]!r})")
    return "csv"


def inspect_log(path: Path) -> LogInfo:
    if detect_format(path) in MESSAGE_FORMATS:
        from slpv_cli.io.message_log import inspect_messages

        return inspect_messages(path)
    from slpv_cli.io.csv_reader import inspect_csv

    return inspect_csv(path)


def _requests(signals: SignalsConfig, with_states: bool) -> list[SignalRequest]:
    named = [("u", signals.u, "signals.u"), ("y", signals.y, "signals.y")]
    if signals.truth:
        named.append(("truth", signals.truth, "signals.truth"))
    states = signals.truth_states if with_states else ()
    named += [(f"x{i}", p, f"signals.truth_states[{i}]") for i, p in enumerate(states)]
    time = signals.time or "log"
    return [
        SignalRequest(k, parse_signal_path(p, where), time, "label" if k == "truth" else "numeric")
        for k, p, where in named
    ]


def messages_to_raw(path: Path, fmt: str, series: dict[str, Series]) -> RawLog:
    """Series (ns stamps) → RawLog in seconds from the earliest u / y stamp."""
    import polars as pl

    u, y = series["u"], series["y"]
    for s in (u, y):
        if s.stamps_ns.size < 2:
            raise LogError(f"{path}: {s.path} has {s.stamps_ns.size} message(s); need at least 2")
    t0 = int(min(u.stamps_ns[0], y.stamps_ns[0]))

    truth = truth_t = None
    if "truth" in series:
        tr = series["truth"]
        assert tr.labels is not None
        truth = pl.Series("truth", tr.labels.astype(str), dtype=pl.Utf8)
        truth_t = _seconds(tr.stamps_ns, t0)
    states = states_t = None
    keys = sorted(
        (k for k in series if k.startswith("x") and k[1:].isdigit()), key=lambda k: int(k[1:])
    )
    if keys:
        ref = series[keys[0]]
        states_t = _seconds(ref.stamps_ns, t0)
        cols = []
        for k in keys:
            s = series[k]
            same = np.array_equal(s.stamps_ns, ref.stamps_ns)  # (False for another size)
            if same:
                cols.append(s.values)
            else:
                cols.append(np.interp(states_t, _seconds(s.stamps_ns, t0), s.values))
        states = Spill().stack(cols)  # a long log's states in the spill file
    notes = tuple(n for s in series.values() for n in s.notes)
    # u's and y's stamps are read last and turned into seconds in their own buffers (one
    # array of N less at the read's peak, ≈ 29 MB an hour at 1 kHz; the series are the
    # reader's own and go with this call)
    if u.stamps_ns is y.stamps_ns:  # one topic's stamps
        y_t = u_t = _seconds_in_place(y.stamps_ns, t0)
    elif np.shares_memory(u.stamps_ns, y.stamps_ns):  # (not made by the readers) a copy each
        y_t, u_t = _seconds(y.stamps_ns, t0), _seconds(u.stamps_ns, t0)
    else:
        y_t, u_t = _seconds_in_place(y.stamps_ns, t0), _seconds_in_place(u.stamps_ns, t0)
    return RawLog(
        source=str(path),
        fmt=fmt,
        t=y_t,
        y=y.values,
        u=u.values,
        u_t=u_t,
        truth=truth,
        truth_t=truth_t,
        truth_states=states,
        states_t=states_t,
        epoch_start_ns=t0,
        notes=notes,
    )


SECONDS_BLOCK = 1 << 16  # stamps converted per step (the cast's temporary: 0.5 MB)


def _seconds(stamps: np.ndarray, t0: int) -> np.ndarray:
    """(stamps − t0) · 1e-9 as a fresh float64 array."""
    out: np.ndarray = (stamps - t0).astype(np.float64)
    out *= 1e-9  # in place: no third array of N
    return out


def _seconds_in_place(stamps: np.ndarray, t0: int) -> np.ndarray:
    """(stamps − t0) · 1e-9 as float64 in the int64 array's own buffer, returned as a float
    view of it (the int array holds float bits afterwards: no caller may use it again); a
    fresh array where the buffer is not a writable contiguous int64 one of its own."""
    if stamps.dtype != np.int64 or not stamps.flags.writeable or not stamps.flags.c_contiguous:
        return _seconds(stamps, t0)
    np.subtract(stamps, t0, out=stamps)
    f = stamps.view(np.float64)
    for k in range(0, stamps.size, SECONDS_BLOCK):  # blocks of the log, not samples
        blk = slice(k, k + SECONDS_BLOCK)
        f[blk] = stamps[blk]  # the same bytes: numpy casts via a block-sized temporary
    f *= 1e-9
    return f


def read_log(path: Path, signals: SignalsConfig, with_states: bool = False) -> RawLog:
    """Read the configured signals of any supported log."""
    fmt = detect_format(path)
    if fmt == "csv":
        from slpv_cli.io.csv_reader import read_csv

        return read_csv(path, signals, with_states=with_states)
    from slpv_cli.io.message_log import read_messages

    return messages_to_raw(path, fmt, read_messages(path, _requests(signals, with_states)))

"""The paper example (or any simulated run) as a ROS bag, for `slpv simulate` and the tests.

Topics (ROS 2 type names; ROS 1 bags get the same types as ``std_msgs/Float64`` …):

- ``/u``, ``/y``: std_msgs/msg/Float64 (``data``)
- ``/truth/mode``: std_msgs/msg/String (``data`` = the mode name)
- ``/truth/state``: std_msgs/msg/Float64MultiArray (``data`` = [x0 … x{n-1}], empty layout)

Each sample k is stamped ``round(t[k] * 1e9) + t0_ns`` (log time; Float64 has no header). The
bags are written with rosbags' writers (ROS 2: metadata.yaml version 8, sqlite3 or mcap storage;
ROS 1: bag v2.0, uncompressed or bz2/lz4 chunks). The payloads are serialized with numpy (the
layouts are checked against rosbags' serializers in the tests), and written into a temporary
sibling of `path` that is renamed over `path` at the end: a failed write leaves nothing behind,
and an existing `path` is replaced (callers decide about --force).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from slpv_cli.errors import OutputError
from slpv_cli.io import mcap_writer as mw
from slpv_cli.io.atomic import atomic_path
from slpv_cli.io.mcap_writer import DEFAULT_T0_NS
from slpv_cli.io.messages import F64, I64, U8

TOPIC_U = "/u"
TOPIC_Y = "/y"
TOPIC_MODE = "/truth/mode"
TOPIC_STATE = "/truth/state"

FLOAT64 = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
MULTI = "std_msgs/msg/Float64MultiArray"
MESSAGE_TYPES = (FLOAT64, STRING, MULTI)
Prepared = tuple[I64, F64, F64, list[str] | None, F64 | None]  # stamps, u, y, labels, states
Payloads = U8 | list[bytes]  # an (N, L) array or N bytes objects
Stream = tuple[str, str, Payloads]  # (topic, message type, payloads)


def _split(payloads: Payloads) -> list[bytes]:
    """The rows of an (N, L) payload array as N bytes objects (rosbags' writers want bytes)."""
    if isinstance(payloads, list):
        return payloads
    raw, size = payloads.tobytes(), payloads.shape[1]
    return [raw[i * size : (i + 1) * size] for i in range(payloads.shape[0])]


def prepare(t: Any, u: Any, y: Any, sigma: Any, states: Any, t0_ns: int) -> Prepared:
    tt, uu, yy = (np.asarray(v, dtype=np.float64).ravel() for v in (t, u, y))
    n = tt.size
    if uu.size != n or yy.size != n:
        raise ValueError(f"t, u, y must have the same length (got {n}, {uu.size}, {yy.size})")
    if n and not np.all(np.isfinite(tt)):
        raise ValueError("t holds non-finite times")
    stamps = np.rint(tt * 1e9).astype(np.int64) + np.int64(t0_ns)
    if n and (stamps.min() < 0 or np.any(np.diff(stamps) < 0)):
        raise ValueError("time stamps must be non-negative and non-decreasing")
    labels: list[str] | None = None
    if sigma is not None:
        labels = [str(s) for s in np.asarray(sigma).ravel()]
        if len(labels) != n:
            raise ValueError(f"sigma has {len(labels)} entries for {n} samples")
    xs: F64 | None = None
    if states is not None:
        xs = np.asarray(states, dtype=np.float64)
        if xs.ndim != 2 or xs.shape[0] != n:
            raise ValueError(f"states must have shape ({n}, n_states), got {xs.shape}")
    return stamps, uu, yy, labels, xs


def log_streams(data: Prepared, cdr: bool, state_label: str | None) -> list[Stream]:
    """The topics of a simulated log: (topic, message type, payloads), CDR or ROS 1; the
    Float64MultiArray of the states has one dimension named `state_label`, or none."""
    _, uu, yy, labels, xs = data
    streams: list[Stream] = [
        (TOPIC_U, FLOAT64, mw.float64_payloads(uu, cdr)),
        (TOPIC_Y, FLOAT64, mw.float64_payloads(yy, cdr)),
    ]
    if labels is not None:
        streams.append((TOPIC_MODE, STRING, mw.string_payloads(labels, cdr)))
    if xs is not None:
        streams.append((TOPIC_STATE, MULTI, mw.float64_array_payloads(xs, state_label, cdr)))
    return streams


def write_ros2_bag(
    path: Path,
    t: Any,
    u: Any,
    y: Any,
    sigma: Any = None,
    states: Any = None,
    *,
    storage: str = "sqlite3",
    t0_ns: int = DEFAULT_T0_NS,
    compression: str | None = None,
) -> None:
    """Write a ROS 2 bag folder (metadata.yaml + one .db3 or .mcap file).

    `sigma` (mode names) and `states` (shape (N, n)) are optional: None leaves out /truth/mode
    or /truth/state. `compression`: None, "message" or "file" (zstd, as `ros2 bag record
    --compression-mode`; sqlite3 storage only; "message" costs ~20 µs a message in rosbags'
    writer, e.g. 5 s for 60,000 samples × 4 topics)."""
    from rosbags import rosbag2 as r2

    plugins = {"sqlite3": r2.StoragePlugin.SQLITE3, "mcap": r2.StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f"storage must be 'sqlite3' or 'mcap', not {storage!r}")
    modes = {None: None, "message": r2.CompressionMode.MESSAGE, "file": r2.CompressionMode.FILE}
    if compression not in modes:
        raise ValueError(f"compression must be None, 'message' or 'file', not {compression!r}")
    data = prepare(t, u, y, sigma, states, t0_ns)

    def writer(tmp: Path) -> Any:
        w = r2.Writer(tmp, version=8, storage_plugin=plugins[storage])
        if (mode := modes[compression]) is not None:
            w.set_compression(mode, r2.CompressionFormat.ZSTD)
        return w

    def rewrite(tmp: Path) -> None:
        _, uu, yy, labels, xs = data
        if storage == "mcap" and labels is not None and xs is not None:
            # rosbag2's mcap plugin writes zstd chunks; rosbags' writer does not compress:
            # rewrite the same messages zstd-chunked (metadata.yaml stays true: same messages)
            (file,) = tmp.glob("*.mcap")
            mw.write_mcap(file, np.asarray(t), uu, yy, np.asarray(labels), xs, t0_ns=t0_ns)

    _write(Path(path), writer, r2.WriterError, data, ros1=False, then=rewrite)


def write_ros1_bag(
    path: Path,
    t: Any,
    u: Any,
    y: Any,
    sigma: Any = None,
    states: Any = None,
    *,
    t0_ns: int = DEFAULT_T0_NS,
    compression: str | None = None,
) -> None:
    """Write a ROS 1 bag (v2.0) with the same topics; `compression`: None, "bz2" or "lz4"."""
    from rosbags.rosbag1 import Writer, WriterError

    formats = {None: None, "bz2": Writer.CompressionFormat.BZ2, "lz4": Writer.CompressionFormat.LZ4}
    if compression not in formats:
        raise ValueError(f"compression must be None, 'bz2' or 'lz4', not {compression!r}")
    data = prepare(t, u, y, sigma, states, t0_ns)

    def writer(tmp: Path) -> Any:
        w = Writer(tmp)
        if (fmt := formats[compression]) is not None:
            w.set_compression(fmt)
        return w

    _write(Path(path), writer, WriterError, data, ros1=True)


def _write(
    path: Path,
    make_writer: Callable[[Path], Any],
    writer_error: type[Exception],
    data: Prepared,
    *,
    ros1: bool,
    then: Callable[[Path], None] | None = None,
) -> None:
    """Write the bag with a rosbags writer into a temporary sibling of `path` (ROS 1 or ROS 2
    payloads, sample by sample, every topic in turn: the bag is in time order); `then` may
    rework the written bag before it replaces `path`."""
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_FOXY)
    with atomic_path(path) as tmp:
        writer = make_writer(tmp)
        try:
            with writer:
                streams = [
                    (writer.add_connection(topic, typ, typestore=typestore), _split(payloads))
                    for topic, typ, payloads in log_streams(data, not ros1, None)
                ]
                write = writer.write
                for k, stamp in enumerate(data[0].tolist()):
                    for conn, payloads in streams:
                        write(conn, stamp, payloads[k])
        except (writer_error, OSError) as err:
            raise OutputError(
                f"{path}: cannot write the ROS {1 if ros1 else 2} bag: {err}"
            ) from err
        if then is not None:
            then(tmp)

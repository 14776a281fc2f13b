"""MCAP output: `write_mcap` writes a simulated log as ROS 2 CDR messages, zstd-chunked (the
topics and stamps of `rosbag_writer`; the state array has one dimension, "state"; log_time =
publish_time).

The messages are laid out with numpy (`BatchWriter`): CDR payloads are built per topic as 2-D
byte arrays (fixed layout) from templates serialized once by rosbags, the records of all
topics are merged by log time into one byte array by a compiled kernel, cut into chunks of
about `chunk_size` bytes, compressed, and written with their message indexes (packed with
numpy); the other records (header, schemas, channels, chunks, chunk indexes, statistics,
summary offsets, footer) are serialized by the `mcap` library. 60 k samples × 4 topics take
about 0.1 s.
"""

from __future__ import annotations

import contextlib
import os
import struct
import threading
import zlib
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from mcap import records as mr
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from numba import njit

from slpv_cli.errors import OutputError
from slpv_cli.io.messages import F64, I32, I64, MCAP_MAGIC, U8

DEFAULT_T0_NS = 1_700_000_000 * 1_000_000_000
LIBRARY = "slpv mcap_writer (numpy CDR)"


@njit(cache=True, inline="always")
def _put(out: U8, pos: int, value: int, size: int) -> None:  # pragma: no cover - compiled
    """`value` as `size` little-endian bytes at out[pos:]."""
    for j in range(size):
        out[pos + j] = (value >> (8 * j)) & 0xFF


@njit(cache=True)
def _pack(
    out: U8, rec_start: I64, chan: I32, seq: I64, logt: I64, pay: U8, pay_start: I64, pay_len: I64
) -> None:  # pragma: no cover - compiled
    """Message records (opcode, length, channel, sequence, log time = publish time, payload)."""
    for i in range(rec_start.size):
        p, n, q = rec_start[i], pay_len[i], pay_start[i]
        out[p] = 5
        _put(out, p + 1, n + 22, 8)
        _put(out, p + 9, chan[i], 2)
        _put(out, p + 11, seq[i], 4)
        _put(out, p + 15, logt[i], 8)
        _put(out, p + 23, logt[i], 8)
        out[p + 31 : p + 31 + n] = pay[q : q + n]


@dataclass
class _Topic:
    channel_id: int
    log_times: I64
    payloads: U8  # flat: the payloads one after the other
    lengths: I64


class BatchWriter:
    """Collects whole topics (times + payloads), then writes one indexed, chunked MCAP."""

    def __init__(self, profile: str = "ros2", library: str = LIBRARY) -> None:
        self.profile, self.library = profile, library
        self.schemas: list[mr.Schema] = []
        self.channels: list[mr.Channel] = []
        self.topics: list[_Topic] = []
        self._out: _Out | None = None

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        if self._out is not None:
            raise ValueError("schemas and channels are added before streaming()")
        sid = len(self.schemas) + 1
        self.schemas.append(mr.Schema(id=sid, data=data, encoding=encoding, name=name))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        if self._out is not None:
            raise ValueError("schemas and channels are added before streaming()")
        cid = len(self.channels) + 1
        self.channels.append(mr.Channel(cid, topic, message_encoding, {}, schema_id))
        return cid

    def add_messages(self, channel_id: int, log_times: I64, payloads: U8 | Sequence[bytes]) -> None:
        """`payloads`: an (N, L) uint8 array (all of length L) or N bytes objects."""
        t = np.asarray(log_times, dtype=np.int64)
        if isinstance(payloads, np.ndarray):
            arr = np.ascontiguousarray(payloads, dtype=np.uint8)
            if arr.ndim != 2 or arr.shape[0] != t.size:
                raise ValueError("payloads must be an (N, L) array with N = len(log_times)")
            self.add_packed(channel_id, t, arr.reshape(-1), np.full(t.size, arr.shape[1]))
            return
        if len(payloads) != t.size:
            raise ValueError("one payload per log time")
        lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=t.size)
        self.add_packed(channel_id, t, np.frombuffer(b"".join(payloads), np.uint8), lengths)

    def add_packed(self, channel_id: int, log_times: I64, flat: U8, lengths: I64) -> None:
        """Payloads of different lengths already packed: `flat` holds them one after the other,
        `lengths` their byte counts."""
        t = np.asarray(log_times, dtype=np.int64)
        lengths = np.asarray(lengths, dtype=np.int64)
        if lengths.size != t.size or int(lengths.sum()) != flat.size:
            raise ValueError("one length per log time, summing to the packed bytes")
        self.topics.append(_Topic(channel_id, t, flat, lengths))

    def write(self, path: Path, chunk_size: int = 1 << 20) -> None:
        """Write the file: records merged by log time, chunks of about `chunk_size` bytes."""
        if not any(tp.log_times.size for tp in self.topics):
            raise ValueError("no messages to write")
        with self.streaming(path, chunk_size):
            pass

    @contextlib.contextmanager
    def streaming(
        self, path: Path, chunk_size: int = 1 << 20, level: int = 3
    ) -> Iterator[BatchWriter]:
        """Write the file block by block: the schemas and channels added so far are written
        first; each `flush()` inside writes the messages added since (later log times than the
        block before) as chunks and forgets them; the summary follows at the end. Memory is set
        by a block, not by the file. `level`: zstd's (1 is ≈ 2.5× faster than 3 on JSON
        payloads, and no larger)."""
        try:
            fh = path.open("wb")
        except OSError as err:
            raise OutputError(f"{path}: cannot write ({err.strerror})") from err
        with fh:
            self._out = _Out(fh, chunk_size, np.zeros(len(self.channels) + 1, np.int64), level)
            try:
                header = mr.Header(self.profile, self.library)
                fh.write(MCAP_MAGIC + _serialized(header, *self.schemas, *self.channels))
                yield self
                self.flush()
                self._summary()
            finally:
                self._out = None

    def flush(self) -> None:
        """Write the messages added since the last flush (inside `streaming`) as chunks."""
        out = self._out
        if out is None:
            raise ValueError("flush() writes inside streaming()")
        if not self.topics:
            return
        # ---- the block's messages, merged by log time (stable: equal times keep topic order)
        tps, self.topics = self.topics, []
        seqs = []
        for tp in tps:  # sequence numbers count on per channel, block after block
            seqs.append(np.arange(tp.log_times.size, dtype=np.int64) + out.counts[tp.channel_id])
            out.counts[tp.channel_id] += tp.log_times.size
        logt = np.concatenate([tp.log_times for tp in tps])
        if logt.size == 0:
            return
        if out.t_max is not None and int(logt.min()) < out.t_max:
            raise ValueError("a block's messages must not be older than the block before")
        order = np.argsort(logt, kind="stable")
        logt = logt[order]
        out.total += int(logt.size)
        out.t_min = int(logt[0]) if out.t_min is None else out.t_min
        out.t_max = int(logt[-1])
        chan = np.concatenate([np.full(tp.log_times.size, tp.channel_id, np.int32) for tp in tps])
        chan, seq = chan[order], np.concatenate(seqs)[order]
        lengths = np.concatenate([tp.lengths for tp in tps])  # each topic's sum to its payloads
        pstart, plen = (np.cumsum(lengths) - lengths)[order], lengths[order]
        pay = np.concatenate([tp.payloads for tp in tps]) if len(tps) > 1 else tps[0].payloads
        rec_len = plen + 31
        rec_start = np.cumsum(rec_len) - rec_len
        stream = np.empty(int(rec_len.sum()), np.uint8)
        _pack(stream, rec_start, chan, seq, logt, pay, pstart, plen)
        # chunk k holds the records starting in [k·chunk_size, (k+1)·chunk_size)
        bounds = np.flatnonzero(np.diff(rec_start // out.chunk_size)) + 1
        cuts = list(pairwise([0, *bounds.tolist(), rec_start.size]))
        spans = [(int(rec_start[a]), int(rec_start[b - 1] + rec_len[b - 1])) for a, b in cuts]
        fh = out.fh
        packed_chunks = _compress_all([stream[r0:r1] for r0, r1 in spans], out.level)
        for (a, b), (r0, r1), packed in zip(cuts, spans, packed_chunks, strict=True):
            body = stream[r0:r1]
            t0, t1 = int(logt[a]), int(logt[b - 1])  # (sorted)
            chunk = mr.Chunk(
                compression="zstd",
                data=packed,
                message_end_time=t1,
                message_start_time=t0,
                uncompressed_crc=zlib.crc32(body.data),
                uncompressed_size=len(body),
            )
            chunk_off = fh.tell()
            fh.write(_serialized(chunk))
            mi_start = fh.tell()
            index_offsets: dict[int, int] = {}
            c_chan, c_off, c_t = chan[a:b], rec_start[a:b] - r0, logt[a:b]
            for cid in np.flatnonzero(np.bincount(c_chan)).tolist():
                sel = c_chan == cid  # a Message Index record (the library packs pair by pair):
                raw = np.column_stack([c_t[sel], c_off[sel]]).astype("<u8").tobytes()
                index_offsets[cid] = fh.tell()
                fh.write(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(raw), cid, len(raw)))
                fh.write(raw)
            out.chunk_indexes.append(
                mr.ChunkIndex(
                    chunk_length=mi_start - chunk_off,
                    chunk_start_offset=chunk_off,
                    compression="zstd",
                    compressed_size=len(packed),
                    message_end_time=t1,
                    message_index_length=fh.tell() - mi_start,
                    message_index_offsets=index_offsets,
                    message_start_time=t0,
                    uncompressed_size=len(body),
                )
            )

    def _summary(self) -> None:
        """Data end, then the summary: schemas, channels, statistics, chunk indexes, and their
        offsets; the footer."""
        out = self._out
        assert out is not None
        if out.t_min is None or out.t_max is None:
            raise ValueError("no messages to write")
        fh = out.fh
        fh.write(_serialized(mr.DataEnd(0)))  # (no data section CRC)
        stats = mr.Statistics(
            attachment_count=0,
            channel_count=len(self.channels),
            channel_message_counts={c.id: int(out.counts[c.id]) for c in self.channels},
            chunk_count=len(out.chunk_indexes),
            message_count=out.total,
            message_end_time=out.t_max,
            message_start_time=out.t_min,
            metadata_count=0,
            schema_count=len(self.schemas),
        )
        groups: list[tuple[int, Sequence[mr.McapRecord]]] = [
            (Opcode.SCHEMA, self.schemas),
            (Opcode.CHANNEL, self.channels),
            (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, out.chunk_indexes),
        ]
        summary_start = fh.tell()
        summary, offsets = b"", []
        for opcode, records in groups:
            data = _serialized(*records)
            offsets.append(mr.SummaryOffset(opcode, summary_start + len(summary), len(data)))
            summary += data
        offsets_start = summary_start + len(summary)
        summary += _serialized(*offsets)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start)
        crc = zlib.crc32(summary + footer_head)
        fh.write(summary)
        fh.write(_serialized(mr.Footer(summary_start, offsets_start, crc)) + MCAP_MAGIC)


@dataclass
class _Out:
    """What a file being written keeps between blocks."""

    fh: Any
    chunk_size: int
    counts: I64  # messages written per channel id
    level: int = 3
    chunk_indexes: list[mr.ChunkIndex] = field(default_factory=list)
    total: int = 0
    t_min: int | None = None
    t_max: int | None = None


def _serialized(*records: mr.McapRecord) -> bytes:
    """MCAP records as the `mcap` library serializes them."""
    out = RecordBuilder()
    for rec in records:
        rec.write(out)
    return cast(bytes, out.end())  # type: ignore[no-untyped-call]


def _compress_all(bodies: list[U8], level: int = 3) -> list[bytes]:
    """Every chunk zstd-compressed, on up to 4 threads (zstd releases the GIL); one compressor
    per thread (a zstd context is not thread-safe)."""
    import zstandard

    local = threading.local()

    def one(body: U8) -> bytes:
        if not hasattr(local, "cctx"):
            local.cctx = zstandard.ZstdCompressor(level=level)
        return cast(bytes, local.cctx.compress(body))

    workers = max(1, min(4, os.cpu_count() or 1, len(bodies)))
    if workers == 1:
        return [one(b) for b in bodies]
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(one, bodies))


_CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation: little endian, no options


def _typestore(ros1: bool = False) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def ros2_msgdef(typename: str) -> str:
    """The ros2msg schema text of a standard ROS 2 type (rosbags' Humble store)."""
    return str(_typestore().generate_msgdef(typename, ros_version=2)[0])


def float64_payloads(values: F64, cdr: bool = True) -> U8:
    """std_msgs/msg/Float64 payloads (N, 12): CDR header 00 01 00 00 + little-endian double
    (ROS 1, `cdr` False: (N, 8), the double alone)."""
    v = np.ascontiguousarray(values, dtype="<f8")
    head = 4 if cdr else 0
    out = np.empty((v.size, head + 8), np.uint8)
    out[:, :head] = np.frombuffer(_CDR_LE[:head], np.uint8)
    out[:, head:] = v.view(np.uint8).reshape(-1, 8)
    return out


def float64_array_payloads(rows: F64, label: str | None = "state", cdr: bool = True) -> U8:
    """std_msgs/msg/Float64MultiArray payloads, one per row: one dimension (label, n, n), or
    none for `label` None; data_offset 0, data = the row. The fixed prefix comes from rosbags'
    serializer (CDR, or ROS 1 for `cdr` False)."""
    ts = _typestore(ros1=not cdr)
    rows = np.ascontiguousarray(np.atleast_2d(rows), dtype="<f8")
    N, n = rows.shape
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Arr = ts.types["std_msgs/msg/Float64MultiArray"]
    dims = [] if label is None else [Dim(label=label, size=n, stride=n)]
    msg = Arr(layout=Layout(dim=dims, data_offset=0), data=np.zeros(n, np.float64))
    serialize = ts.serialize_cdr if cdr else ts.serialize_ros1
    template = np.frombuffer(bytes(serialize(msg, "std_msgs/msg/Float64MultiArray")), np.uint8)
    out = np.tile(template, (N, 1))
    out[:, template.size - 8 * n :] = rows.view(np.uint8).reshape(N, 8 * n)
    return out


def string_payloads(labels: Sequence[str], cdr: bool = True) -> list[bytes]:
    """std_msgs/msg/String payloads: CDR = encapsulation + u32 length (with NUL) + bytes + NUL;
    ROS 1 = u32 length + bytes (each distinct label serialized once)."""
    cache: dict[str, bytes] = {}
    for text in set(labels):
        data = text.encode() + b"\x00" * cdr  # (a CDR string ends in NUL, counted)
        cache[text] = _CDR_LE[: 4 * cdr] + struct.pack("<I", len(data)) + data
    return [cache[s] for s in labels]


def write_mcap(
    path: Path,
    t: F64,
    u: F64,
    y: F64,
    sigma: npt.NDArray[np.str_] | npt.NDArray[np.object_] | None,
    states: F64 | None,
    t0_ns: int = DEFAULT_T0_NS,
) -> None:
    """The simulated log as an MCAP (see the module doc); `sigma` / `states` None leave their
    topic out (a log as a robot writes it: u and y only)."""
    from slpv_cli.io import rosbag_writer as rw

    data = rw.prepare(t, u, y, sigma, states, t0_ns)
    w = BatchWriter(profile="ros2")
    sid = {n: w.add_schema(n, "ros2msg", ros2_msgdef(n).encode()) for n in rw.MESSAGE_TYPES}
    for topic, typ, payloads in rw.log_streams(data, True, "state"):
        w.add_messages(w.add_channel(topic, "cdr", sid[typ]), data[0], payloads)
    w.write(Path(path))

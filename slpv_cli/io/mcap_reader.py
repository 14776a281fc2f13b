"""MCAP logs: `inspect_mcap` (topics, counts, rates, field paths) and `read_mcap` (signals).

Supported messages: ROS 2 CDR (schema encoding ros2msg or ros2idl, parsed with rosbags'
typesys) and JSON (schema jsonschema or none); chunks uncompressed, zstd or lz4; indexed files
(summary with chunk indexes) and unindexed ones (scanned). Channels with other encodings
(protobuf, flatbuffer, ros1, ...) are listed with a note and skipped; requesting one of them
is a LogError.

Reading (`read_mcap`, fast path): the file is parsed here, not by the mcap library. The chunk
records of the wanted channels are read from the offsets in the summary's chunk indexes,
decompressed, CRC-checked, and their records located by a compiled scan
(`cdr_fast.select_messages`; worker threads do this, the GIL is released).
A CDR channel whose payloads all share one layout (same length and same string lengths and
sequence counts: checked on every message of every chunk) is decoded with numpy views at the
field's byte offset; first / middle / last payload of each chunk are also decoded by rosbags
and compared. Anything else goes message by message through rosbags' `deserialize_cdr` (or
`json.loads`), with identical results. `fast=False` reads everything through the mcap library's
`iter_messages` and rosbags (the reference path the tests compare against).

Inspecting (`inspect_mcap`) an indexed file reads only the summary section plus, per channel,
the message index records of a bounded number of chunks (about 200 k times per channel at
most, spread over the file; the first / last chunks by time give exact start / end): no
payload is decompressed except one message of each JSON channel (for its field names).
Unindexed files are scanned completely.
"""

from __future__ import annotations

import contextlib
import json
import math
import mmap
import os
import re
import struct
import threading
import zlib
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt

from slpv_cli.errors import LogError
from slpv_cli.io import cdr_fast
from slpv_cli.io.messages import (
    F64,
    I64,
    LFS_PREFIX,
    LogInfo,
    Series,
    SignalRequest,
    TopicInfo,
    rate_and_jitter,
)
from slpv_cli.io.messages import MCAP_MAGIC as MAGIC

U8 = npt.NDArray[np.uint8]
I32 = npt.NDArray[np.int32]
STR = npt.NDArray[np.str_]

FOOTER_TAIL = 1 + 8 + 20 + 8  # footer record + trailing magic
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 7, 8, 0x0B, 0x0F

WINDOW = 1 << 20  # records per compiled scan call
MI_SAMPLE_CHUNKS = 12  # chunks whose message index feeds the rate / jitter of a channel
MI_SAMPLE_RECORDS = 200_000  # ... or fewer once this many times are collected
MI_BOUND_READS = 32  # message index reads per channel to pin its exact start / end
PY_SUMMARY_LIMIT = 512 << 10  # summaries up to this size are parsed without numba
SCAN_LIMIT = 64 << 20  # an indexed file without message indexes is scanned up to this size
MAX_RELAYOUTS = 8  # consecutive chunks without a fixed layout before a channel stays slow
MAX_LISTED = 40  # fields listed in an error message
FIELD_CAP = 200  # numeric fields listed per topic by inspect
SUPPORTED = "supported: ROS 2 CDR with ros2msg / ros2idl schemas, and JSON"


class _CorruptError(Exception):
    """A malformed record; turned into a LogError naming the file."""


# ----------------------------------------------------------------------------- records


class _Cursor:
    def __init__(self, data: bytes | memoryview, pos: int = 0, end: int | None = None) -> None:
        self.data = data
        self.pos = pos
        self.end = len(data) if end is None else end

    def _take(self, n: int) -> int:
        at = self.pos
        if n < 0 or at + n > self.end:
            raise _CorruptError("record shorter than its fields")
        self.pos += n
        return at

    def u16(self) -> int:
        return int(struct.unpack_from("<H", self.data, self._take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack_from("<I", self.data, self._take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack_from("<Q", self.data, self._take(8))[0])

    def raw(self, n: int) -> bytes:
        at = self._take(n)
        return bytes(self.data[at : at + n])

    def text(self) -> str:
        try:
            return self.raw(self.u32()).decode("utf-8")
        except UnicodeDecodeError as err:
            raise _CorruptError(f"invalid UTF-8 in a string field ({err})") from None


@dataclass(frozen=True)
class _Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class _Channel:
    id: int
    schema_id: int
    topic: str
    encoding: str


@dataclass(frozen=True)
class _Stats:
    message_count: int
    chunk_count: int
    start: int
    end: int
    counts: dict[int, int]


def _parse_schema(data: bytes | memoryview, pos: int, end: int) -> _Schema:
    c = _Cursor(data, pos, end)
    sid = c.u16()
    name = c.text()
    enc = c.text()
    body = c.raw(c.u32())
    return _Schema(sid, name, enc, body)


def _parse_channel(data: bytes | memoryview, pos: int, end: int) -> _Channel:
    c = _Cursor(data, pos, end)
    cid = c.u16()
    sid = c.u16()
    topic = c.text()
    enc = c.text()
    return _Channel(cid, sid, topic, enc)


def _parse_stats(data: bytes | memoryview, pos: int, end: int) -> _Stats:
    c = _Cursor(data, pos, end)
    count = c.u64()
    c.u16()  # schemas
    c.u32()  # channels
    c.u32()  # attachments
    c.u32()  # metadata
    chunks = c.u32()
    start, stop = c.u64(), c.u64()
    n = c.u32()
    counts: dict[int, int] = {}
    stop_at = c.pos + n
    while c.pos < stop_at:
        cid = c.u16()
        counts[cid] = c.u64()
    return _Stats(count, chunks, start, stop, counts)


def _decompress(compression: str, data: bytes | memoryview, size: int) -> bytes | memoryview:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=max(size, 1))
    if compression == "lz4":
        import lz4.frame

        out: bytes = lz4.frame.decompress(bytes(data))
        return out
    raise _CorruptError(f"chunk compression '{compression}' is not supported (none, zstd, lz4)")


def _py_records(data: bytes) -> tuple[int, U8, I64, I64]:
    """`cdr_fast.index_records` in Python for small buffers (the summary section)."""
    pos, end = 0, len(data)
    ops: list[int] = []
    offs: list[int] = []
    lens: list[int] = []
    bad = -1
    while pos < end:
        if end - pos < 9:
            bad = pos
            break
        ln = int.from_bytes(data[pos + 1 : pos + 9], "little")
        if ln > end - pos - 9:
            bad = pos
            break
        ops.append(data[pos])
        offs.append(pos)
        lens.append(ln)
        pos += 9 + ln
    return (
        bad,
        np.array(ops, dtype=np.uint8),
        np.array(offs, dtype=np.int64),
        np.array(lens, dtype=np.int64),
    )


def _py_chunk_indexes(
    buf: U8, offsets: I64, lengths: I64
) -> tuple[int, npt.NDArray[np.int64], I64, I32, I64]:
    """`cdr_fast.parse_chunk_indexes` in Python for small summaries."""
    data = buf.tobytes()
    n = offsets.size
    table = np.zeros((n, 10), np.int64)
    mchunk: list[int] = []
    mchan: list[int] = []
    moff: list[int] = []
    codes = {"": 0, "zstd": 1, "lz4": 2}
    for i, (o, ln) in enumerate(zip(offsets.tolist(), lengths.tolist(), strict=True)):
        try:
            c = _Cursor(data, o + 9, o + 9 + ln)
            row = [c.u64(), c.u64(), c.u64(), c.u64()]
            mlen = c.u32()
            stop = c.pos + mlen
            while c.pos < stop:
                mchunk.append(i)
                mchan.append(c.u16())
                mo = c.u64()
                moff.append(mo - (1 << 64) if mo >= 1 << 63 else mo)
            mi_len = c.u64()
            clen = c.u32()
            q = c.pos
            comp = c.raw(clen).decode("utf-8", "replace")
            vals = [*row, mi_len, c.u64(), c.u64(), codes.get(comp, 3), q, clen]
            table[i] = [v - (1 << 64) if v >= 1 << 63 else v for v in vals]  # as numba wraps
        except _CorruptError:
            return i, table, np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int64)
    return (
        -1,
        table,
        np.array(mchunk, dtype=np.int64),
        np.array(mchan, dtype=np.int32),
        np.array(moff, dtype=np.int64),
    )


@dataclass
class _Selected:
    """The wanted messages of one chunk, grouped by slot: [bounds[k], bounds[k + 1])."""

    buf: U8
    raw: bytes | memoryview
    bounds: I64
    logt: I64
    start: I64
    length: I64


@dataclass
class _Run:
    """Message records of one buffer: channel, log time, payload start and length."""

    buf: U8
    raw: bytes | memoryview
    chan: I32
    logt: I64
    start: I64
    length: I64


# ----------------------------------------------------------------------------- the file


def _lfs_message(path: Path, head: bytes) -> str:
    text = head.decode("utf-8", "replace")
    oid = re.search(r"oid (\S+)", text)
    size = re.search(r"size (\d+)", text)
    extra = ""
    if oid or size:
        extra = " (" + ", ".join(
            x for x in (oid and oid.group(1), size and f"{size.group(1)} bytes") if x
        )
        extra += ")"
    return (
        f"{path}: is a Git LFS pointer{extra}, not the log itself: fetch the real file "
        "(`git lfs pull`, or download it from the repository's LFS storage)"
    )


def _magic_message(path: Path, head: bytes) -> str:
    if head.startswith(b"\x89MCAP0\n"):
        return (
            f"{path}: corrupt MCAP: the magic bytes end in 0A instead of 0D 0A, so the file was "
            "damaged by a line-ending conversion (CRLF → LF, e.g. git's `eol=lf` / `text` "
            "attributes); every other CR LF byte pair is probably damaged too. Fetch the file "
            "again as binary (mark *.mcap `binary` / `-text` in .gitattributes)"
        )
    if head.startswith(b"\x89MCAP"):
        return f"{path}: unsupported MCAP version or corrupt magic bytes {head[:8]!r}"
    hints = {
        b"#ROSBAG V": "it is a ROS 1 bag",
        b"SQLite format 3": "it is an SQLite database (a ROS 2 .db3 bag?)",
        b"\x28\xb5\x2f\xfd": "it is zstd-compressed as a whole: decompress it first",
        b"PK\x03\x04": "it is a zip archive",
        b"\x1f\x8b": "it is gzip-compressed: decompress it first",
        b"<!DOCTYPE": "it is an HTML page (a failed download?)",
        b"<html": "it is an HTML page (a failed download?)",
    }
    for prefix, hint in hints.items():
        if head.startswith(prefix):
            return f"{path}: not an MCAP file: {hint}"
    return f"{path}: not an MCAP file (its first bytes are {head[:8]!r}, not {MAGIC!r})"


class _McapFile:
    """One MCAP file: header, summary (when present), channel / schema tables."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.where = str(path)
        if not path.exists():
            raise LogError(f"{path}: no such file")
        if path.is_dir():
            raise LogError(f"{path}: is a folder, expected an .mcap file")
        self.size = path.stat().st_size
        if self.size == 0:
            raise LogError(f"{path}: the file is empty (0 bytes)")
        self.fh: BinaryIO = path.open("rb")
        self.lock = threading.Lock()
        self.seen_chunks = 0  # chunk records decompressed (scans: all of them)
        self.seen_compressions: set[str] = set()
        try:
            self._open()
        except _CorruptError as err:
            self.close()
            raise LogError(f"{path}: corrupt MCAP: {err}") from None
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        self.fh.close()

    def _read(self, pos: int, n: int) -> bytes:
        if pos < 0 or n < 0 or pos + n > self.size:
            raise _CorruptError(f"an offset points outside the file ({pos} + {n} bytes)")
        self.fh.seek(pos)
        data = self.fh.read(n)
        if len(data) != n:
            raise _CorruptError(f"unexpected end of file at byte {pos + len(data)}")
        return data

    def _open(self) -> None:
        head = self._read(0, min(self.size, 256))
        if head.startswith(LFS_PREFIX):
            raise LogError(_lfs_message(self.path, head))
        if not head.startswith(MAGIC):
            if not head.strip(b" \t\r\n\x00"):
                raise LogError(f"{self.path}: the file is empty (only blanks / zero bytes)")
            raise LogError(_magic_message(self.path, head))
        self.notes: list[str] = []
        self.schemas: dict[int, _Schema] = {}
        self.channels: dict[int, _Channel] = {}
        self.stats: _Stats | None = None
        self.chunk_table: npt.NDArray[np.int64] = np.zeros((0, 10), np.int64)
        self.chunk_comp: list[str] = []
        self.map_chunk: I64 = np.zeros(0, np.int64)
        self.map_chan: I32 = np.zeros(0, np.int32)
        self.map_off: I64 = np.zeros(0, np.int64)
        if self.size < len(MAGIC) + 9:
            raise self._truncated()
        hdr = self._read(8, min(self.size - 8, 9))
        op, ln = hdr[0], struct.unpack_from("<Q", hdr, 1)[0]
        if op != OP_HEADER or ln > self.size:
            raise _CorruptError("the first record is not a Header")
        if 8 + 9 + ln > self.size:
            raise self._truncated()
        c = _Cursor(self._read(17, ln))
        self.profile = c.text()
        self.library = c.text()
        self.data_start = 17 + ln
        tail_ok = False
        if self.size >= self.data_start + FOOTER_TAIL:
            tail = self._read(self.size - FOOTER_TAIL, FOOTER_TAIL)
            tail_ok = (
                tail[-8:] == MAGIC
                and tail[0] == OP_FOOTER
                and struct.unpack_from("<Q", tail, 1)[0] == 20
            )
        if not tail_ok:
            raise self._truncated()
        self.footer_pos = self.size - FOOTER_TAIL
        summary_start, summary_offset_start = struct.unpack_from("<QQ", tail, 9)
        self.has_summary = summary_start != 0
        if self.has_summary:
            try:
                self._read_summary(summary_start, summary_offset_start)
            except _CorruptError as err:
                self.notes.append(f"the summary section is unreadable ({err}): records scanned")
                self.has_summary = False
                self.schemas, self.channels, self.stats = {}, {}, None
                self.chunk_table = np.zeros((0, 10), np.int64)
        n_chunks = self.chunk_table.shape[0]
        known = set(self.channels)
        self.indexed = (
            self.has_summary
            and n_chunks > 0
            and bool(known)
            and set(self.map_chan.tolist()) <= known
        )
        if self.has_summary and not self.indexed:
            self.notes.append("the summary has no chunk index: records scanned")
        if not self.has_summary:
            self.notes.append("no summary section (unindexed file): records scanned")

    def _truncated(self) -> LogError:
        return LogError(
            f"{self.path}: truncated or incomplete MCAP ({self.size} bytes, no footer and end "
            "magic): the recording was interrupted or the file was cut short (e.g. a partial "
            "download); `mcap recover` can salvage the complete chunks"
        )

    def _read_summary(self, start: int, offset_start: int) -> None:
        end = offset_start if offset_start else self.footer_pos
        if not self.data_start <= start <= end <= self.footer_pos:
            raise _CorruptError("summary offsets point outside the file")
        data = self._read(start, end - start)
        buf = np.frombuffer(data, np.uint8)
        small = len(data) <= PY_SUMMARY_LIMIT  # pure Python: no compiled-code start-up cost
        if small:
            bad, op, off, ln = _py_records(data)
        else:
            bad, _, op, off, ln, _, _ = cdr_fast.index_records(buf, 0, len(data), 1 << 62)
        if bad >= 0:
            raise _CorruptError(f"malformed summary record at byte {start + bad}")
        for i in np.flatnonzero((op == OP_SCHEMA) | (op == OP_CHANNEL) | (op == OP_STATISTICS)):
            p, e = int(off[i]) + 9, int(off[i] + 9 + ln[i])
            if op[i] == OP_SCHEMA:
                s = _parse_schema(data, p, e)
                self.schemas[s.id] = s
            elif op[i] == OP_CHANNEL:
                ch = _parse_channel(data, p, e)
                self.channels[ch.id] = ch
            else:
                self.stats = _parse_stats(data, p, e)
        sel = np.flatnonzero(op == OP_CHUNK_INDEX)
        parse = _py_chunk_indexes if small else cdr_fast.parse_chunk_indexes
        bad_i, table, mchunk, mchan, moff = parse(
            buf, off[sel].astype(np.int64), ln[sel].astype(np.int64)
        )
        if bad_i >= 0:
            raise _CorruptError("malformed chunk index record")
        self.chunk_table, self.map_chunk, self.map_chan, self.map_off = table, mchunk, mchan, moff
        names = {0: "", 1: "zstd", 2: "lz4"}
        self.chunk_comp = [
            names.get(int(code)) or bytes(data[int(q) : int(q) + int(n)]).decode("utf-8", "replace")
            for code, q, n in table[:, 7:10]
        ]
        if table.size and (
            np.any(table[:, 2] < self.data_start)
            or np.any(table[:, 2] + table[:, 3] > self.footer_pos)
        ):
            raise _CorruptError("a chunk index points outside the data section")

    # ---------------------------------------------------------------- chunks and records

    def _pread(self, pos: int, n: int) -> bytes:
        """Thread-safe read of n bytes at pos."""
        if pos < 0 or n < 0 or pos + n > self.size:
            raise _CorruptError(f"an offset points outside the file ({pos} + {n} bytes)")
        if hasattr(os, "pread"):
            data = os.pread(self.fh.fileno(), n, pos)
        else:  # pragma: no cover - Windows
            with self.lock:
                data = self._read(pos, n)
        if len(data) != n:
            raise _CorruptError(f"unexpected end of file at byte {pos + len(data)}")
        return data

    def read_chunk(self, i: int) -> bytes | memoryview:
        """The decompressed records of chunk `i` of the chunk index table."""
        off, length = int(self.chunk_table[i, 2]), int(self.chunk_table[i, 3])
        rec = self._pread(off, length)
        if rec[0] != OP_CHUNK or struct.unpack_from("<Q", rec, 1)[0] != length - 9:
            raise _CorruptError(f"no chunk record at byte {off} (the chunk index is wrong)")
        return self._chunk_content(memoryview(rec), 9, length, off)

    def _chunk_content(
        self, data: bytes | memoryview, pos: int, end: int, file_off: int
    ) -> bytes | memoryview:
        c = _Cursor(data, pos, end)
        c.u64()  # message start time
        c.u64()  # message end time
        usize = c.u64()
        crc = c.u32()
        comp = c.text()
        self.seen_compressions.add(comp or "none")
        self.seen_chunks += 1
        n = c.u64()
        at = c._take(n)
        body = data[at : at + n]
        try:
            out = _decompress(comp, body, usize)
        except _CorruptError:
            raise
        except Exception as err:
            raise _CorruptError(f"chunk at byte {file_off} does not decompress ({err})") from None
        if len(out) != usize:
            raise _CorruptError(
                f"chunk at byte {file_off}: {len(out)} bytes after decompression, {usize} announced"
            )
        if crc and zlib.crc32(out) != crc:  # ~0.5 ms per MB, in the worker threads
            raise _CorruptError(f"chunk at byte {file_off} fails its CRC check (damaged data)")
        return out

    def walk(
        self,
        buf: U8,
        raw: bytes | memoryview,
        start: int,
        end: int,
        on_run: Callable[[_Run], None],
        top: bool,
        base: int = 0,
    ) -> None:
        """Feed the message records of buf[start:end] to `on_run` in file order; register
        schema / channel records; descend into chunks (top level only)."""
        pos = start
        while pos < end:
            bad, nxt, op, off, ln, chan, logt = cdr_fast.index_records(buf, pos, end, WINDOW)
            if np.any(chan == -2):
                raise _CorruptError(
                    f"message record too short at byte {base + int(off[chan == -2][0])}"
                )
            special = np.flatnonzero(op != OP_MESSAGE)
            prev = 0
            stop = False
            for idx in special.tolist():
                if idx > prev:
                    self._emit(buf, raw, chan, logt, off, ln, prev, idx, on_run)
                prev = idx + 1
                o = int(op[idx])
                p, e = int(off[idx]) + 9, int(off[idx] + 9 + ln[idx])
                if o == OP_SCHEMA:
                    s = _parse_schema(raw, p, e)
                    self.schemas.setdefault(s.id, s)
                elif o == OP_CHANNEL:
                    ch = _parse_channel(raw, p, e)
                    self.channels.setdefault(ch.id, ch)
                elif o == OP_CHUNK and top:
                    inner = self._chunk_content(raw, p, e, base + p - 9)
                    ibuf = np.frombuffer(inner, np.uint8)
                    self.walk(ibuf, inner, 0, len(inner), on_run, top=False)
                elif o in (OP_DATA_END, OP_FOOTER) and top:
                    stop = True
                    break
            if stop:
                return
            if prev < op.size:
                self._emit(buf, raw, chan, logt, off, ln, prev, op.size, on_run)
            if bad >= 0:
                what = "data section" if top else "chunk"
                raise _CorruptError(f"malformed record in the {what} at byte {base + bad}")
            pos = nxt

    @staticmethod
    def _emit(
        buf: U8,
        raw: bytes | memoryview,
        chan: I32,
        logt: I64,
        off: I64,
        ln: I64,
        a: int,
        b: int,
        on_run: Callable[[_Run], None],
    ) -> None:
        on_run(_Run(buf, raw, chan[a:b], logt[a:b], off[a:b] + 31, ln[a:b] - 22))

    def scan(self, on_run: Callable[[_Run], None]) -> None:
        """All records of the data section in file order (unindexed files)."""
        mm = mmap.mmap(self.fh.fileno(), 0, access=mmap.ACCESS_READ)
        view = memoryview(mm)
        try:
            buf = np.frombuffer(view, np.uint8)
            self.walk(buf, view, self.data_start, self.size - 8, on_run, top=True)
        finally:
            buf = np.zeros(0, np.uint8)
            with contextlib.suppress(BufferError):
                view.release()
            with contextlib.suppress(BufferError):
                mm.close()

    def chunks_for(self, channel_ids: set[int]) -> list[int]:
        """Chunk numbers (file order) that hold messages of these channels or may hold them
        (chunks without message index offsets)."""
        n = self.chunk_table.shape[0]
        has_map = np.bincount(self.map_chunk, minlength=n) > 0 if n else np.zeros(0, bool)
        hit = np.zeros(n, bool)
        if channel_ids:
            rows = np.isin(self.map_chan, np.array(sorted(channel_ids), np.int32))
            hit[self.map_chunk[rows]] = True
        sel = np.flatnonzero(hit | ~has_map)
        order = np.argsort(self.chunk_table[sel, 2], kind="stable")
        return [int(i) for i in sel[order]]

    def read_indexed(self, slots: dict[int, int], on_chunk: Callable[[_Selected], None]) -> None:
        """Read, decompress and select (in worker threads: zstandard, lz4 and the compiled
        scan release the GIL) the chunks holding the channels of `slots` (channel id → slot);
        `on_chunk` gets them in file order."""
        slot_of = np.full(1 << 16, -1, np.int32)
        for cid, k in slots.items():
            slot_of[cid] = k
        nslots = max(slots.values()) + 1

        def work(i: int) -> _Selected:
            data = self.read_chunk(i)
            buf = np.frombuffer(data, np.uint8)
            bad, bounds, logt, start, length = cdr_fast.select_messages(
                buf, 0, len(data), slot_of, nslots
            )
            if bad >= 0:
                off = int(self.chunk_table[i, 2])
                raise _CorruptError(f"malformed record at byte {bad} of the chunk at byte {off}")
            return _Selected(buf, data, bounds, logt, start, length)

        chunks = self.chunks_for(set(slots))
        workers = min(4, os.cpu_count() or 1, len(chunks))
        if workers <= 1 or len(chunks) < 4:
            for i in chunks:
                on_chunk(work(i))
            return
        ahead = 2 * workers
        with ThreadPoolExecutor(max_workers=workers) as pool:
            pending: deque[Future[_Selected]] = deque()
            todo = iter(chunks)
            try:
                for i in todo:
                    pending.append(pool.submit(work, i))
                    if len(pending) >= ahead:
                        break
                while pending:
                    sel = pending.popleft().result()
                    nxt = next(todo, None)
                    if nxt is not None:
                        pending.append(pool.submit(work, nxt))
                    on_chunk(sel)
            finally:
                for fut in pending:
                    fut.cancel()

    def message_index(self, offset: int, channel: int) -> tuple[I64, I64] | None:
        """(log times, offsets in the chunk) of one Message Index record, in file order."""
        head = self._read(offset, 15)
        if head[0] != OP_MESSAGE_INDEX or struct.unpack_from("<H", head, 9)[0] != channel:
            return None
        n = struct.unpack_from("<I", head, 11)[0]
        if n % 16 or offset + 15 + n > self.size:
            return None
        rec = np.frombuffer(self._read(offset + 15, n), "<u8").reshape(-1, 2).astype(np.int64)
        order = np.argsort(rec[:, 1], kind="stable")
        return rec[order, 0], rec[order, 1]


# ----------------------------------------------------------------------------- type support


@dataclass(frozen=True)
class _Support:
    kind: str  # "cdr", "json" or "none"
    reason: str = ""
    store: Any = None  # rosbags Typestore
    typename: str = ""

    @property
    def defs(self) -> dict[str, Any]:
        return dict(self.store.fielddefs) if self.store is not None else {}


_TYPESTORES: dict[tuple[str, str, bytes], tuple[Any, str] | str] = {}


def _typestore(schema: _Schema) -> tuple[Any, str] | str:
    """(rosbags Typestore, type name) of a ros2msg / ros2idl schema, or why it fails."""
    key = (schema.encoding, schema.name, schema.data)
    if key in _TYPESTORES:
        return _TYPESTORES[key]
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
    from rosbags.typesys.msg import normalize_msgtype

    result: tuple[Any, str] | str
    try:
        text = schema.data.decode("utf-8")
        if schema.encoding == "ros2msg" and re.search(r"^---\s*$", text, re.M):
            raise ValueError(
                "the definition holds '---' (a service / action definition, as rosbag2 writes "
                "for service events), not one message"
            )
        if schema.encoding == "ros2msg":
            typs = get_types_from_msg(text, schema.name)
        else:
            typs = {}
            sep = "=" * 80 + "\n"
            if text.startswith(f"{sep}IDL: "):
                for part in text.split(sep)[1:]:
                    _, idl = part.split("\n", 1)
                    typs.update(get_types_from_idl(idl))
            else:
                typs.update(get_types_from_idl(text))
        store = get_typestore(Stores.EMPTY)
        store.register(typs)
        name = schema.name
        if name not in store.fielddefs:
            name = normalize_msgtype(name)
        if name not in store.fielddefs:
            raise ValueError(f"the definition does not define {schema.name}")
        _check_defined(store.fielddefs, name)
        result = (store, name)
    except Exception as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        result = f"cannot parse its {schema.encoding} schema '{schema.name}' ({msg[:200]})"
    _TYPESTORES[key] = result
    return result


def _check_defined(defs: dict[str, Any], name: str, seen: set[str] | None = None) -> None:
    seen = set() if seen is None else seen
    if name in seen:
        return
    seen.add(name)
    if name not in defs:
        raise ValueError(f"type {name} is used but not defined")
    for _, desc in defs[name][1]:
        sub = desc if int(desc[0]) in (cdr_fast.BASE, cdr_fast.NAME) else desc[1][0]
        if int(sub[0]) == cdr_fast.NAME:
            _check_defined(defs, str(sub[1]), seen)
        elif str(sub[1][0]) in ("wstring", "float128"):
            pass


def _support(ch: _Channel, schema: _Schema | None) -> _Support:
    enc = ch.encoding
    if enc == "json":
        return _Support("json")
    if enc == "cdr":
        if schema is None:
            return _Support("none", "CDR messages without a schema cannot be decoded")
        if schema.encoding not in ("ros2msg", "ros2idl"):
            return _Support(
                "none",
                f"CDR messages with schema encoding '{schema.encoding}' (expected ros2msg or "
                "ros2idl) cannot be decoded",
            )
        got = _typestore(schema)
        if isinstance(got, str):
            return _Support("none", got)
        return _Support("cdr", store=got[0], typename=got[1])
    sch = f", schema '{schema.name}' ({schema.encoding})" if schema else ""
    return _Support("none", f"message encoding '{enc}'{sch} is not supported ({SUPPORTED})")


# ----------------------------------------------------------------------------- field listings


def _index_list(n: int) -> list[int]:
    return list(range(n)) if n <= 16 else [*range(8), n - 1]


def _cdr_fields(defs: dict[str, Any], typename: str, prefix: str) -> tuple[list[str], list[str]]:
    """(numeric, string) config paths of a CDR type: fixed arrays as [0]..[k-1] (the first
    eight and the last one when longer than 16), dynamic ones as [0]."""
    numeric: list[str] = []
    strings: list[str] = []

    def desc(d: Any, path: str, depth: int) -> None:
        if len(numeric) > 4 * FIELD_CAP or depth > 12:
            return
        kind = int(d[0])
        if kind == cdr_fast.BASE:
            base = str(d[1][0])
            if base in cdr_fast.SIZES:
                numeric.append(path)
            elif base in ("string", "wstring"):
                strings.append(path)
            return
        if kind == cdr_fast.NAME:
            struct_(str(d[1]), path, depth + 1)
            return
        sub, n = d[1]
        for i in _index_list(int(n)) if kind == cdr_fast.ARRAY else [0]:
            desc(sub, f"{path}[{i}]", depth + 1)

    def struct_(name: str, path: str, depth: int) -> None:
        for fname, fdesc in defs.get(name, ((), []))[1]:
            desc(fdesc, f"{path}.{fname}", depth)

    struct_(typename, prefix, 0)
    return numeric, strings


def _json_fields(msg: Any, prefix: str) -> tuple[list[str], list[str]]:
    numeric: list[str] = []
    strings: list[str] = []

    def walk(v: Any, path: str, depth: int) -> None:
        if len(numeric) > 4 * FIELD_CAP or depth > 12:
            return
        if isinstance(v, bool | int | float):
            numeric.append(path)
        elif isinstance(v, str):
            strings.append(path)
        elif isinstance(v, dict):
            for k, x in v.items():
                if isinstance(k, str) and re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", k):
                    walk(x, f"{path}.{k}", depth + 1)
        elif isinstance(v, list):
            for i in _index_list(len(v)):
                walk(v[i], f"{path}[{i}]", depth + 1)

    if isinstance(msg, dict):
        for k, x in msg.items():
            if isinstance(k, str) and re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", k):
                walk(x, f"{prefix}.{k}", 1)
    return numeric, strings


def _listing(paths: Sequence[str]) -> str:
    if not paths:
        return "(none)"
    shown = ", ".join(paths[:MAX_LISTED])
    return shown + (f", … ({len(paths) - MAX_LISTED} more)" if len(paths) > MAX_LISTED else "")


def _fmt(fields: Sequence[str | int]) -> str:
    out = ""
    for f in fields:
        out += f"[{f}]" if isinstance(f, int) else (f".{f}" if out else f)
    return out


# ----------------------------------------------------------------------------- what to extract


@dataclass(frozen=True)
class _Want:
    """One field of a message to extract: kind 'num' (→ float64), 'label' (→ str) or 'time'
    (a Time-like struct or a number of seconds → int64 ns)."""

    fields: tuple[str | int, ...]
    kind: str


_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _time_fields(req: SignalRequest) -> tuple[str | int, ...] | None:
    """None for log time; else the field path of the time source (relative to the message)."""
    text = req.time.strip()
    if text in ("", "log"):
        return None
    if text == "header":
        return ("header", "stamp")
    if text.startswith(req.path.topic + "."):
        text = text[len(req.path.topic) + 1 :]
    out: list[str | int] = []
    for part in text.split("."):
        m = _PART.match(part)
        if not m:
            raise LogError(
                f"time source '{req.time}' of '{req.name}' is not 'log', 'header' or a field "
                "path such as 'header.stamp' or 't'"
            )
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(out)


def _value_want(req: SignalRequest) -> _Want:
    return _Want(req.path.fields, "label" if req.kind == "label" else "num")


# ----------------------------------------------------------------------------- CDR decoding


@dataclass(frozen=True)
class _Plan:
    """A want resolved against a CDR type: attribute names / indices and the leaf kind."""

    want: _Want
    steps: tuple[str | int, ...]  # rosbags attribute names (normalized) and indices
    leaf: str  # "num", "str", "time_struct", "time_num"
    base: str = ""
    sec: str = ""
    nsec: str = ""


def _fields_of(defs: dict[str, Any], name: str) -> dict[str, Any]:
    return {str(f): d for f, d in defs[name][1]}


def _resolve_cdr(
    sup: _Support, want: _Want, topic: str, where: str, time_source: str = ""
) -> _Plan:
    from rosbags.typesys.base import normalize_fieldname

    defs = sup.defs
    numeric, _ = _cdr_fields(defs, sup.typename, topic)
    label = _fmt(want.fields)
    what = f"time field '{label}'" if want.kind == "time" else f"field '{label}'"
    if (
        want.kind == "time"
        and time_source == "header"
        and "header" not in _fields_of(defs, sup.typename)
    ):
        raise LogError(
            f"{where}: {topic} ({sup.typename}) has no header, so time = 'header' cannot be "
            "used; use time = 'log' or a time field of the message"
        )
    cur: Any = (cdr_fast.NAME, sup.typename)
    steps: list[str | int] = []
    done: list[str | int] = []
    for f in want.fields:
        kind = int(cur[0])
        if isinstance(f, str):
            if kind != cdr_fast.NAME:
                raise LogError(
                    f"{where}: {topic}: '{_fmt(done)}' is not a message, it has no field '{f}'"
                )
            fields = _fields_of(defs, str(cur[1]))
            if f not in fields:
                here = f"{topic}.{_fmt(done)}" if done else topic
                sub_numeric = [p for p in numeric if p.startswith(here + ".")] or numeric
                raise LogError(
                    f"{where}: {topic} has no {what}; "
                    f"the numeric fields of {here} ({cur[1]}): {_listing(sub_numeric)}"
                )
            cur = fields[f]
            steps.append(normalize_fieldname(f))
        else:
            if kind not in (cdr_fast.ARRAY, cdr_fast.SEQUENCE):
                raise LogError(f"{where}: {topic}.{_fmt(done)} is not an array, it has no [{f}]")
            if kind == cdr_fast.ARRAY and f >= int(cur[1][1]):
                raise LogError(f"{where}: {topic}.{_fmt(done)} has {cur[1][1]} elements, no [{f}]")
            cur = cur[1][0]
            steps.append(f)
        done.append(f)
    kind = int(cur[0])
    full = f"{topic}.{label}"
    if want.kind == "time":
        if kind == cdr_fast.NAME:
            sub = _fields_of(defs, str(cur[1]))
            sec = next((k for k in ("sec", "secs") if k in sub), "")
            nsec = next((k for k in ("nanosec", "nsec", "nsecs") if k in sub), "")
            if sec and nsec:
                return _Plan(want, tuple(steps), "time_struct", sec=sec, nsec=nsec)
        if kind == cdr_fast.BASE and str(cur[1][0]) in cdr_fast.SIZES:
            return _Plan(want, tuple(steps), "time_num", base=str(cur[1][0]))
        raise LogError(
            f"{where}: time field {full} is not a time (a builtin_interfaces/Time-like "
            "message with sec and nanosec, or a number of seconds)"
        )
    if kind == cdr_fast.BASE:
        base = str(cur[1][0])
        if base in cdr_fast.SIZES:
            return _Plan(want, tuple(steps), "num", base=base)
        if base == "string":
            if want.kind == "label":
                return _Plan(want, tuple(steps), "str")
            raise LogError(f"{where}: field {label} of {topic} is a string, not numeric")
        raise LogError(f"{where}: field {label} of {topic} has type {base}, not supported")
    if kind == cdr_fast.NAME:
        sub_numeric = [p for p in numeric if p.startswith(full + ".")]
        raise LogError(
            f"{where}: field {label} of {topic} is a message ({cur[1]}), not numeric; "
            f"its numeric fields: {_listing(sub_numeric)}"
        )
    raise LogError(f"{where}: field {label} of {topic} is an array: add an index, e.g. {full}[0]")


def _to_ns_seconds(x: F64, what: str = "a time field") -> I64:
    """Seconds (float) → int64 ns; values beyond ±9.2e9 s do not fit (ns or µs counts?)."""
    if x.size and not bool(np.all(np.abs(x) < 9.2e9)):
        bad = x[~(np.abs(x) < 9.2e9)][0]
        raise LogError(
            f"{what} holds {bad:.6g}, not a number of seconds (nanoseconds or microseconds?): "
            "use a Time field (sec, nanosec) or time = 'log'"
        )
    return np.asarray(np.round(x * 1e9), dtype=np.float64).astype(np.int64)


class _Out:
    """Per-want extracted parts of one channel (numeric float64, str, or int64 ns)."""

    def __init__(self, wants: Sequence[_Want]) -> None:
        self.parts: dict[_Want, list[np.ndarray]] = {w: [] for w in wants}
        self.logt: list[I64] = []
        self.count = 0
        self.nan_missing: dict[_Want, int] = {}

    def result(self, want: _Want) -> np.ndarray:
        parts = self.parts[want]
        if want.kind == "label":
            return np.concatenate(parts) if parts else np.zeros(0, np.str_)
        dt = np.int64 if want.kind == "time" else np.float64
        return np.concatenate(parts).astype(dt) if parts else np.zeros(0, dt)

    def log_times(self) -> I64:
        return np.concatenate(self.logt) if self.logt else np.zeros(0, np.int64)


@dataclass(frozen=True)
class _Fixed:
    """A fixed CDR layout compiled for the plans of a channel: the byte ranges every payload
    must repeat (header, length prefixes) and the field ranges to copy."""

    layout: cdr_fast.Layout
    check_off: I64
    check_len: I64
    expect: U8
    field_off: I64
    field_size: I64
    width: int
    cols: list[list[tuple[int, cdr_fast.Prim | cdr_fast.Str]]]


def _py(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


class _CdrChannel:
    """Decodes the wants of one CDR channel, fast (fixed layout) or with rosbags."""

    def __init__(
        self,
        where: str,
        topic: str,
        sup: _Support,
        wants: Sequence[_Want],
        time_sources: dict[_Want, str],
    ) -> None:
        self.where, self.topic, self.sup = where, topic, sup
        self.store = sup.store
        self.defs = sup.defs
        self.plans = [_resolve_cdr(sup, w, topic, where, time_sources.get(w, "")) for w in wants]
        self.out = _Out(wants)
        self.fixed: _Fixed | None = None
        self.tries = 0
        self.chunks = 0
        self.fast_msgs = 0
        self.slow_msgs = 0
        self.disagreed = False

    # ------------------------------------------------------------ library path

    def _deserialize(self, payload: bytes | memoryview, k: int) -> Any:
        try:
            return self.store.deserialize_cdr(payload, self.sup.typename)
        except Exception as err:  # rosbags' SerdeError and whatever malformed data provokes
            raise LogError(
                f"{self.where}: message {k} of {self.topic} does not decode as "
                f"{self.sup.typename} ({err})"
            ) from None

    def _pluck(self, msg: Any, plan: _Plan, k: int) -> Any:
        v = msg
        for s in plan.steps:
            if isinstance(s, int):
                try:
                    v = v[s]
                except IndexError:
                    raise LogError(
                        f"{self.where}: {self.topic}.{_fmt(plan.want.fields)}: message {k} has "
                        f"only {len(v)} elements"
                    ) from None
            else:
                v = getattr(v, s)
        if plan.leaf == "time_struct":
            return int(getattr(v, plan.sec)) * 1_000_000_000 + int(getattr(v, plan.nsec))
        return _py(v)

    def _what(self, plan: _Plan) -> str:
        return f"{self.where}: time field {self.topic}.{_fmt(plan.want.fields)}"

    def _finish_values(self, plan: _Plan, vals: list[Any]) -> np.ndarray:
        if plan.leaf == "time_struct":
            return np.array(vals, dtype=np.int64)
        if plan.leaf == "time_num":
            return _to_ns_seconds(np.array(vals, dtype=np.float64), self._what(plan))
        if plan.want.kind == "label":
            return np.array([str(v) for v in vals], dtype=np.str_)
        return np.array(vals, dtype=np.float64)

    def add_payloads(self, payloads: Sequence[bytes | memoryview], logt: I64) -> None:
        vals: list[list[Any]] = [[] for _ in self.plans]
        base = self.out.count
        for k, p in enumerate(payloads):
            msg = self._deserialize(p, base + k)
            for j, plan in enumerate(self.plans):
                vals[j].append(self._pluck(msg, plan, base + k))
        for j, plan in enumerate(self.plans):
            self.out.parts[plan.want].append(self._finish_values(plan, vals[j]))
        self.out.logt.append(np.asarray(logt, np.int64))
        self.out.count += len(payloads)
        self.slow_msgs += len(payloads)

    # ------------------------------------------------------------ fast path

    def _locate(self, plan: _Plan, layout: cdr_fast.Layout) -> Any:
        node: Any = layout.root
        for f in plan.want.fields:
            if isinstance(f, str):
                node = node[f]
            elif isinstance(node, cdr_fast.PrimArray):
                if f >= node.count:
                    raise IndexError(f)
                node = cdr_fast.Prim(node.offset + f * cdr_fast.SIZES[node.base], node.base)
            else:
                node = node[f]  # IndexError when too short
        return node

    def _compile(self, layout: cdr_fast.Layout, ref: bytes) -> _Fixed | None:
        """The byte ranges to verify and to copy for every plan, or None (e.g. a dynamic
        index beyond the arrays of this layout: the library path reports it)."""
        fields: list[tuple[int, int]] = []
        cols: list[list[tuple[int, cdr_fast.Prim | cdr_fast.Str]]] = []

        def add(node: cdr_fast.Prim | cdr_fast.Str) -> tuple[int, cdr_fast.Prim | cdr_fast.Str]:
            size = node.length if isinstance(node, cdr_fast.Str) else cdr_fast.SIZES[node.base]
            col = sum(s for _, s in fields)
            fields.append((node.offset, size))
            return col, node

        try:
            for plan in self.plans:
                node = self._locate(plan, layout)
                if plan.leaf == "time_struct":
                    cols.append([add(node[plan.sec]), add(node[plan.nsec])])
                elif isinstance(node, cdr_fast.Prim | cdr_fast.Str):
                    cols.append([add(node)])
                else:
                    return None
        except (IndexError, KeyError, TypeError):
            return None
        checks = [(0, 2)] + [(off, 4) for off, _ in layout.prefixes]
        expect = b"".join(ref[o : o + n] for o, n in checks)
        return _Fixed(
            layout=layout,
            check_off=np.array([o for o, _ in checks], np.int64),
            check_len=np.array([n for _, n in checks], np.int64),
            expect=np.frombuffer(expect, np.uint8),
            field_off=np.array([o for o, _ in fields], np.int64),
            field_size=np.array([n for _, n in fields], np.int64),
            width=sum(n for _, n in fields),
            cols=cols,
        )

    def _extract(self, fx: _Fixed, buf: U8, starts: I64, lengths: I64) -> list[np.ndarray] | None:
        ok, flat = cdr_fast.extract_fixed(
            buf,
            starts,
            lengths,
            fx.layout.size,
            fx.check_off,
            fx.check_len,
            fx.expect,
            fx.field_off,
            fx.field_size,
        )
        if not ok:
            return None
        try:
            return self._columns(fx, flat, int(starts.size))
        except UnicodeDecodeError:
            return None  # not UTF-8: the library path reports it

    def _columns(self, fx: _Fixed, flat: U8, k: int) -> list[np.ndarray]:
        mat = flat.reshape(k, fx.width) if fx.width else flat.reshape(k, 0)
        little = fx.layout.little

        def column(col: int, node: cdr_fast.Prim | cdr_fast.Str) -> np.ndarray:
            if isinstance(node, cdr_fast.Str):
                if node.length == 0:
                    return np.full(k, "", dtype=np.str_)
                raw = np.ascontiguousarray(mat[:, col : col + node.length])
                text: STR = np.char.decode(raw.view(f"S{node.length}").reshape(k), "utf-8")
                return text
            size = cdr_fast.SIZES[node.base]
            part = mat if size == fx.width else np.ascontiguousarray(mat[:, col : col + size])
            if node.base == "bool":
                flags: npt.NDArray[np.bool_] = part.reshape(k) != 0
                return flags
            return part.view(cdr_fast.dtype_of(node.base, little)).reshape(k)

        out: list[np.ndarray] = []
        for plan, cols in zip(self.plans, fx.cols, strict=True):
            arrs = [column(c, n) for c, n in cols]
            if plan.leaf == "time_struct":
                sec, nsec = arrs
                out.append(sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64))
            elif plan.leaf == "str":
                out.append(arrs[0])
            elif plan.leaf == "time_num":
                out.append(_to_ns_seconds(arrs[0].astype(np.float64), self._what(plan)))
            elif plan.want.kind == "label":
                out.append(np.array([str(v) for v in arrs[0].tolist()], dtype=np.str_))
            else:
                out.append(arrs[0].astype(np.float64, copy=False))
        return out

    def add_sel(
        self, buf: U8, raw: bytes | memoryview, starts: I64, lengths: I64, logt: I64
    ) -> None:
        """Messages at buf[starts[i] : starts[i] + lengths[i]] with log times `logt`."""
        if starts.size == 0:
            return
        got = None
        fresh = False
        if self.fixed is not None:
            got = self._extract(self.fixed, buf, starts, lengths)
        if got is None and self.tries < MAX_RELAYOUTS:
            # a new layout (e.g. another frame_id length in this chunk): try it
            ref = bytes(raw[int(starts[0]) : int(starts[0] + lengths[0])])
            layout = cdr_fast.cdr_layout(self.defs, self.sup.typename, ref)
            fx = self._compile(layout, ref) if layout is not None else None
            if fx is not None:
                got = self._extract(fx, buf, starts, lengths)
                if got is not None:
                    self.fixed, fresh = fx, True
            self.tries = 0 if got is not None else self.tries + 1
        if got is not None:
            self.chunks += 1
            n = int(starts.size)
            picks = (
                sorted({0, n // 2, n - 1}) if fresh else [n // 2] if self.chunks % 16 == 0 else []
            )
            if all(self._agrees(got, raw, starts, lengths, k) for k in picks):
                for plan, arr in zip(self.plans, got, strict=True):
                    self.out.parts[plan.want].append(arr)
                self.out.logt.append(logt)
                self.out.count += n
                self.fast_msgs += n
                return
            self.disagreed = True
            self.fixed, self.tries = None, MAX_RELAYOUTS  # never again for this channel
        payloads = [raw[s : s + n] for s, n in zip(starts.tolist(), lengths.tolist(), strict=True)]
        self.add_payloads(payloads, logt)

    def add_run(self, run: _Run, sel: npt.NDArray[np.bool_]) -> None:
        self.add_sel(run.buf, run.raw, run.start[sel], run.length[sel], run.logt[sel])

    def _agrees(
        self, got: list[np.ndarray], raw: bytes | memoryview, starts: I64, lengths: I64, k: int
    ) -> bool:
        s, ln = int(starts[k]), int(lengths[k])
        msg = self._deserialize(raw[s : s + ln], self.out.count + k)
        for plan, arr in zip(self.plans, got, strict=True):
            ref = self._finish_values(plan, [self._pluck(msg, plan, self.out.count + k)])
            if not np.array_equal(ref, arr[k : k + 1], equal_nan=ref.dtype.kind == "f"):
                return False
        return True

    def notes(self) -> list[str]:
        out = []
        if self.slow_msgs and self.fast_msgs:
            out.append(
                f"{self.topic}: {self.slow_msgs} of {self.out.count} messages decoded by rosbags "
                "(their layout differs from the rest)"
            )
        if self.disagreed:
            out.append(f"{self.topic}: the fast decoder disagreed with rosbags; rosbags used")
        return out


# ----------------------------------------------------------------------------- JSON decoding


_MISSING = object()


class _JsonChannel:
    def __init__(
        self, where: str, topic: str, wants: Sequence[_Want], time_sources: dict[_Want, str]
    ) -> None:
        self.where, self.topic = where, topic
        self.wants = list(wants)
        self.time_sources = time_sources
        self.out = _Out(wants)
        self.checked = False

    def _loads(self, payloads: Sequence[bytes | memoryview]) -> list[Any]:
        try:
            msgs = json.loads(b"[" + b",".join(bytes(p) for p in payloads) + b"]")
            if isinstance(msgs, list) and len(msgs) == len(payloads):
                return msgs
        except (ValueError, UnicodeDecodeError):
            pass
        out = []
        for k, p in enumerate(payloads):
            try:
                out.append(json.loads(bytes(p)))
            except (ValueError, UnicodeDecodeError) as err:
                raise LogError(
                    f"{self.where}: message {self.out.count + k} of {self.topic} is not valid "
                    f"JSON ({err})"
                ) from None
        return out

    @staticmethod
    def _get(msg: Any, fields: Sequence[str | int]) -> Any:
        v = msg
        for f in fields:
            if isinstance(f, str):
                if not isinstance(v, dict) or f not in v:
                    return _MISSING
                v = v[f]
            else:
                if not isinstance(v, list) or f >= len(v):
                    return _MISSING
                v = v[f]
        return v

    def _check(self, first: Any) -> None:
        numeric, _ = _json_fields(first, self.topic)
        for w in self.wants:
            label = _fmt(w.fields)
            v = self._get(first, w.fields)
            if v is _MISSING:
                if w.kind == "time" and self.time_sources.get(w) == "header":
                    raise LogError(
                        f"{self.where}: {self.topic} has no header (its first message has no "
                        "header.stamp), so time = 'header' cannot be used; use time = 'log' or "
                        "a time field"
                    )
                what = "time field" if w.kind == "time" else "field"
                raise LogError(
                    f"{self.where}: {self.topic} has no {what} '{label}' (JSON); the numeric "
                    f"fields of its first message: {_listing(numeric)}"
                )
            if w.kind == "num" and isinstance(v, str):
                raise LogError(
                    f"{self.where}: field {label} of {self.topic} is a string, not numeric"
                )
            if w.kind in ("num", "label") and isinstance(v, dict | list):
                kind = "an object" if isinstance(v, dict) else "an array"
                raise LogError(
                    f"{self.where}: field {label} of {self.topic} is {kind}, not "
                    + ("numeric" if w.kind == "num" else "a string")
                )
            if w.kind == "time" and self._time(v) is None:
                raise LogError(
                    f"{self.where}: time field {self.topic}.{label} is not a time ({{sec, "
                    "nanosec}} or a number of seconds)"
                )

    @staticmethod
    def _time(v: Any) -> int | float | None:
        if isinstance(v, dict):
            sec = next((v[k] for k in ("sec", "secs") if k in v), None)
            nsec = next((v[k] for k in ("nanosec", "nsec", "nsecs") if k in v), None)
            if isinstance(sec, int) and isinstance(nsec, int):
                return sec * 1_000_000_000 + nsec
            return None
        if isinstance(v, bool) or not isinstance(v, int | float):
            return None
        return float(v)

    def add_payloads(self, payloads: Sequence[bytes | memoryview], logt: I64) -> None:
        msgs = self._loads(payloads)
        if not msgs:
            return
        if not self.checked:
            self._check(msgs[0])
            self.checked = True
        base = self.out.count
        for w in self.wants:
            vals = [self._get(m, w.fields) for m in msgs]
            if w.kind == "time":
                ints: list[int] = []
                for k, v in enumerate(vals):
                    t = self._time(v) if v is not _MISSING else None
                    if t is None:
                        raise LogError(
                            f"{self.where}: message {base + k} of {self.topic} has no usable time "
                            f"field '{_fmt(w.fields)}'"
                        )
                    what = f"{self.where}: time field {self.topic}.{_fmt(w.fields)}"
                    ints.append(int(t) if isinstance(t, int) else _seconds_ns(t, what))
                self.out.parts[w].append(np.array(ints, dtype=np.int64))
            elif w.kind == "label":
                missing = sum(v is _MISSING or v is None for v in vals)
                if missing:
                    self.out.nan_missing[w] = self.out.nan_missing.get(w, 0) + missing
                self.out.parts[w].append(
                    np.array(
                        ["" if v is _MISSING or v is None else str(v) for v in vals], dtype=np.str_
                    )
                )
            else:
                nums: list[float] = []
                for k, v in enumerate(vals):
                    if v is _MISSING or v is None:
                        nums.append(math.nan)
                        self.out.nan_missing[w] = self.out.nan_missing.get(w, 0) + 1
                    elif isinstance(v, bool | int | float):
                        nums.append(float(v))
                    else:
                        raise LogError(
                            f"{self.where}: field {_fmt(w.fields)} of {self.topic} is "
                            f"{type(v).__name__} in message {base + k}, not numeric"
                        )
                self.out.parts[w].append(np.array(nums, dtype=np.float64))
        self.out.logt.append(np.asarray(logt, np.int64))
        self.out.count += len(msgs)

    def add_sel(
        self, buf: U8, raw: bytes | memoryview, starts: I64, lengths: I64, logt: I64
    ) -> None:
        if starts.size == 0:
            return
        payloads = [raw[s : s + n] for s, n in zip(starts.tolist(), lengths.tolist(), strict=True)]
        self.add_payloads(payloads, logt)

    def add_run(self, run: _Run, sel: npt.NDArray[np.bool_]) -> None:
        self.add_sel(run.buf, run.raw, run.start[sel], run.length[sel], run.logt[sel])

    def notes(self) -> list[str]:
        return [
            f"{self.topic}.{_fmt(w.fields)}: missing or null in {n} messages (NaN / empty label)"
            for w, n in self.out.nan_missing.items()
        ]


def _seconds_ns(t: float, what: str) -> int:
    return int(_to_ns_seconds(np.array([t], dtype=np.float64), what)[0])


# ----------------------------------------------------------------------------- reading


_Decoder = _CdrChannel | _JsonChannel


@dataclass
class _TopicGroup:
    topic: str
    requests: list[SignalRequest]
    wants: list[_Want]
    time_sources: dict[_Want, str]
    channels: list[tuple[int, _Decoder]] = field(default_factory=list)  # (file number, decoder)


def _groups(requests: Sequence[SignalRequest]) -> dict[str, _TopicGroup]:
    groups: dict[str, _TopicGroup] = {}
    for req in requests:
        g = groups.setdefault(req.path.topic, _TopicGroup(req.path.topic, [], [], {}))
        g.requests.append(req)
        if _value_want(req) not in g.wants:
            g.wants.append(_value_want(req))
        tf = _time_fields(req)
        if tf is not None:
            w = _Want(tf, "time")
            if w not in g.wants:
                g.wants.append(w)
            g.time_sources[w] = "header" if req.time.strip() == "header" else "field"
    return groups


class _Reader:
    """Routes the messages of the requested topics of one file to their channel decoders."""

    def __init__(self, f: _McapFile, number: int, groups: dict[str, _TopicGroup]) -> None:
        self.f, self.number, self.groups = f, number, groups
        self.decoders: dict[int, _Decoder | None] = {}
        self.messages = 0

    def decoder(self, cid: int) -> _Decoder | None:
        if cid in self.decoders:
            return self.decoders[cid]
        ch = self.f.channels.get(cid)
        dec: _Decoder | None = None
        if ch is not None and ch.topic in self.groups:
            g = self.groups[ch.topic]
            schema = self.f.schemas.get(ch.schema_id) if ch.schema_id else None
            sup = _support(ch, schema)
            if sup.kind == "none":
                raise LogError(f"{self.f.where}: topic {ch.topic}: {sup.reason}")
            if sup.kind == "cdr":
                dec = _CdrChannel(self.f.where, ch.topic, sup, g.wants, g.time_sources)
            else:
                dec = _JsonChannel(self.f.where, ch.topic, g.wants, g.time_sources)
            g.channels.append((self.number, dec))
        if ch is not None:
            self.decoders[cid] = dec
        return dec

    def on_run(self, run: _Run) -> None:
        self.messages += int(run.chan.size)
        if run.chan.size == 0:
            return
        for cid in np.flatnonzero(np.bincount(run.chan)).tolist():
            dec = self.decoder(int(cid))
            if dec is not None:
                dec.add_run(run, run.chan == cid)
            elif int(cid) not in self.f.channels:
                raise _CorruptError(f"a message refers to channel {cid}, which is never defined")


def _read_fast(f: _McapFile, reader: _Reader) -> None:
    if f.indexed:
        ids = sorted(cid for cid, ch in f.channels.items() if ch.topic in reader.groups)
        decs = [reader.decoder(cid) for cid in ids]  # validates the requests first
        slots = {cid: k for k, cid in enumerate(ids)}

        def on_chunk(sel: _Selected) -> None:
            for k, dec in enumerate(decs):
                a, b = int(sel.bounds[k]), int(sel.bounds[k + 1])
                if dec is not None and b > a:
                    dec.add_sel(sel.buf, sel.raw, sel.start[a:b], sel.length[a:b], sel.logt[a:b])

        if slots:
            f.read_indexed(slots, on_chunk)
        reader.messages = (
            f.stats.message_count if f.stats else sum(d.out.count for d in decs if d is not None)
        )
    else:
        f.scan(reader.on_run)


def _read_library(f: _McapFile, reader: _Reader) -> None:
    """The reference path: mcap's iter_messages, payloads decoded by rosbags / json."""
    from mcap.reader import make_reader

    pending: dict[int, tuple[list[bytes], list[int]]] = {}

    def flush(cid: int) -> None:
        payloads, times = pending.pop(cid)
        dec = reader.decoder(cid)
        if dec is not None and payloads:
            dec.add_payloads(payloads, np.array(times, dtype=np.int64))

    try:
        with f.path.open("rb") as fh:
            mr = make_reader(fh)
            topics = list(reader.groups)
            summary = mr.get_summary()
            if summary is not None:
                for ch in summary.channels.values():
                    f.channels.setdefault(
                        ch.id, _Channel(ch.id, ch.schema_id, ch.topic, ch.message_encoding)
                    )
                for s in summary.schemas.values():
                    f.schemas.setdefault(s.id, _Schema(s.id, s.name, s.encoding, s.data))
            for schema, ch, msg in mr.iter_messages(topics=topics, log_time_order=False):
                reader.messages += 1
                if ch.id not in f.channels:
                    f.channels[ch.id] = _Channel(ch.id, ch.schema_id, ch.topic, ch.message_encoding)
                if schema is not None and schema.id not in f.schemas:
                    f.schemas[schema.id] = _Schema(
                        schema.id, schema.name, schema.encoding, schema.data
                    )
                if reader.decoder(ch.id) is None:
                    continue
                entry = pending.setdefault(ch.id, ([], []))
                entry[0].append(msg.data)
                entry[1].append(msg.log_time)
                if len(entry[0]) >= 50_000:
                    flush(ch.id)
            for cid in list(pending):
                flush(cid)
            for cid, known in f.channels.items():
                if known.topic in reader.groups:
                    reader.decoder(cid)
    except LogError:
        raise
    except Exception as err:  # the library's errors: McapError, ZstdError, struct.error, ...
        raise LogError(f"{f.where}: corrupt MCAP ({type(err).__name__}: {err})") from None


def _backward_jumps(stamps: I64) -> int:
    return int(np.count_nonzero(np.diff(stamps) < 0)) if stamps.size > 1 else 0


def read_mcap(
    paths: list[Path], requests: list[SignalRequest], fast: bool = True
) -> dict[str, Series]:
    """The requested signals from one MCAP file or a split log (several files, concatenated);
    every series sorted by its time (stable: equal stamps keep log order).

    `fast=False` reads through the mcap library and decodes every message with rosbags / json
    (slow; the reference the fast path is tested against)."""
    if not paths:
        raise LogError("no MCAP file given")
    where = str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} more files)"
    groups = _groups(requests)
    files: list[_McapFile] = []
    try:
        for p in paths:
            files.append(_McapFile(p))
        if all(f.indexed for f in files):
            topics = {ch.topic for f in files for ch in f.channels.values()}
            _check_topics(files, groups, topics, where)
        total = 0
        for number, f in enumerate(files):
            reader = _Reader(f, number, groups)
            try:
                (_read_fast if fast else _read_library)(f, reader)
            except _CorruptError as err:
                raise LogError(f"{f.where}: corrupt MCAP: {err}") from None
            total += reader.messages
        if total == 0:
            raise LogError(f"{where}: the log holds no messages{_channel_list(files)}")
        _check_topics(files, groups, {ch.topic for f in files for ch in f.channels.values()}, where)
        return _assemble(groups, where)
    finally:
        for f in files:
            f.close()


def _channel_list(files: Sequence[_McapFile]) -> str:
    topics = sorted({ch.topic for f in files for ch in f.channels.values()})
    return f" (channels: {', '.join(topics)})" if topics else " and no channels"


def _check_topics(
    files: Sequence[_McapFile], groups: dict[str, _TopicGroup], topics: set[str], where: str
) -> None:
    missing = [t for t in groups if t not in topics]
    if missing:
        types = {}
        for f in files:
            for ch in f.channels.values():
                s = f.schemas.get(ch.schema_id)
                types[ch.topic] = s.name if s else ch.encoding
        listing = _listing([f"{t} [{types[t]}]" for t in sorted(types)])
        raise LogError(f"{where}: no topic '{missing[0]}'; the topics are: {listing}")


def _assemble(groups: dict[str, _TopicGroup], where: str) -> dict[str, Series]:
    out: dict[str, Series] = {}
    for g in groups.values():
        count = sum(dec.out.count for _, dec in g.channels)
        if count == 0:
            raise LogError(f"{where}: topic {g.topic} has no messages")
        notes = [n for _, dec in g.channels for n in dec.notes()]
        for req in g.requests:
            tf = _time_fields(req)
            vw = _value_want(req)
            # file order, then channel order within a file; each channel in log order
            decs = [d for _, d in sorted(g.channels, key=lambda nd: nd[0])]
            stamps_parts = [
                d.out.log_times() if tf is None else d.out.result(_Want(tf, "time")) for d in decs
            ]
            back = sum(_backward_jumps(st) for st in stamps_parts)
            stamps = np.concatenate(stamps_parts).astype(np.int64)
            vals = np.concatenate([d.out.result(vw) for d in decs])
            if stamps.size > 1 and bool(np.any(np.diff(stamps) < 0)):
                order = np.argsort(stamps, kind="stable")
                stamps, vals = stamps[order], vals[order]
            series_notes = list(notes)
            if back:
                series_notes.append(
                    f"{g.topic}: the time goes backwards {back} times in log order (concatenated "
                    "runs or restarts?): the samples were sorted by time"
                )
            dup = int(np.count_nonzero(np.diff(stamps) == 0)) if stamps.size > 1 else 0
            if dup:
                series_notes.append(
                    f"{g.topic}: {dup} messages repeat an earlier time stamp (kept)"
                )
            if req.kind == "label":
                out[req.name] = Series(
                    topic=g.topic,
                    path=str(req.path),
                    stamps_ns=stamps,
                    values=np.zeros(0, np.float64),
                    labels=vals.astype(np.str_),
                    notes=series_notes,
                )
            else:
                out[req.name] = Series(
                    topic=g.topic,
                    path=str(req.path),
                    stamps_ns=stamps,
                    values=vals.astype(np.float64, copy=False),
                    notes=series_notes,
                )
    return out


# ----------------------------------------------------------------------------- inspecting


@dataclass
class _ChanStat:
    count: int = 0
    start: int | None = None
    end: int | None = None
    rate: float | None = None
    jitter: float | None = None
    notes: list[str] = field(default_factory=list)
    times: list[I64] = field(default_factory=list)
    first: bytes | None = None


def _rate_from(times_in_order: Sequence[I64], stat: _ChanStat, exact: bool) -> None:
    """Rate / jitter from consecutive times (each array: one contiguous stretch in file order).
    Without backward jumps this is `rate_and_jitter`; jumps (restarts) are left out."""
    if exact and len(times_in_order) > 0:
        allt = np.concatenate(list(times_in_order))
        back = int(np.count_nonzero(np.diff(allt) < 0)) if allt.size > 1 else 0
        if back == 0:
            stat.rate, stat.jitter = rate_and_jitter(allt)
            return
        stat.notes.append(
            f"log time goes backwards {back} times (concatenated runs?); rate from the forward "
            "intervals"
        )
        parts = [allt]
    else:
        parts = list(times_in_order)
    dts = [np.diff(t) for t in parts if t.size > 1]
    if not dts:
        return
    dt = np.concatenate(dts).astype(np.float64)
    dt = dt[dt >= 0]
    if dt.size == 0:
        return
    med = float(np.median(dt))
    if med > 0:
        stat.rate, stat.jitter = 1e9 / med, float(np.std(dt) / med)


def _inspect_scan(f: _McapFile) -> dict[int, _ChanStat]:
    stats: dict[int, _ChanStat] = {}

    def on_run(run: _Run) -> None:
        if run.chan.size == 0:
            return
        for cid in np.flatnonzero(np.bincount(run.chan)).tolist():
            sel = run.chan == cid
            st = stats.setdefault(int(cid), _ChanStat())
            st.count += int(np.count_nonzero(sel))
            st.times.append(run.logt[sel])
            if st.first is None:
                k = int(np.flatnonzero(sel)[0])
                s, n = int(run.start[k]), int(run.length[k])
                st.first = bytes(run.raw[s : s + n])

    f.scan(on_run)
    for st in stats.values():
        allt = np.concatenate(st.times)
        st.start, st.end = int(allt.min()), int(allt.max())
        _rate_from(st.times, st, exact=True)
        st.times = []
    return stats


def _inspect_indexed(f: _McapFile, details: dict[str, object]) -> dict[int, _ChanStat]:
    stats: dict[int, _ChanStat] = {}
    table = f.chunk_table
    if f.map_chan.size == 0:
        usize = int(table[:, 6].sum())
        if usize <= SCAN_LIMIT:
            details["timing"] = "no message indexes: all chunks scanned"
            return _inspect_scan(f)
        details["timing"] = "no message indexes: rates estimated from counts and chunk times"
    counts = dict(f.stats.counts) if f.stats else {}
    sampled_total = 0
    chunk_total = 0
    for cid in f.channels:
        rows = np.flatnonzero(f.map_chan == cid)
        st = stats.setdefault(cid, _ChanStat())
        if rows.size == 0:
            st.count = counts.get(cid, 0)
            if st.count and f.stats:
                st.start, st.end = f.stats.start, f.stats.end
                if st.count > 1 and f.stats.end > f.stats.start:
                    st.rate = (st.count - 1) * 1e9 / (f.stats.end - f.stats.start)
                st.notes.append("no message index: rate = count / log duration")
            continue
        chunks = f.map_chunk[rows]
        offs = f.map_off[rows]
        order = np.argsort(table[chunks, 2], kind="stable")  # file order
        chunks, offs = chunks[order], offs[order]
        cache: dict[int, I64 | None] = {}

        def times(
            j: int,
            cid: int = cid,
            chunks: I64 = chunks,
            offs: I64 = offs,
            cache: dict[int, I64 | None] = cache,
        ) -> I64 | None:
            if j not in cache:
                got = f.message_index(int(offs[j]), cid)
                cache[j] = None if got is None else got[0]
            return cache[j]

        if cid not in counts:
            total = 0
            for j in range(chunks.size):
                head = f._read(int(offs[j]) + 11, 4)
                total += struct.unpack("<I", head)[0] // 16
            counts[cid] = total
        st.count = counts.get(cid, 0)
        # rate / jitter: evenly spread chunks, up to MI_SAMPLE_RECORDS times
        pick = np.unique(
            np.linspace(0, chunks.size - 1, min(chunks.size, MI_SAMPLE_CHUNKS)).round()
        )
        got_parts: list[I64] = []
        n_times = 0
        for j in pick.astype(int).tolist():
            t = times(j)
            if t is None:
                continue
            got_parts.append(t)
            n_times += t.size
            if n_times >= MI_SAMPLE_RECORDS:
                break
        exact = len(got_parts) == chunks.size
        sampled_total += len(got_parts)
        chunk_total += int(chunks.size)
        _rate_from(got_parts, st, exact=exact)
        # exact start / end: chunks by start (end) time until none can hold an earlier (later) one
        cstart, cend = table[chunks, 0], table[chunks, 1]
        best_s: int | None = None
        by_start = np.argsort(cstart, kind="stable").tolist()
        for j in by_start[:MI_BOUND_READS]:
            if best_s is not None and cstart[j] >= best_s:
                break
            t = times(j)
            if t is not None and t.size:
                best_s = int(t.min()) if best_s is None else min(best_s, int(t.min()))
        best_e: int | None = None
        by_end = np.argsort(-cend, kind="stable").tolist()
        for j in by_end[:MI_BOUND_READS]:
            if best_e is not None and cend[j] <= best_e:
                break
            t = times(j)
            if t is not None and t.size:
                best_e = int(t.max()) if best_e is None else max(best_e, int(t.max()))
        st.start, st.end = best_s, best_e
        back_parts = [t for t in got_parts if t.size > 1]
        if not exact and any(np.any(np.diff(t) < 0) for t in back_parts):
            st.notes.append("log time goes backwards within chunks (concatenated runs?)")
    if chunk_total:
        details.setdefault(
            "timing",
            f"rates from the message indexes of {sampled_total} of {chunk_total} "
            "(channel, chunk) pairs; start / end exact",
        )
    return stats


def _first_json(f: _McapFile, cid: int, cache: dict[int, bytes | memoryview]) -> Any:
    rows = np.flatnonzero(f.map_chan == cid)
    if rows.size == 0:
        return None
    order = np.argsort(f.chunk_table[f.map_chunk[rows], 2], kind="stable")
    j = int(rows[order[0]])
    chunk, off = int(f.map_chunk[j]), int(f.map_off[j])
    got = f.message_index(off, cid)
    if got is None or got[1].size == 0:
        return None
    if chunk not in cache:
        cache[chunk] = f.read_chunk(chunk)
    data = cache[chunk]
    pos = int(got[1][0])
    if pos < 0 or pos + 31 > len(data) or data[pos] != OP_MESSAGE:
        return None
    ln = struct.unpack_from("<Q", data, pos + 1)[0]
    try:
        return json.loads(bytes(data[pos + 31 : pos + 9 + ln]))
    except (ValueError, UnicodeDecodeError):
        return None


def inspect_mcap(path: Path) -> LogInfo:
    """Topics (type, count, start / end, rate, jitter, numeric field paths) of one MCAP file.
    Indexed files: the summary and a bounded number of message index records only."""
    f = _McapFile(path)
    try:
        return _inspect(f, path)
    except _CorruptError as err:
        raise LogError(f"{path}: corrupt MCAP: {err}") from None
    finally:
        f.close()


def _inspect(f: _McapFile, path: Path) -> LogInfo:
    details: dict[str, object] = {"profile": f.profile, "library": f.library}
    stats = _inspect_indexed(f, details) if f.indexed else _inspect_scan(f)
    if f.indexed:
        comps = sorted({c or "none" for c in f.chunk_comp})
        n_chunks = int(f.chunk_table.shape[0])
    else:  # scanned: what the scan met
        comps, n_chunks = sorted(f.seen_compressions), f.seen_chunks
    total = f.stats.message_count if f.indexed and f.stats else sum(s.count for s in stats.values())
    details.update(
        {
            "compression": ", ".join(comps) if comps else "none (unchunked)",
            "chunks": n_chunks,
            "indexed": f.indexed,
            "summary": f.has_summary,
            "messages": total,
            "channels": len(f.channels),
        }
    )
    if total == 0:
        raise LogError(f"{path}: the log holds no messages{_channel_list([f])}")
    topics, notes = _topic_infos(f, stats)
    notes = f.notes + notes
    starts = [t.start_ns for t in topics if t.start_ns is not None]
    ends = [t.end_ns for t in topics if t.end_ns is not None]
    start: int | None
    end: int | None
    if f.stats and f.stats.message_count:
        start, end = f.stats.start, f.stats.end
    else:
        start, end = (min(starts) if starts else None), (max(ends) if ends else None)
    return LogInfo(
        path=str(path),
        format="mcap",
        start_ns=start,
        end_ns=end,
        topics=topics,
        notes=notes,
        details=details,
    )


def _topic_infos(f: _McapFile, stats: dict[int, _ChanStat]) -> tuple[list[TopicInfo], list[str]]:
    by_topic: dict[str, list[int]] = {}
    for cid, ch in sorted(f.channels.items()):
        by_topic.setdefault(ch.topic, []).append(cid)
    chunk_cache: dict[int, bytes | memoryview] = {}
    infos: list[TopicInfo] = []
    notes: list[str] = []
    for topic, cids in by_topic.items():
        types: list[str] = []
        numeric: list[str] = []
        strings: list[str] = []
        tnotes: list[str] = []
        count = 0
        starts, ends = [], []
        best: _ChanStat | None = None
        for cid in cids:
            ch = f.channels[cid]
            schema = f.schemas.get(ch.schema_id) if ch.schema_id else None
            st = stats.get(cid, _ChanStat())
            tname = schema.name if schema and schema.name else f"({ch.encoding}, no schema)"
            if tname not in types:
                types.append(tname)
            count += st.count
            if st.start is not None:
                starts.append(st.start)
            if st.end is not None:
                ends.append(st.end)
            if st.count and (best is None or st.count > best.count):
                best = st
            tnotes += st.notes
            sup = _support(ch, schema)
            if sup.kind == "none":
                tnotes.append(f"skipped: {sup.reason}")
                notes.append(f"{topic}: skipped: {sup.reason}")
                continue
            if sup.kind == "cdr":
                num, strs = _cdr_fields(sup.defs, sup.typename, topic)
            else:
                first: Any = None
                if st.first is not None:
                    with contextlib.suppress(ValueError, UnicodeDecodeError):
                        first = json.loads(st.first)
                elif f.indexed and st.count:
                    first = _first_json(f, cid, chunk_cache)
                num, strs = _json_fields(first, topic) if first is not None else ([], [])
                if first is not None and not isinstance(first, dict):
                    tnotes.append("JSON messages are not objects: no field paths")
            numeric += [p for p in num if p not in numeric]
            strings += [p for p in strs if p not in strings]
        if count == 0:
            tnotes.append("no messages")
        if len(numeric) > FIELD_CAP:
            tnotes.append(f"{len(numeric) - FIELD_CAP} more numeric fields not listed")
            numeric = numeric[:FIELD_CAP]
        if strings:
            more = f", … ({len(strings) - 12} more)" if len(strings) > 12 else ""
            tnotes.append("string fields (labels): " + ", ".join(strings[:12]) + more)
        infos.append(
            TopicInfo(
                name=topic,
                type=" | ".join(types),
                count=count,
                start_ns=min(starts) if starts else None,
                end_ns=max(ends) if ends else None,
                rate_hz=best.rate if best else None,
                jitter=best.jitter if best else None,
                numeric_fields=numeric,
                note="; ".join(dict.fromkeys(tnotes)) or None,
            )
        )
    return infos, notes


__all__ = ["inspect_mcap", "read_mcap"]

"""One MCAP file as a container: schemas, channels, statistics and chunk indexes (parsed by the
`mcap` library), and the payloads of wanted channels as `ros.columns.Block`s.

Indexed files: the chunks holding the wanted channels are read from the offsets of the
summary's chunk indexes, decompressed and CRC-checked by the library (`mcap.stream_reader`'s
helpers; in worker threads: zstandard, lz4 and zlib release the GIL) and their message records
located by a compiled scan (`mcap_scan.select_messages`). Unindexed files are read in file order
by the library's `StreamReader` (chunks handed over whole, then scanned the same way).
`fast=False` lets the `StreamReader` break the chunks up too (the reference path of the tests).
Used for .mcap files and for the mcap storage of ROS 2 bags.
"""

from __future__ import annotations

import io
import os
from collections import deque
from collections.abc import Generator, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from slpv_cli.errors import LogError
from slpv_cli.io.messages import I32, I64, MCAP_MAGIC, read_head
from slpv_cli.io.ros.columns import Block, Container, block_from_payloads, majority_type
from slpv_cli.io.ros.typesys import Topic

OP_SCHEMA, OP_CHANNEL, OP_MESSAGE_INDEX = 3, 4, 7
BATCH = 1 << 16  # unchunked messages per block


class CorruptError(Exception):
    """A malformed record; turned into a LogError naming the file."""


def _magic_message(path: Path, head: bytes) -> str:
    if not head.strip(b" \t\r\n\x00"):
        return f"{path}: the file is empty (only blanks / zero bytes)"
    if head.startswith(b"\x89MCAP0\n"):
        return (
            f"{path}: corrupt MCAP: the magic bytes end in 0A instead of 0D 0A, so the file was "
            "damaged by a line-ending conversion (CRLF → LF, e.g. git's `eol=lf` / `text` "
            "attributes); every other CR LF byte pair is probably damaged too. Fetch the file "
            "again as binary (mark *.mcap `binary` / `-text` in .gitattributes)"
        )
    if head.startswith(b"\x89MCAP"):
        return f"{path}: unsupported MCAP version or corrupt magic bytes {head[:8]!r}"
    hints: dict[bytes | tuple[bytes, ...], str] = {
        b"#ROSBAG V": "it is a ROS 1 bag",
        b"SQLite format 3": "it is an SQLite database (a ROS 2 .db3 bag?)",
        b"\x28\xb5\x2f\xfd": "it is zstd-compressed as a whole: decompress it first",
        b"PK\x03\x04": "it is a zip archive",
        b"\x1f\x8b": "it is gzip-compressed: decompress it first",
        (b"<!DOCTYPE", b"<html"): "it is an HTML page (a failed download?)",
    }
    for prefix, hint in hints.items():
        if head.startswith(prefix):
            return f"{path}: not an MCAP file: {hint}"
    return f"{path}: not an MCAP file (its first bytes are {head[:8]!r}, not {MCAP_MAGIC!r})"


def decompress(chunk: Any, where: str) -> bytes:
    """The records of an mcap `Chunk`, decompressed and CRC-checked by the library."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        data: bytes = stream.read(size) if size else b""
    except CRCValidationError:
        raise CorruptError(f"chunk at byte {where} fails its CRC check (damaged data)") from None
    except (McapError, ValueError, RuntimeError, OSError) as err:
        raise CorruptError(f"chunk at byte {where} does not decompress ({err})") from err
    if len(data) != chunk.uncompressed_size:
        raise CorruptError(
            f"chunk at byte {where}: {len(data)} bytes after decompression, "
            f"{chunk.uncompressed_size} announced"
        )
    return data


class _Slices:
    """A read-only stream of memoryview slices (no copies) for the library's record readers."""

    def __init__(self, view: memoryview) -> None:
        self.view, self.pos = view, 0

    def read(self, n: int) -> memoryview:
        out = self.view[self.pos : self.pos + n]
        self.pos += len(out)
        return out


class McapFile:
    """One MCAP file: header, summary (when present), channel / schema tables; a storage of
    `ros.columns.Container` (`fast=False`: `read` through the library's `StreamReader`)."""

    def __init__(self, path: Path, fast: bool = True) -> None:
        self.path, self.where, self.fast = path, str(path), fast
        self.head = read_head(path, 256, empty="the file is empty (0 bytes)")  # (or unreadable)
        self.size = path.stat().st_size
        self.fh: BinaryIO = path.open("rb")
        self.seen_chunks = 0  # chunk records decompressed by a scan
        self.seen_compressions: set[str] = set()
        try:
            self._open()
        except BaseException as err:
            self.close()
            if isinstance(err, CorruptError):
                raise LogError(f"{path}: corrupt MCAP: {err}") from err
            raise

    def close(self) -> None:
        self.fh.close()

    def _open(self) -> None:
        from mcap.reader import SeekingReader

        if not self.head.startswith(MCAP_MAGIC):
            raise LogError(_magic_message(self.path, self.head))
        self.notes: list[str] = []
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.stats: Any = None
        self.chunks: list[Any] = []  # mcap ChunkIndex records, in file order
        self.fh.seek(max(0, self.size - 8))
        if self.size < 8 + 9 + 8 or self.fh.read(8) != MCAP_MAGIC:
            raise LogError(
                f"{self.path}: truncated or incomplete MCAP ({self.size} bytes, no footer and "
                "end magic): the recording was interrupted or the file was cut short (e.g. a "
                "partial download); `mcap recover` can salvage the complete chunks"
            )
        self.fh.seek(0)
        reader = SeekingReader(self.fh)
        try:
            header = reader.get_header()
            self.profile, self.library = header.profile, header.library
        except Exception as err:  # the library's McapError, EndOfFile, struct.error, ...
            raise CorruptError(f"the first record is not a Header ({err})") from err
        try:
            summary = reader.get_summary()
        except Exception as err:
            self.notes.append(f"the summary section is unreadable ({err}): records scanned")
            summary = None
        self.has_summary = summary is not None
        if summary is not None:
            self.schemas, self.channels = dict(summary.schemas), dict(summary.channels)
            self.stats = summary.statistics
            self.chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            if any(c.chunk_start_offset + c.chunk_length > self.size for c in self.chunks):
                raise CorruptError("a chunk index points outside the data section")
        mapped = {cid for c in self.chunks for cid in c.message_index_offsets}
        self.indexed = bool(self.chunks) and bool(self.channels) and mapped <= set(self.channels)
        if self.has_summary and not self.indexed:
            self.notes.append("the summary has no chunk index: records scanned")
        if not self.has_summary:
            self.notes.append("no summary section (unindexed file): records scanned")

    def _pread(self, pos: int, n: int) -> bytes:
        if pos < 0 or n < 0 or pos + n > self.size:
            raise CorruptError(f"an offset points outside the file ({pos} + {n} bytes)")
        data = os.pread(self.fh.fileno(), n, pos)
        if len(data) != n:
            raise CorruptError(f"unexpected end of file at byte {pos + len(data)}")
        return data

    def read_chunk(self, i: int) -> bytes:
        """The decompressed records of chunk `i` (file order)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk

        ci = self.chunks[i]
        rec = self._pread(ci.chunk_start_offset, ci.chunk_length)
        if rec[0] != 0x06 or int.from_bytes(rec[1:9], "little") != ci.chunk_length - 9:
            raise CorruptError(
                f"no chunk record at byte {ci.chunk_start_offset} (the chunk index is wrong)"
            )
        try:  # the library parses the record; _Slices spares it copying the payload
            chunk = Chunk.read(ReadDataStream(_Slices(memoryview(rec)[9:])))  # type: ignore[arg-type]
        except Exception as err:
            raise CorruptError(f"malformed chunk at byte {ci.chunk_start_offset}") from err
        return decompress(chunk, str(ci.chunk_start_offset))

    def message_index(self, offset: int, channel: int) -> tuple[I64, I64] | None:
        """(log times, offsets in the chunk) of one Message Index record, in chunk order."""
        head = self._pread(offset, 15)
        if head[0] != OP_MESSAGE_INDEX or int.from_bytes(head[9:11], "little") != channel:
            return None
        n = int.from_bytes(head[11:15], "little")
        if n % 16 or offset + 15 + n > self.size:
            return None
        rec = np.frombuffer(self._pread(offset + 15, n), "<u8").reshape(-1, 2).astype(np.int64)
        order = np.argsort(rec[:, 1], kind="stable")
        return rec[order, 0], rec[order, 1]

    def times(self, ids: set[int] | None) -> dict[int, I64]:
        """Log times of channels `ids` (None: all), in file order: from the message index
        records (no chunk is decompressed), else from the records themselves."""
        parts: dict[int, list[I64]] = {}
        if self.indexed and all(c.message_index_offsets for c in self.chunks):
            for c in self.chunks:
                for cid, off in c.message_index_offsets.items():
                    got = self.message_index(off, cid) if ids is None or cid in ids else None
                    if got is not None:
                        parts.setdefault(cid, []).append(got[0])
        else:
            for cid, block in self.blocks(ids if self.indexed else None):
                if ids is None or cid in ids:
                    parts.setdefault(cid, []).append(block.times)
        return {cid: np.concatenate(p) for cid, p in parts.items()}

    def first(self, ids: list[int]) -> bytes | None:
        """The payload of the first message (in file order) of channels `ids`; indexed files
        find it through the message indexes (no compiled scan to load: inspect stays fast)."""
        for i, c in enumerate(self.chunks if self.indexed else ()):
            got = [
                self.message_index(c.message_index_offsets[cid], cid)
                for cid in ids
                if cid in c.message_index_offsets
            ]
            offs = [int(g[1][0]) for g in got if g is not None and g[1].size]
            if offs:
                data, pos = self.read_chunk(i), min(offs)
                end = pos + 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
                if data[pos] != 0x05 or pos + 31 > end or end > len(data):
                    raise CorruptError(f"no message record at offset {pos} of a chunk")
                return data[pos + 31 : end]
        with closing(self.blocks(ids)) as gen:
            return next((bytes(block.raw(0)) for _, block in gen if block.size), None)

    def read(self, groups: Sequence[Sequence[int]] | None) -> Iterator[tuple[int, Block]]:
        """`blocks` of the channels in `groups` (None: every channel)."""
        return self.blocks(None if groups is None else [c for g in groups for c in g], self.fast)

    def blocks(
        self, channel_ids: Iterable[int] | None, fast: bool = True
    ) -> Generator[tuple[int, Block], None, None]:
        """(channel id, block of its messages), in file order; within a block, record order.
        `channel_ids` None: every channel (an unindexed file's are known only once read)."""
        ids = None if channel_ids is None else sorted(set(channel_ids))
        if fast and self.indexed and ids is not None:
            if ids:
                yield from self._indexed_blocks(ids)
        else:
            yield from self._scan_blocks(None if ids is None else set(ids), library=not fast)

    def _select(
        self, data: bytes, slot_of: I32, ids: Sequence[int], where: str
    ) -> tuple[list[tuple[int, Block]], I64]:
        """Blocks of channels `ids` (slot k: ids[k]) in a chunk; offsets of its other records."""
        buf = np.frombuffer(data, np.uint8)
        from slpv_cli.io import mcap_scan  # numba: loaded when a chunk is first scanned

        bad, bounds, logt, start, length, others = mcap_scan.select_messages(
            buf, 0, len(data), slot_of, len(ids)
        )
        if bad >= 0:
            raise CorruptError(
                f"malformed record at byte {bad} of the chunk at byte {where}"
                if where
                else f"malformed record in the chunk at byte {bad}"
            )
        out = []
        for k in np.flatnonzero(bounds[1:] > bounds[:-1]).tolist():
            a, b = int(bounds[k]), int(bounds[k + 1])
            out.append((ids[k], Block(data, start[a:b], length[a:b], logt[a:b])))
        return out, others

    def _indexed_blocks(self, ids: list[int]) -> Iterator[tuple[int, Block]]:
        slot_of = np.full(1 << 16, -1, np.int32)
        slot_of[ids] = np.arange(len(ids), dtype=np.int32)
        want = set(ids)
        chunks = [
            i
            for i, c in enumerate(self.chunks)
            if not c.message_index_offsets or want & c.message_index_offsets.keys()
        ]

        def work(i: int) -> list[tuple[int, Block]]:
            where = str(self.chunks[i].chunk_start_offset)
            return self._select(self.read_chunk(i), slot_of, ids, where)[0]

        workers = min(4, os.cpu_count() or 1, len(chunks))
        if workers <= 1 or len(chunks) < 4:
            for i in chunks:
                yield from work(i)
            return
        with ThreadPoolExecutor(max_workers=workers) as pool:  # 2 chunks ahead per worker
            pending = deque(pool.submit(work, i) for i in chunks[: 2 * workers])
            todo = iter(chunks[2 * workers :])
            try:
                while pending:
                    got = pending.popleft().result()
                    if (nxt := next(todo, None)) is not None:
                        pending.append(pool.submit(work, nxt))
                    yield from got
            finally:
                for fut in pending:
                    fut.cancel()

    def _scan_blocks(self, want: set[int] | None, library: bool) -> Iterator[tuple[int, Block]]:
        """Unindexed files: the library's record stream, chunks handed over whole (`library`:
        the library breaks them up too, and the messages come out one by one)."""
        from mcap.records import Channel, Chunk, DataEnd, Message, Schema
        from mcap.stream_reader import StreamReader

        pending: dict[int, tuple[list[int], list[bytes]]] = {}

        def flush() -> Iterator[tuple[int, Block]]:
            for cid, (times, datas) in pending.items():
                yield cid, block_from_payloads(times, datas)
            pending.clear()

        self.fh.seek(0)
        count = 0
        try:
            for rec in StreamReader(self.fh, emit_chunks=not library).records:
                if isinstance(rec, Schema):
                    self.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    self.channels.setdefault(rec.id, rec)
                elif isinstance(rec, Message):
                    self._known(rec.channel_id)
                    if want is None or rec.channel_id in want:
                        entry = pending.setdefault(rec.channel_id, ([], []))
                        entry[0].append(rec.log_time)
                        entry[1].append(rec.data)
                        count += 1
                        if count % BATCH == 0:
                            yield from flush()
                elif isinstance(rec, Chunk):
                    yield from flush()
                    self.seen_chunks += 1
                    self.seen_compressions.add(rec.compression or "none")
                    yield from self._scan_chunk(decompress(rec, "?"), want)
                elif isinstance(rec, DataEnd):
                    break
        except (CorruptError, LogError):
            raise
        except Exception as err:  # the library's McapError, EndOfFile, struct.error, ...
            raise CorruptError(
                f"malformed record in the data section ({type(err).__name__}: {err})"
            ) from err
        yield from flush()

    def _scan_chunk(self, data: bytes, want: set[int] | None) -> Iterator[tuple[int, Block]]:
        """A chunk of an unindexed file: its schema and channel records, then the blocks of the
        wanted channels (a message's channel must be defined, in this chunk or before)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Schema

        blocks, others = self._scan_select(data)
        for o in others.tolist():
            ln = int.from_bytes(data[o + 1 : o + 9], "little")
            body = ReadDataStream(io.BytesIO(data[o + 9 : o + 9 + ln]))
            if data[o] in (OP_SCHEMA, OP_CHANNEL):
                rec = (Schema if data[o] == OP_SCHEMA else Channel).read(body)
                (self.schemas if data[o] == OP_SCHEMA else self.channels).setdefault(rec.id, rec)
        if blocks and blocks[-1][0] < 0:  # channels this chunk defines, or never defined
            blocks, _ = self._scan_select(data)
            if blocks and blocks[-1][0] < 0:
                at = blocks[-1][1].starts - 22  # their channel ids (22 bytes before the payload)
                lo, hi = (np.frombuffer(data, np.uint8)[at + j].astype(np.int64) for j in (0, 1))
                self._known(int(np.min(lo | hi << 8)))
        yield from ((cid, b) for cid, b in blocks if want is None or cid in want)

    def _scan_select(self, data: bytes) -> tuple[list[tuple[int, Block]], I64]:
        """`_select` of the channels defined so far; the others' messages come last, as -1."""
        ids = sorted(self.channels)
        slot_of = np.full(1 << 16, len(ids), np.int32)
        slot_of[ids] = np.arange(len(ids), dtype=np.int32)
        return self._select(data, slot_of, [*ids, -1], "")

    def _known(self, cid: int) -> None:
        if cid not in self.channels:
            raise CorruptError(f"a message refers to channel {cid}, which is never defined")


SUPPORTED = "supported: ROS 2 CDR with ros2msg / ros2idl schemas, and JSON"


def type_name(f: McapFile, cid: int) -> str:
    """The schema name of channel `cid` (what inspect shows as its type)."""
    ch = f.channels[cid]
    schema = f.schemas.get(ch.schema_id) if ch.schema_id else None
    return str(schema.name) if schema and schema.name else f"({ch.message_encoding}, no schema)"


def _topic(f: McapFile, cid: int, count: int, notes: list[str]) -> Topic:
    """The ROS layer's view of channel `cid`: CDR (type and definition of its schema), JSON, or
    a `problem` saying why its messages cannot be decoded."""
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
    from rosbags.typesys.msg import normalize_msgtype

    ch = f.channels[cid]
    schema: Any = f.schemas.get(ch.schema_id) if ch.schema_id else None
    name, enc, tname = ch.topic, ch.message_encoding, type_name(f, cid)
    why = None
    if enc not in ("cdr", "json"):
        sch = f", schema '{schema.name}' ({schema.encoding})" if schema else ""
        why = f"message encoding '{enc}'{sch} is not supported ({SUPPORTED})"
    elif enc == "cdr" and schema is None:
        why = "CDR messages without a schema cannot be decoded"
    elif enc == "cdr" and schema.encoding not in ("ros2msg", "ros2idl"):
        why = (
            f"CDR messages with schema encoding '{schema.encoding}' (expected ros2msg or "
            "ros2idl) cannot be decoded"
        )
    if why or enc == "json":
        return Topic(name, tname, count, problem=why, notes=notes, json=enc == "json")
    msg = schema.encoding == "ros2msg"
    fmt = MessageDefinitionFormat.MSG if msg else MessageDefinitionFormat.IDL
    try:
        msgtype = normalize_msgtype(tname)
    except Exception:  # a name rosbags cannot normalize: its definition will not parse either
        msgtype = tname
    msgdef = MessageDefinition(fmt, schema.data.decode("utf-8", "replace"))
    return Topic(name, msgtype, count, msgdef, notes=notes)


class McapLog(Container):
    """One MCAP file, or the parts of a split log (concatenated), as a container: a topic per
    channel topic; a topic recorded over channels of several types keeps the type of most
    messages (unindexed files: the first met), the others are skipped with a note. Unindexed
    files make their channels known as they are read. `fast`: as `McapFile`'s."""

    fmt = "mcap"

    def __init__(self, paths: Sequence[Path], fast: bool = True) -> None:
        super().__init__(paths[0])
        if len(paths) > 1:
            self.display = f"{paths[0]} (+{len(paths) - 1} more files)"
        self.storages: list[McapFile] = []
        try:
            for p in paths:
                self.storages.append(McapFile(p, fast))
        except BaseException:
            self.close()
            raise
        self.complete = all(f.indexed for f in self.storages)
        self.notes = [n for f in self.storages for n in f.notes]
        self._collect()

    def _collect(self) -> None:
        """The topics of the channels known so far (a topic's type, once chosen, stays)."""
        chans: dict[str, dict[str, list[tuple[int, int]]]] = {}
        for i, f in enumerate(self.storages):
            for cid, ch in sorted(f.channels.items()):
                chans.setdefault(ch.topic, {}).setdefault(type_name(f, cid), []).append((i, cid))
        self._seen = [len(f.channels) for f in self.storages]  # channels are only ever added

        def count(ids: list[tuple[int, int]]) -> int:  # -1: not in the summary
            if any(self.storages[i].stats is None for i, _ in ids):
                return -1
            return sum(self.storages[i].stats.channel_message_counts.get(c, 0) for i, c in ids)

        for name, by_type in chans.items():
            weights = {t: max(count(ids), 0) for t, ids in by_type.items()}
            tname, notes = majority_type(weights, "channels")
            if name in self.topics:
                tname = next(t for t, ids in by_type.items() if ids[0] in self._owner)
            ids = by_type[tname]
            self.topics[name] = _topic(self.storages[ids[0][0]], ids[0][1], count(ids), notes)
            self._owner.update(dict.fromkeys(ids, name))

    def _met(self, s_no: int) -> None:
        if len(self.storages[s_no].channels) != self._seen[s_no]:
            self._collect()

    @contextmanager
    def _reading(self, s_no: int) -> Iterator[None]:
        try:
            yield
        except CorruptError as err:
            raise LogError(f"{self.storages[s_no].where}: corrupt MCAP: {err}") from err

    def all_times(self) -> dict[str, I64]:
        times = super().all_times()
        if not self.details:
            files = self.storages
            comps = {c.compression or "none" for f in files for c in f.chunks}
            comps |= {c for f in files for c in f.seen_compressions}
            self.details = {
                "profile": files[0].profile,
                "library": files[0].library,
                "compression": ", ".join(sorted(comps)) if comps else "none (unchunked)",
                "chunks": sum(len(f.chunks) if f.indexed else f.seen_chunks for f in files),
                "indexed": self.complete,
                "summary": all(f.has_summary for f in files),
                "messages": sum(t.size for t in (self._times or {}).values()),
                "channels": sum(len(f.channels) for f in files),
            }
        return times

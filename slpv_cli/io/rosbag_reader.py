"""ROS 1 bags and ROS 2 bag folders → `LogInfo` (inspect) and `Series` (read).

Accepted inputs: a ROS 1 ``.bag`` (v2.0; uncompressed, bz2 or lz4 chunks), a ROS 2 bag folder
(metadata.yaml + .db3 / .mcap files, split bags, zstd file or message compression, old and new
metadata versions), a folder of storage files without metadata.yaml, or a single .db3 / .mcap file.

How it reads:

- **ROS 1**: the bag's own index (connection, chunk-info and index-data records) is read with
  numpy, so counts and log times need no payload; chunks are decompressed once per read and
  message records are located by offset (their headers are checked against the index).
- **ROS 2**: the storage files are read *directly* (sqlite3 with apsw, MCAP with rosbags'
  storage reader for the summary and numpy over the message indexes), topic by topic: rosbags'
  folder reader matches metadata.yaml's QoS against the storage's and silently yields nothing
  when they differ. Log times and payloads of sqlite files are aggregated inside SQLite
  (group_concat), not fetched row by row. sqlite files are read from a temporary copy
  (reading a .db3 in place can leave -shm/-wal files beside it; a non-empty -wal is applied to
  the copy), zstd-compressed files are decompressed into the temporary folder, zstd-compressed
  messages are decompressed one by one.
- **Types**: the bag's embedded definitions, else (none, or broken: they must decode the first
  message) the default typestore (ROS 1: ROS1_NOETIC, ROS 2: ROS2_FOXY); topics neither can decode
  are skipped with a note, and only requested topics are decoded.
- **Values**: for every requested field the byte offset is found by `ros_fields.Locator` and read
  with numpy for all messages of the same layout (cross-checked against the deserializer); the
  rest (labels, odd layouts) goes through rosbags' deserializer.

Every problem with the input is a `LogError` naming the path.
"""

from __future__ import annotations

import bz2
import contextlib
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterator
from operator import itemgetter
from pathlib import Path, PurePath
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from slpv_cli.errors import LogError
from slpv_cli.io.mcap_file import CorruptError, McapFile
from slpv_cli.io.messages import LFS_PREFIX as _LFS
from slpv_cli.io.messages import MCAP_MAGIC as _MCAP_MAGIC
from slpv_cli.io.messages import SQLITE_MAGIC as _SQLITE_MAGIC
from slpv_cli.io.messages import ZSTD_MAGIC as _ZSTD_MAGIC
from slpv_cli.io.messages import (
    LogInfo,
    Series,
    SignalRequest,
    TopicInfo,
    rate_and_jitter,
)
from slpv_cli.io.ros import fields as rf
from slpv_cli.io.ros.columns import (
    EPOCH_NEAR_NS,
    Block,
    TopicRead,
    block_from_payloads,
    fmt_ns,
    plural,
)
from slpv_cli.io.ros.fields import short_list
from slpv_cli.io.ros.locate import gather
from slpv_cli.io.ros.typesys import Topic, Types, ros1_md5

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
U8 = npt.NDArray[np.uint8]

_QOS_TOPIC_NOTE = "metadata.yaml's QoS differs from the storage's: read from the storage directly"
# ROS 1 record ops
_OP_MSGDATA, _OP_BAGHEADER, _OP_IDXDATA = 2, 3, 4
_OP_CHUNK, _OP_CHUNK_INFO, _OP_CONNECTION = 5, 6, 7


def _err(path: Path | str, msg: str) -> LogError:
    return LogError(f"{path}: {msg}")


# =============================================================================== containers


class _Bag(Protocol):
    fmt: str
    ros1: bool
    display: str
    notes: list[str]  # for LogInfo.notes
    common_notes: list[str]  # also for every Series
    details: dict[str, object]
    topics: dict[str, Topic]

    meta: dict[str, Any] | None
    qos_differs: set[str]  # topics whose metadata.yaml QoS differs from the storage's

    def times(self, topic: str) -> I64: ...

    def count_notes(self, name: str, count: int) -> list[str]: ...

    def qos_note(self, counts: dict[str, int]) -> str | None: ...

    def first_raw(self, topic: str) -> bytes | None: ...

    def iter_blocks(self, topics: list[str]) -> Iterator[tuple[str, Block]]: ...

    def close(self) -> None: ...


def _u32(buf: U8, at: I64) -> npt.NDArray[np.uint32]:
    return gather(buf, at, 4).view("<u4").ravel()


def _parse_fields(hb: bytes) -> dict[str, tuple[int, int]]:
    """ROS 1 record header → {name: (value start, value end)} within `hb`."""
    out: dict[str, tuple[int, int]] = {}
    pos = 0
    while pos < len(hb):
        if pos + 4 > len(hb):
            raise ValueError("header field size cut short")
        (size,) = struct.unpack_from("<I", hb, pos)
        pos += 4
        if pos + size > len(hb):
            raise ValueError("header field longer than its header")
        eq = hb.find(b"=", pos, pos + size)
        if eq < 0:
            raise ValueError("header field without '='")
        out[hb[pos:eq].decode("latin-1")] = (eq + 1, pos + size)
        pos += size
    return out


class _TruncatedError(EOFError):
    pass


class _Ros1Bag:
    """A ROS 1 bag v2.0, indexed: connections, chunk infos and per-chunk index data."""

    fmt = "ros1bag"
    ros1 = True

    def __init__(self, path: Path) -> None:
        self.path = path
        self.display = str(path)
        self.notes: list[str] = []
        self.common_notes: list[str] = []
        self.details: dict[str, object] = {}
        self.topics: dict[str, Topic] = {}
        self.qos_differs: set[str] = set()  # (a ROS 2 notion)
        self.size = path.stat().st_size
        self.f = path.open("rb")
        try:
            self._read_index()
        except LogError:
            self.f.close()
            raise
        except _TruncatedError as err:
            self.f.close()
            raise _err(path, f"truncated ROS 1 bag ({err}); the file was cut short") from None
        except (struct.error, ValueError, KeyError, IndexError, OSError) as err:
            self.f.close()
            raise _err(path, f"damaged ROS 1 bag ({type(err).__name__}: {err})") from None

    def close(self) -> None:
        self.f.close()

    # -- records

    def _read(self, n: int) -> bytes:
        at = self.f.tell()
        data = self.f.read(n)
        if len(data) != n:
            raise _TruncatedError(f"{n} bytes expected at byte {at}, {len(data)} left")
        return data

    def _record(self, expect: int | None) -> tuple[dict[str, bytes], int]:
        """Read a record header; return its fields and the data length (data not read)."""
        (hlen,) = struct.unpack("<I", self._read(4))
        if hlen > self.size:
            raise ValueError(f"record header of {hlen} bytes at byte {self.f.tell() - 4}")
        hb = self._read(hlen)
        fields = {k: hb[a:b] for k, (a, b) in _parse_fields(hb).items()}
        (dlen,) = struct.unpack("<I", self._read(4))
        op = fields.get("op", b"\xff")[:1]
        if expect is not None and op != bytes([expect]):
            raise ValueError(f"record op {op!r} where {expect} was expected")
        return fields, dlen

    def _read_index(self) -> None:
        from rosbags.rosbag1.reader import normalize
        from rosbags.typesys.msg import normalize_msgtype

        magic = self.f.readline(64)
        if not magic.startswith(b"#ROSBAG V2.0"):
            if magic.startswith(b"#ROSBAG V"):
                version = magic.decode("latin-1").strip().removeprefix("#ROSBAG ")
                raise _err(self.path, f"ROS bag format {version} is not supported (only V2.0)")
            raise _err(self.path, "not a ROS 1 bag (no '#ROSBAG V2.0' header)")
        header, dlen = self._record(_OP_BAGHEADER)
        if header.get("encryptor"):
            raise _err(self.path, f"encrypted bag ({header['encryptor'].decode()}) not supported")
        (index_pos,) = struct.unpack("<Q", header["index_pos"])
        (conn_count,) = struct.unpack("<I", header["conn_count"])
        (chunk_count,) = struct.unpack("<I", header["chunk_count"])
        self.details = {"version": "2.0", "storage": "ros1bag", "files": 1}
        if index_pos == 0:
            raise _err(
                self.path,
                "the bag has no index (the recording was not closed cleanly?): "
                "run `rosbag reindex` on a copy",
            )
        if index_pos > self.size or (index_pos == self.size and (conn_count or chunk_count)):
            raise _err(
                self.path,
                f"truncated ROS 1 bag: its index should start at byte {index_pos} but the file "
                f"has {self.size} bytes (run `rosbag reindex` on a copy)",
            )
        self.f.seek(index_pos)
        conns: dict[int, dict[str, Any]] = {}
        for _ in range(conn_count):
            rec, dlen = self._record(_OP_CONNECTION)
            body = self._read(dlen)
            info = {k: body[a:b] for k, (a, b) in _parse_fields(body).items()}
            (cid,) = struct.unpack("<I", rec["conn"])
            conns[cid] = {
                "topic": normalize(rec["topic"].decode()),
                "type": normalize_msgtype(info["type"].decode()),
                "md5": info.get("md5sum", b"").decode(),
                "msgdef": info.get("message_definition", b"").decode(errors="replace"),
            }
        infos: list[tuple[int, dict[int, int]]] = []
        for _ in range(chunk_count):
            rec, dlen = self._record(_OP_CHUNK_INFO)
            (chunk_pos,) = struct.unpack("<Q", rec["chunk_pos"])
            body = self._read(dlen)
            counts = dict(struct.iter_unpack("<II", body))
            infos.append((chunk_pos, counts))
        # chunks, each followed by its index data records
        self.chunks: list[tuple[str, int, int, int]] = []  # compression, data pos, len, size
        per_conn: dict[int, list[tuple[np.ndarray, int]]] = {cid: [] for cid in conns}
        dtype = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("off", "<u4")])
        compressions: set[str] = set()
        for chunk_no, (chunk_pos, counts) in enumerate(infos):
            if chunk_pos >= self.size:
                raise _TruncatedError(f"chunk {chunk_no} at byte {chunk_pos} is past the end")
            self.f.seek(chunk_pos)
            rec, dlen = self._record(_OP_CHUNK)
            compression = rec.get("compression", b"none").decode()
            (usize,) = struct.unpack("<I", rec["size"])
            data_pos = self.f.tell()
            if data_pos + dlen > self.size:
                raise _TruncatedError(f"chunk {chunk_no} ends past the end of the file")
            self.chunks.append((compression, data_pos, dlen, usize))
            compressions.add(compression)
            self.f.seek(data_pos + dlen)
            for _ in range(len(counts)):
                rec, dlen = self._record(_OP_IDXDATA)
                (cid,) = struct.unpack("<I", rec["conn"])
                (count,) = struct.unpack("<I", rec["count"])
                if dlen != 12 * count:
                    raise ValueError(f"index data of connection {cid} has a wrong size")
                entries = np.frombuffer(self._read(dlen), dtype=dtype)
                per_conn.setdefault(cid, []).append((entries, chunk_no))
        unknown = compressions - {"none", "bz2", "lz4"}
        if unknown:
            raise _err(self.path, f"chunk compression {sorted(unknown)} is not supported")
        self.details.update(
            {
                "compression": ",".join(sorted(compressions)) if compressions else "none",
                "chunks": len(self.chunks),
                "connections": len(conns),
            }
        )
        # per topic: index entries of all its connections
        self._entries: dict[str, tuple[I64, npt.NDArray[np.int32], I64, I64]] = {}
        by_topic: dict[str, list[int]] = {}
        for cid, c in conns.items():
            by_topic.setdefault(c["topic"], []).append(cid)
        for topic, cids in sorted(by_topic.items()):
            parts_t, parts_c, parts_o, parts_id = [], [], [], []
            types: dict[str, int] = {}
            for cid in cids:
                n_conn = 0
                for entries, chunk_no in per_conn.get(cid, []):
                    parts_t.append(
                        entries["sec"].astype(np.int64) * 10**9 + entries["nsec"].astype(np.int64)
                    )
                    parts_c.append(np.full(entries.size, chunk_no, dtype=np.int32))
                    parts_o.append(entries["off"].astype(np.int64))
                    parts_id.append(np.full(entries.size, cid, dtype=np.int64))
                    n_conn += entries.size
                types[conns[cid]["type"]] = types.get(conns[cid]["type"], 0) + n_conn
            times = np.concatenate(parts_t) if parts_t else np.zeros(0, np.int64)
            chunk_nos = np.concatenate(parts_c) if parts_c else np.zeros(0, np.int32)
            offsets = np.concatenate(parts_o) if parts_o else np.zeros(0, np.int64)
            ids = np.concatenate(parts_id) if parts_id else np.zeros(0, np.int64)
            msgtype = max(types, key=lambda t: types[t])
            if len(types) > 1:
                keep = np.isin(ids, [c for c in cids if conns[c]["type"] == msgtype])
            else:
                keep = np.ones(ids.size, dtype=np.bool_)
            notes: list[str] = []
            if len(types) > 1:
                others = ", ".join(t for t in types if t != msgtype)
                notes.append(f"connections of other types ({others}) skipped")
            order = np.argsort(times[keep], kind="stable")
            self._entries[topic] = (
                times[keep][order],
                chunk_nos[keep][order],
                offsets[keep][order],
                ids[keep][order],
            )
            first = next(c for c in cids if conns[c]["type"] == msgtype)
            with_def = [c for c in cids if conns[c]["type"] == msgtype and conns[c]["msgdef"]]
            src = conns[with_def[0]] if with_def else conns[first]
            from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

            self.topics[topic] = Topic(
                topic,
                msgtype,
                int(order.size),
                MessageDefinition(MessageDefinitionFormat.MSG, src["msgdef"]),
                src["md5"],
                notes=notes,
            )
        multi = [t for t, c in by_topic.items() if len(c) > 1]
        for t in multi:
            self.topics[t].notes.append(f"{len(by_topic[t])} connections, merged")
        if multi:
            self.notes.append(
                f"{plural(len(multi), 'topic')} recorded over several connections, "
                f"merged: {short_list(sorted(multi))}"
            )

    meta: dict[str, Any] | None = None

    # -- data

    def times(self, topic: str) -> I64:
        return self._entries[topic][0]

    def count_notes(self, name: str, count: int) -> list[str]:
        return []

    def qos_note(self, counts: dict[str, int]) -> str | None:
        return None

    def _chunk(self, chunk_no: int) -> bytes:
        compression, pos, dlen, usize = self.chunks[chunk_no]
        self.f.seek(pos)
        data = self.f.read(dlen)
        if len(data) != dlen:
            raise _err(self.path, f"truncated ROS 1 bag: chunk {chunk_no} is cut short")
        try:
            if compression == "bz2":
                data = bz2.decompress(data)
            elif compression == "lz4":
                from lz4.frame import decompress as lz4_decompress

                data = lz4_decompress(data)
        except (OSError, ValueError, RuntimeError) as err:
            raise _err(self.path, f"chunk {chunk_no} does not decompress ({err})") from None
        if len(data) != usize:
            raise _err(self.path, f"chunk {chunk_no}: {len(data)} bytes where {usize} expected")
        return bytes(data)

    def _records(
        self, data: bytes, offsets: I64, conn_ids: I64, times: I64, chunk_no: int
    ) -> tuple[I64, I64]:
        """Payload starts and lengths of the message records at `offsets` (vectorized, with
        every header checked against the index; odd records one by one)."""
        n = offsets.size
        starts = np.zeros(n, dtype=np.int64)
        lengths = np.zeros(n, dtype=np.int64)
        todo = np.ones(n, dtype=np.bool_)
        buf = np.frombuffer(data, dtype=np.uint8)
        size = len(data)
        inside = offsets + 4 <= size
        hlen = np.zeros(n, dtype=np.int64)
        hlen[inside] = _u32(buf, offsets[inside]).astype(np.int64)
        for h in np.unique(hlen[inside]).tolist():
            idx = np.flatnonzero(inside & (hlen == h))
            o = offsets[idx]
            ok = o + 8 + h <= size
            idx, o = idx[ok], o[ok]
            if not idx.size:
                continue
            rep = int(o[0])
            hb = data[rep + 4 : rep + 4 + h]
            try:
                pos = _parse_fields(hb)
            except ValueError:
                continue
            if set(pos) != {"op", "conn", "time"} or hb[pos["op"][0] : pos["op"][1]] != b"\x02":
                continue
            (c0, c1), (t0, t1) = pos["conn"], pos["time"]
            if c1 - c0 != 4 or t1 - t0 != 8:
                continue
            const = np.ones(h, dtype=np.bool_)
            const[c0:c1] = False
            const[t0:t1] = False
            cpos = np.flatnonzero(const)
            good = np.ones(idx.size, dtype=np.bool_)
            ref = np.frombuffer(hb, dtype=np.uint8)
            for j in cpos.tolist():
                good &= buf[o + 4 + j] == ref[j]
            good &= _u32(buf, o + 4 + c0) == conn_ids[idx].astype(np.uint32)
            t = times[idx]
            good &= _u32(buf, o + 4 + t0) == (t // 10**9).astype(np.uint32)
            good &= _u32(buf, o + 8 + t0) == (t % 10**9).astype(np.uint32)
            dlen = _u32(buf, o + 4 + h).astype(np.int64)
            good &= o + 8 + h + dlen <= size
            idx, o, dlen = idx[good], o[good], dlen[good]
            starts[idx] = o + 8 + h
            lengths[idx] = dlen
            todo[idx] = False
        for i in np.flatnonzero(todo).tolist():
            starts[i], lengths[i] = self._record_at(
                data, int(offsets[i]), int(conn_ids[i]), chunk_no
            )
        return starts, lengths

    def _record_at(self, data: bytes, pos: int, conn: int, chunk_no: int) -> tuple[int, int]:
        """One message record (skipping connection records in front of it, as rosbag does)."""
        try:
            while True:
                (hlen,) = struct.unpack_from("<I", data, pos)
                fields = _parse_fields(data[pos + 4 : pos + 4 + hlen])
                (dlen,) = struct.unpack_from("<I", data, pos + 4 + hlen)
                a, b = fields["op"]
                op = data[pos + 4 + a : pos + 4 + b]
                if op == bytes([_OP_CONNECTION]):
                    pos += 8 + hlen + dlen
                    continue
                if op != bytes([_OP_MSGDATA]):
                    raise ValueError(f"record op {op!r} where a message was expected")
                a, b = fields["conn"]
                (cid,) = struct.unpack_from("<I", data, pos + 4 + a)
                if cid != conn or pos + 8 + hlen + dlen > len(data):
                    raise ValueError("message record does not match the index")
                return pos + 8 + hlen, dlen
        except (struct.error, ValueError, KeyError) as err:
            raise _err(self.path, f"damaged chunk {chunk_no} ({err})") from None

    def first_raw(self, topic: str) -> bytes | None:
        times, chunk_nos, offsets, ids = self._entries[topic]
        if not times.size:
            return None
        data = self._chunk(int(chunk_nos[0]))
        s, n = self._record_at(data, int(offsets[0]), int(ids[0]), int(chunk_nos[0]))
        return data[s : s + n]

    def iter_blocks(self, topics: list[str]) -> Iterator[tuple[str, Block]]:
        """One pass over the chunks; per chunk one block per requested topic."""
        per_chunk: dict[int, list[tuple[str, I64]]] = {}
        for topic in topics:
            chunk_nos = self._entries[topic][1]
            order = np.argsort(chunk_nos, kind="stable")
            bounds = np.flatnonzero(np.diff(chunk_nos[order])) + 1
            for part in np.split(order, bounds):
                if part.size:
                    per_chunk.setdefault(int(chunk_nos[part[0]]), []).append((topic, part))
        for chunk_no in sorted(per_chunk):
            data = self._chunk(chunk_no)
            for topic, sel in per_chunk[chunk_no]:
                sel = np.sort(sel)
                times, _, offsets, ids = self._entries[topic]
                starts, lengths = self._records(data, offsets[sel], ids[sel], times[sel], chunk_no)
                yield topic, Block(data, starts, lengths, times[sel])


class _SqliteStorage:
    """A rosbag2 sqlite3 storage file, opened read-only (``immutable=1``): its topics and
    definitions (message counts would need a full scan and are left to the readers)."""

    def __init__(self, path: Path) -> None:
        import apsw
        from rosbags.interfaces import (
            Connection,
            ConnectionExtRosbag2,
            MessageDefinition,
            MessageDefinitionFormat,
        )
        from rosbags.rosbag2.metadata import parse_qos

        self.path = path
        self.first_from: dict[int, int] = {}  # connection → a rowid at or before its first message
        self.dbconn: Any = apsw.Connection(
            f"file:{path}?immutable=1", flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI
        )
        try:
            tables = {
                r[0]
                for r in self.dbconn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
            if not {"messages", "topics"} <= tables:
                raise ValueError("the database has no 'messages' and 'topics' tables")
            cols = {r[1] for r in self.dbconn.execute("PRAGMA table_info(topics)")}
            select = ["id", "name", "type", "serialization_format"]
            select.append("offered_qos_profiles" if "offered_qos_profiles" in cols else "''")
            select.append("type_description_hash" if "type_description_hash" in cols else "''")
            defs: dict[str, Any] = {}
            if "message_definitions" in tables:
                fmts = {
                    "ros2msg": MessageDefinitionFormat.MSG,
                    "ros2idl": MessageDefinitionFormat.IDL,
                }
                for name, enc, text, _ in self.dbconn.execute(
                    "SELECT topic_type, encoding, encoded_message_definition, "
                    "type_description_hash FROM message_definitions ORDER BY id"
                ):
                    if enc in fmts and name not in defs:
                        defs[name] = MessageDefinition(fmts[enc], text or "")
            none = MessageDefinition(MessageDefinitionFormat.NONE, "")
            self.connections = [
                Connection(
                    int(cid),
                    str(name),
                    str(typ),
                    defs.get(str(typ), none),
                    str(digest or ""),
                    -1,
                    ConnectionExtRosbag2(str(fmt), parse_qos(qos or [])),
                    self,
                )
                for cid, name, typ, fmt, qos, digest in self.dbconn.execute(
                    f"SELECT {', '.join(select)} FROM topics ORDER BY id"
                )
            ]
        except BaseException:
            self.dbconn.close()
            raise

    def close(self) -> None:
        self.dbconn.close()

    def _next_id(self, a: int) -> int:
        """The first message id ≥ `a` (ids need not be dense: a damaged or edited table can
        hold a huge one, and stepping through the empty range would take forever)."""
        row = self.dbconn.execute("SELECT min(id) FROM messages WHERE id >= ?", (a,)).fetchone()
        return a if row[0] is None else max(a, int(row[0]))

    def fetch(self, ids: list[int], data: bool = True) -> Block:
        """Log times (and payloads) of the messages of connections `ids`, in rowid order.

        The rows are aggregated inside SQLite (group_concat over an ordered subquery; the
        columns of one aggregate step come from the same row, so they stay aligned) in rowid
        ranges that keep every aggregate below SQLite's length limit: ~3x faster than
        fetching millions of rows into Python. Checked against the lengths; on any doubt the
        rows are fetched one by one."""
        import apsw

        lo, hi = self.dbconn.execute("SELECT min(id), max(id) FROM messages").fetchone()
        empty = Block(b"", np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64))
        if lo is None or not ids:
            return empty
        where = f"topic_id IN ({','.join(str(int(i)) for i in ids)})"
        (encoding,) = self.dbconn.execute("PRAGMA encoding").fetchone()
        if encoding != "UTF-8":
            return self._fetch_rows(where, data)
        cols = "group_concat(timestamp, ','), count(*)"
        inner = "timestamp"
        if data:
            cols += ", group_concat(length(data), ','), CAST(group_concat(data, x'') AS BLOB)"
            inner += ", data"
        query = (
            f"SELECT {cols} FROM (SELECT {inner} FROM messages WHERE {where} "
            "AND id >= ? AND id < ? ORDER BY id)"
        )
        times: list[I64] = []
        lengths: list[I64] = []
        blobs: list[bytes] = []
        step = 1 << 20
        a = int(lo)
        while a <= int(hi):
            b = min(a + step, int(hi) + 1)
            try:
                row = self.dbconn.execute(query, (a, b)).fetchone()
            except apsw.TooBigError:
                if step == 1:
                    raise
                step = max(1, step // 16)
                continue
            a = b
            if not row[1]:
                a = self._next_id(a)
                continue
            ts = np.fromstring(row[0], dtype=np.int64, sep=",")
            if ts.size != row[1]:
                return self._fetch_rows(where, data)
            times.append(ts)
            if data:
                ln = np.fromstring(row[2], dtype=np.int64, sep=",")
                blob = row[3] or b""
                if ln.size != row[1] or int(ln.sum()) != len(blob):
                    return self._fetch_rows(where, data)
                lengths.append(ln)
                blobs.append(blob)
        if not times:
            return empty
        t = np.concatenate(times)
        if not data:
            return Block(b"", np.zeros(t.size, np.int64), np.zeros(t.size, np.int64), t)
        ln = np.concatenate(lengths)
        starts = np.zeros(ln.size, dtype=np.int64)
        if ln.size > 1:
            np.cumsum(ln[:-1], out=starts[1:])
        return Block(b"".join(blobs), starts, ln, t)

    def scan_times(self) -> dict[int, I64]:
        """Log times of every connection in one pass over the table (rowid order); remembers
        the rowid range where each connection's first message is."""
        import apsw

        lo, hi = self.dbconn.execute("SELECT min(id), max(id) FROM messages").fetchone()
        if lo is None:
            return {}
        query = (
            "SELECT group_concat(topic_id, ','), group_concat(timestamp, ','), count(*) FROM "
            "(SELECT topic_id, timestamp FROM messages WHERE id >= ? AND id < ? ORDER BY id)"
        )
        ids: list[I64] = []
        times: list[I64] = []
        step = 1 << 20
        a = int(lo)
        while a <= int(hi):
            b = min(a + step, int(hi) + 1)
            try:
                row = self.dbconn.execute(query, (a, b)).fetchone()
            except apsw.TooBigError:  # pragma: no cover - 20 bytes a row
                step = max(1, step // 16)
                continue
            if row[2]:
                tid = np.fromstring(row[0], dtype=np.int64, sep=",")
                ts = np.fromstring(row[1], dtype=np.int64, sep=",")
                if tid.size != row[2] or ts.size != row[2]:
                    raise ValueError("unexpected timestamps in the messages table")
                present = (
                    np.flatnonzero(np.bincount(tid))
                    if tid.min() >= 0 and tid.max() < 1 << 20
                    else np.unique(tid)
                )
                for cid in present.tolist():
                    self.first_from.setdefault(int(cid), a)
                ids.append(tid)
                times.append(ts)
                a = b
            else:
                a = self._next_id(b)
        all_ids = np.concatenate(ids) if ids else np.zeros(0, np.int64)
        all_ts = np.concatenate(times) if times else np.zeros(0, np.int64)
        out: dict[int, I64] = {}
        if len(self.first_from) <= 16:
            for cid in self.first_from:
                out[cid] = all_ts[all_ids == cid]
            return out
        order = np.argsort(all_ids, kind="stable")
        ids_sorted = all_ids[order]
        for cid in self.first_from:
            a0, b0 = np.searchsorted(ids_sorted, [cid, cid + 1])
            out[cid] = all_ts[order[a0:b0]]
        return out

    def _fetch_rows(self, where: str, data: bool) -> Block:
        rows = self.dbconn.execute(
            f"SELECT timestamp{', data' if data else ''} FROM messages WHERE {where} ORDER BY id"
        ).fetchall()
        ts = np.fromiter(map(itemgetter(0), rows), dtype=np.int64, count=len(rows))
        if not data:
            return Block(b"", np.zeros(ts.size, np.int64), np.zeros(ts.size, np.int64), ts)
        return block_from_payloads(ts, [bytes(r[1]) for r in rows])


class _Ros2Bag:
    """A ROS 2 bag folder (or loose storage files), read storage file by storage file."""

    fmt = "ros2bag"
    ros1 = False

    def __init__(self, path: Path) -> None:
        self.path = path
        self.display = str(path)
        self.notes: list[str] = []
        self.common_notes: list[str] = []
        self.details: dict[str, object] = {}
        self.topics: dict[str, Topic] = {}
        self.storages: list[Any] = []  # _SqliteStorage / rosbags McapReader
        self.kinds: list[str] = []
        self.origins: list[Path] = []  # the user's file of each storage
        self.meta: dict[str, Any] | None = None
        self.meta_counts: dict[str, int] = {}
        self.qos_differs: set[str] = set()
        self._tmp = tempfile.TemporaryDirectory(prefix="slpv-ros2bag-")
        self._conns: dict[str, list[tuple[int, Any]]] = {}  # topic → (storage no, connection)
        self._times: dict[str, I64] | None = None
        self._zstd: Any = None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        for storage in self.storages:
            with contextlib.suppress(Exception):
                storage.close()
        self.storages = []
        self._tmp.cleanup()

    def _clean(self, text: str) -> str:
        """rosbags' messages name our temporary copies: name the user's path instead."""
        return text.replace(self._tmp.name, str(self.path))

    # -- opening

    def _metadata(self, meta: Path) -> dict[str, Any]:
        from ruamel.yaml import YAML
        from ruamel.yaml.error import YAMLError

        try:
            text = meta.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise _err(meta, f"cannot read metadata.yaml ({err})") from None
        if text.startswith(_LFS.decode()):
            raise _err(meta, "is a Git LFS pointer, not the metadata (run `git lfs pull`)")
        try:
            doc = YAML(typ="safe").load(text)
        except YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(err, "problem", None) or str(err).splitlines()[0]
            raise _err(meta, f"metadata.yaml is not valid YAML: {problem}{where}") from None
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            raise _err(meta, "metadata.yaml has no 'rosbag2_bagfile_information'")
        return info

    def _open(self) -> None:
        path = self.path
        info: dict[str, Any] | None = None
        if path.is_dir():
            meta = path / "metadata.yaml"
            if meta.is_file():
                info = self._metadata(meta)
                rel = info.get("relative_file_paths") or []
                if not isinstance(rel, list) or not rel:
                    raise _err(meta, "metadata.yaml lists no storage files (relative_file_paths)")
                files = []
                missing = []
                for item in rel:
                    # old metadata prefixes the folder name ("bag/bag_0.db3")
                    cands = [path / PurePath(str(item)).name, path / str(item)]
                    hit = next((c for c in cands if c.is_file()), None)
                    if hit is None:
                        missing.append(str(item))
                    else:
                        files.append(hit)
                if missing:
                    raise _err(path, f"storage files of metadata.yaml are missing: {missing}")
            else:
                files = sorted(
                    p
                    for p in path.iterdir()
                    if p.is_file() and p.name.endswith((".db3", ".mcap", ".db3.zstd", ".mcap.zstd"))
                )
                if not files:
                    raise _err(
                        path,
                        "not a ROS 2 bag: no metadata.yaml and no .db3/.mcap storage files",
                    )
                self.common_notes.append(
                    f"no metadata.yaml: read the {plural(len(files), 'storage file')} directly"
                )
        else:
            files = [path]
        mode = str((info or {}).get("compression_mode") or "").lower()
        fmt = str((info or {}).get("compression_format") or "").lower()
        if mode in ("file", "message") and fmt != "zstd":
            raise _err(path, f"compression format {fmt!r} is not supported (only zstd)")
        for i, file in enumerate(files):
            self._open_storage(file, i, mode == "file")
        self.meta = info
        self._collect(info)
        self.notes = self.common_notes + self.notes
        version = (info or {}).get("version")
        self.details = {
            "version": version,
            "storage": ",".join(sorted(set(self.kinds))),
            "compression": f"zstd ({mode})" if mode in ("file", "message") else "none",
            "connections": sum(len(s.connections) for s in self.storages),
            "files": len(self.storages),
        }
        if info and info.get("ros_distro"):
            self.details["ros_distro"] = info.get("ros_distro")
        if isinstance(version, int) and version > 9:
            self.notes.append(f"metadata version {version} is newer than known (9): read anyway")

    def _open_storage(self, file: Path, i: int, file_compressed: bool) -> None:
        try:
            with file.open("rb") as fh:
                head = fh.read(64)
        except OSError as err:
            raise _err(file, f"cannot read ({err.strerror or err})") from None
        if not head:
            raise _err(file, "the storage file is empty (0 bytes)")
        if head.startswith(_LFS):
            raise _err(file, "is a Git LFS pointer, not the data (run `git lfs pull`)")
        work = Path(self._tmp.name) / f"{i:03d}"
        work.mkdir()
        src = file
        if head.startswith(_ZSTD_MAGIC) or file_compressed or file.suffix == ".zstd":
            src = work / "storage"
            self._decompress_file(file, src)
            with src.open("rb") as fh:
                head = fh.read(64)
        reader: Any
        try:
            if head.startswith(_SQLITE_MAGIC):
                kind = "sqlite3"
                if src == file:  # never open the user's .db3 itself: -shm/-wal would appear
                    src = work / "storage"
                    shutil.copyfile(file, src)
                    wal = file.with_name(file.name + "-wal")
                    if wal.is_file() and wal.stat().st_size > 0:
                        shutil.copyfile(wal, src.with_name(src.name + "-wal"))
                        self._checkpoint(src)
                        self.common_notes.append(
                            f"{wal.name}: its write-ahead log was applied to a temporary copy"
                        )
                reader = _SqliteStorage(src)
            elif head.startswith(_MCAP_MAGIC):
                kind = "mcap"
                reader = _McapStorage(src)
            else:
                raise _err(file, "not a ROS 2 storage file (neither sqlite3 nor MCAP)")
        except LogError as err:
            raise LogError(self._clean(str(err))) from err
        except Exception as err:
            msg = self._clean(str(err)) or type(err).__name__
            if "end magic" in msg or "Truncated" in msg:
                msg += " (the file is truncated, or its recording was not finished)"
            raise _err(file, f"cannot open the storage file: {msg}") from None
        self.storages.append(reader)
        self.kinds.append(kind)
        self.origins.append(file)

    def _decompress_file(self, file: Path, out: Path) -> None:
        import zstandard

        try:
            with file.open("rb") as fin, out.open("wb") as fout:
                zstandard.ZstdDecompressor().copy_stream(fin, fout)
        except zstandard.ZstdError as err:
            raise _err(file, f"is not a valid zstd-compressed file ({err})") from None

    @staticmethod
    def _checkpoint(db: Path) -> None:
        with contextlib.suppress(sqlite3.Error):
            conn = sqlite3.connect(str(db))
            try:
                conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            finally:
                conn.close()

    def _collect(self, info: dict[str, Any] | None) -> None:
        from rosbags.rosbag2.metadata import parse_qos

        meta_topics: dict[str, dict[str, Any]] = {}
        for item in (info or {}).get("topics_with_message_count") or []:
            tm = item.get("topic_metadata") if isinstance(item, dict) else None
            if isinstance(tm, dict) and "name" in tm:
                meta_topics[str(tm["name"])] = tm
                with contextlib.suppress(TypeError, ValueError):
                    self.meta_counts[str(tm["name"])] = int(item.get("message_count"))
        for s_no, storage in enumerate(self.storages):
            for conn in storage.connections:
                self._conns.setdefault(conn.topic, []).append((s_no, conn))
        for name, conns in sorted(self._conns.items()):
            types: dict[str, tuple[int, int]] = {}
            for _, c in conns:
                n, k = types.get(c.msgtype, (0, 0))
                types[c.msgtype] = (n + max(int(c.msgcount), 0), k + 1)
            msgtype = max(types, key=lambda t: types[t])
            notes: list[str] = []
            if len(types) > 1:
                others = ", ".join(t for t in types if t != msgtype)
                notes.append(f"connections of other types ({others}) skipped")
            conns[:] = [(s, c) for s, c in conns if c.msgtype == msgtype]
            known = all(int(c.msgcount) >= 0 for _, c in conns)
            count = sum(int(c.msgcount) for _, c in conns) if known else -1
            msgdef = next((c.msgdef for _, c in conns if c.msgdef.data.strip()), None)
            fmts = {c.ext.serialization_format for _, c in conns}
            mt = meta_topics.get(name)
            if mt is not None:
                fmts.add(str(mt.get("serialization_format", "cdr")))
                try:
                    meta_qos = parse_qos(mt.get("offered_qos_profiles") or [])
                except Exception:
                    meta_qos = None
                if meta_qos is not None and any(
                    c.ext.offered_qos_profiles != meta_qos for _, c in conns
                ):
                    self.qos_differs.add(name)
            bad = sorted(f for f in fmts if f != "cdr")
            problem = (
                f"serialization format {', '.join(repr(b) for b in bad)} is not supported "
                "(only 'cdr')"
                if bad
                else None
            )
            self.topics[name] = Topic(name, msgtype, count, msgdef, "", problem, notes)
        for name, mt in meta_topics.items():
            if name not in self.topics:
                self.topics[name] = Topic(name, str(mt.get("type", "?")), 0, None)

    def count_notes(self, name: str, count: int) -> list[str]:
        """Notes on a topic once its message count is known."""
        notes = []
        meta = self.meta_counts.get(name)
        if meta is not None and meta != count:
            notes.append(f"metadata.yaml counts {meta} messages, the storage files hold {count}")
        return notes

    def qos_note(self, counts: dict[str, int]) -> str | None:
        hit = sorted(t for t in self.qos_differs if counts.get(t, 0) > 0)
        if not hit:
            return None
        return (
            f"metadata.yaml's QoS profiles differ from the storage files' for {short_list(hit)}: "
            "rosbags' AnyReader returns no messages for such topics; the storage files were "
            "read directly"
        )

    # -- data

    def _decompressor(self) -> Any:
        if self._zstd is None:
            import zstandard

            self._zstd = zstandard.ZstdDecompressor()
        return self._zstd

    def _payload(self, data: bytes) -> bytes:
        """A message blob, zstd-decompressed when it is a zstd frame (message compression;
        a CDR payload always starts with 0x00)."""
        if data[:4] != _ZSTD_MAGIC:
            return bytes(data)
        import zstandard

        try:
            out: bytes = self._decompressor().decompress(data)
        except zstandard.ZstdError:
            try:
                out = self._decompressor().decompressobj().decompress(data)
            except zstandard.ZstdError as err:
                raise _err(self.display, f"a message does not decompress ({err})") from None
        return out

    def _payloads(self, datas: list[bytes]) -> list[bytes]:
        if not datas or (datas[0][:4] != _ZSTD_MAGIC and datas[-1][:4] != _ZSTD_MAGIC):
            return datas
        return [self._payload(d) for d in datas]

    def _all_times(self) -> dict[str, I64]:
        if self._times is not None:
            return self._times
        parts: dict[str, list[I64]] = {name: [] for name in self.topics}
        for s_no, (storage, kind) in enumerate(zip(self.storages, self.kinds, strict=True)):
            by_id = {
                c.id: name for name, conns in self._conns.items() for s, c in conns if s == s_no
            }
            if kind == "sqlite3":
                try:
                    per_conn = storage.scan_times()
                except Exception as err:
                    msg = self._clean(str(err)) or type(err).__name__
                    raise _err(
                        self.origins[s_no], f"cannot read the sqlite3 storage: {msg}"
                    ) from None
                for cid, name in by_id.items():
                    if cid in per_conn:
                        parts[name].append(per_conn[cid])
            else:
                for name, arr in self._mcap_times(storage, by_id).items():
                    parts[name].append(arr)
        self._times = {
            name: np.concatenate(p) if p else np.zeros(0, dtype=np.int64)
            for name, p in parts.items()
        }
        return self._times

    @staticmethod
    def _mcap_times(storage: _McapStorage, by_id: dict[int, str]) -> dict[str, I64]:
        out: dict[str, list[I64]] = {}
        for cid, arr in storage.times(set(by_id)).items():
            out.setdefault(by_id[cid], []).append(arr)
        return {k: np.concatenate(v) for k, v in out.items()}

    def times(self, topic: str) -> I64:
        return self._all_times()[topic]

    def first_raw(self, topic: str) -> bytes | None:
        try:
            return self._first_raw(topic)
        except LogError:
            raise
        except Exception as err:
            msg = self._clean(str(err)) or type(err).__name__
            raise _err(self.display, f"cannot read the storage ({msg})") from None

    def _first_raw(self, topic: str) -> bytes | None:
        for s_no, storage in enumerate(self.storages):
            conns = [c for s, c in self._conns.get(topic, []) if s == s_no and c.msgcount != 0]
            if not conns:
                continue
            if self.kinds[s_no] == "sqlite3":
                if self._times is not None and not any(c.id in storage.first_from for c in conns):
                    continue  # scanned: no message
                ids = ",".join(str(int(c.id)) for c in conns)
                start = min((storage.first_from.get(c.id, 0) for c in conns), default=0)
                row = storage.dbconn.execute(
                    f"SELECT data FROM messages WHERE topic_id IN ({ids}) AND id >= {int(start)} "
                    "ORDER BY id LIMIT 1"
                ).fetchone()
                if row is not None:
                    return self._payload(row[0])
            else:
                gen = storage.file.blocks([c.id for c in conns])
                try:
                    for _, block in gen:
                        return self._payload(bytes(block.raw(0)))
                finally:
                    gen.close()
        return None

    def iter_blocks(self, topics: list[str]) -> Iterator[tuple[str, Block]]:
        """Per storage file, one block per requested topic (MCAP: per chunk)."""
        for s_no, storage in enumerate(self.storages):
            wanted = {
                name: [c for s, c in self._conns.get(name, []) if s == s_no] for name in topics
            }
            wanted = {k: v for k, v in wanted.items() if v}
            if not wanted:
                continue
            if self.kinds[s_no] == "sqlite3":
                for name, conns in wanted.items():
                    try:
                        block = storage.fetch([int(c.id) for c in conns])
                    except Exception as err:
                        msg = self._clean(str(err)) or type(err).__name__
                        raise _err(
                            self.origins[s_no], f"cannot read the sqlite3 storage: {msg}"
                        ) from None
                    if not block.size:
                        continue
                    if block.size and (
                        block.data[:4] == _ZSTD_MAGIC
                        or bytes(block.raw(block.size - 1)[:4]) == _ZSTD_MAGIC
                    ):
                        datas = [self._payload(bytes(block.raw(i))) for i in range(block.size)]
                        block = block_from_payloads(block.times, datas)
                    yield name, block
            else:
                try:
                    yield from self._mcap_blocks(s_no, storage, wanted)
                except LogError:
                    raise
                except Exception as err:
                    msg = self._clean(str(err)) or type(err).__name__
                    raise _err(self.origins[s_no], f"cannot read the MCAP storage: {msg}") from None

    def _mcap_blocks(
        self, s_no: int, storage: _McapStorage, wanted: dict[str, list[Any]]
    ) -> Iterator[tuple[str, Block]]:
        owner = {c.id: name for name, conns in wanted.items() for c in conns}
        try:
            for cid, block in storage.file.blocks(owner):
                if block.size and (
                    bytes(block.raw(0)[:4]) == _ZSTD_MAGIC
                    or bytes(block.raw(block.size - 1)[:4]) == _ZSTD_MAGIC
                ):
                    datas = [self._payload(bytes(block.raw(i))) for i in range(block.size)]
                    block = block_from_payloads(block.times, datas)
                yield owner[cid], block
        except CorruptError as err:
            raise _err(self.origins[s_no], f"corrupt MCAP storage: {err}") from err


class _McapStorage:
    """A rosbag2 mcap storage file: `McapFile` (the MCAP reader's container) with the
    connections rosbag2 describes in its channels (type, definition, QoS metadata)."""

    def __init__(self, path: Path) -> None:
        from rosbags.interfaces import (
            Connection,
            ConnectionExtRosbag2,
            MessageDefinition,
            MessageDefinitionFormat,
        )
        from rosbags.rosbag2.metadata import parse_qos

        self.file = McapFile(path)
        fmts = {"ros2msg": MessageDefinitionFormat.MSG, "ros2idl": MessageDefinitionFormat.IDL}
        counts = self.file.stats.channel_message_counts if self.file.stats else None
        self.connections = []
        for cid, ch in sorted(self.file.channels.items()):
            schema = self.file.schemas.get(ch.schema_id)
            fmt = fmts.get(schema.encoding) if schema is not None else None
            msgdef = MessageDefinition(
                fmt or MessageDefinitionFormat.NONE,
                schema.data.decode("utf-8", "replace") if fmt and schema is not None else "",
            )
            qos = parse_qos(ch.metadata.get("offered_qos_profiles", "") or [])
            self.connections.append(
                Connection(
                    cid,
                    ch.topic,
                    schema.name if schema is not None else "",
                    msgdef,
                    "",
                    -1 if counts is None else counts.get(cid, 0),
                    ConnectionExtRosbag2(ch.message_encoding, qos),
                    self,
                )
            )

    def close(self) -> None:
        self.file.close()

    def times(self, ids: set[int]) -> dict[int, I64]:
        """Log times of channels `ids`: the message index records (no chunk is decompressed),
        else the whole file."""
        f = self.file
        parts: dict[int, list[I64]] = {}
        if f.indexed and all(c.message_index_offsets for c in f.chunks):
            for c in f.chunks:
                for cid, off in c.message_index_offsets.items():
                    got = f.message_index(off, cid) if cid in ids else None
                    if got is not None:
                        parts.setdefault(cid, []).append(got[0])
        else:
            for cid, block in f.blocks(ids if f.indexed else None):
                if cid in ids:
                    parts.setdefault(cid, []).append(block.times)
        return {cid: np.concatenate(p) for cid, p in parts.items()}


@contextlib.contextmanager
def _open(path: Path) -> Iterator[_Bag]:
    path = Path(path)
    if not path.exists():
        raise _err(path, "no such file or directory")
    if path.is_file() and path.name == "metadata.yaml":
        path = path.parent
    bag: _Bag
    if path.is_dir():
        bag = _Ros2Bag(path)
    else:
        try:
            with path.open("rb") as fh:
                head = fh.read(64)
        except OSError as err:
            raise _err(path, f"cannot read ({err.strerror or err})") from None
        if not head:
            raise _err(path, "the file is empty (0 bytes)")
        if head.startswith(_LFS):
            raise _err(path, "is a Git LFS pointer, not the log itself (run `git lfs pull`)")
        if head.startswith(b"#ROSBAG"):
            bag = _Ros1Bag(path)
        elif head.startswith((_SQLITE_MAGIC, _MCAP_MAGIC, _ZSTD_MAGIC)):
            bag = _Ros2Bag(path)
        elif path.suffix == ".bag":
            raise _err(path, "not a ROS 1 bag (no '#ROSBAG V2.0' header)")
        else:
            raise _err(path, "not a ROS bag (neither a ROS 1 .bag nor a ROS 2 storage file)")
    try:
        yield bag
    finally:
        bag.close()


# =============================================================================== inspect


def inspect_bag(path: Path) -> LogInfo:
    """Topics, types, counts, log-time spans, rates, jitter and numeric field paths of a bag
    (log times only: no payload is decoded except one message per ROS 2 topic, which checks
    the type definition)."""
    path = Path(path)
    with _open(path) as bag:
        types = Types(bag.ros1)
        infos: list[TopicInfo] = []
        total = 0
        decodable = 0
        problems: list[str] = []
        starts: list[int] = []
        ends: list[int] = []
        counts: dict[str, int] = {}
        for name in sorted(bag.topics):
            tp = bag.topics[name]
            times = bag.times(name)
            count = int(times.size)
            total += count
            notes = list(tp.notes) + bag.count_notes(name, count)
            if name in bag.qos_differs and count:
                notes.append(_QOS_TOPIC_NOTE)
            counts[name] = count
            fields: list[str] = []
            if tp.problem:
                notes.append(tp.problem)
                problems.append(f"{name}: {tp.problem}")
            else:
                need_test = not bag.ros1 or _ros1_suspect(types, tp)
                first = bag.first_raw(name) if count and need_test else None
                decoder, note = types.choose(tp, first)
                if note:
                    notes.append(note)
                if decoder is None and count:
                    problems.append(f"{name}: {note}")
                elif count:
                    decodable += 1
                # the fields of the definition a reader would use, decodable or not (the same
                # list whatever way the log is opened: inspect_mcap decodes no payload)
                listed_by = decoder or next(iter(types.candidates(tp)[0]), None)
                if listed_by is not None:
                    try:
                        listing = rf.numeric_fields(listed_by.fielddefs, tp.msgtype, bag.ros1)
                    except rf.PathError as err:
                        listing = ([], [], [])
                        notes.append(f"fields not listed ({err})")
                    fields, more = rf.listed(name, *listing)
                    notes += more
            rate, jitter = rate_and_jitter(times)
            if count:
                starts.append(int(times.min()))
                ends.append(int(times.max()))
            infos.append(
                TopicInfo(
                    name=name,
                    type=tp.msgtype,
                    count=count,
                    start_ns=int(times.min()) if count else None,
                    end_ns=int(times.max()) if count else None,
                    rate_hz=rate,
                    jitter=jitter,
                    numeric_fields=fields,
                    note="; ".join(notes) if notes else None,
                )
            )
        if total == 0:
            names = short_list(sorted(bag.topics)) if bag.topics else "no topics"
            raise _err(path, f"the bag holds no messages ({names})")
        if decodable == 0:
            raise _err(path, "no topic of the bag can be decoded: " + "; ".join(problems))
        notes = list(bag.notes)
        if (qnote := bag.qos_note(counts)) is not None:
            notes.append(qnote)
        if (dnote := types.defaulted_note()) is not None:
            notes.append(dnote)
        start, end = min(starts), max(ends)
        if start < EPOCH_NEAR_NS:
            notes.append(
                f"log times start {fmt_ns(start)} after the epoch: relative or simulated "
                "time, not wall-clock time"
            )
        if bag.meta is not None:
            note = _metadata_span_note(bag.meta, start, end)
            if note:
                notes.append(note)
        return LogInfo(
            path=str(path),
            format=bag.fmt,
            start_ns=start,
            end_ns=end,
            topics=infos,
            notes=notes,
            details=dict(bag.details),
        )


def _ros1_suspect(types: Types, tp: Topic) -> bool:
    """A ROS 1 definition that needs a test decode (empty, or not matching its md5)."""
    if tp.msgdef is None or not tp.msgdef.data.strip():
        return True
    emb = types.embedded(tp.msgtype, tp.msgdef)
    return isinstance(emb, str) or ros1_md5(emb, tp.msgtype) != tp.digest


def _metadata_span_note(meta: dict[str, Any], start: int, end: int) -> str | None:
    try:
        m_start = int(meta["starting_time"]["nanoseconds_since_epoch"])
        m_dur = int(meta["duration"]["nanoseconds"])
    except (KeyError, TypeError, ValueError):
        return None
    tol = min(10**6, max(1, (end - start) // 100))  # 1 ms, or 1 % of a very short span
    if abs(m_start - start) > tol or abs(m_start + m_dur - end) > tol:
        return (
            f"metadata.yaml's time span ({m_start} ns + {m_dur} ns) does not match the "
            f"messages ({start} … {end} ns); the messages' times are used"
        )
    return None


# =============================================================================== read


def read_bag(path: Path, requests: list[SignalRequest], *, fast: bool = True) -> dict[str, Series]:
    """Extract the requested signals (only their topics are decoded), each sorted by its time
    stamps (stable). `fast=False` decodes every message with rosbags (the reference path)."""
    path = Path(path)
    with _open(path) as bag:
        by_topic: dict[str, list[SignalRequest]] = {}
        for req in requests:
            by_topic.setdefault(req.path.topic, []).append(req)
        unknown = [t for t in by_topic if t not in bag.topics]
        if unknown:
            have = [
                f"{t} ({bag.topics[t].msgtype}"
                + (f", {bag.topics[t].count})" if bag.topics[t].count >= 0 else ")")
                for t in sorted(bag.topics)
            ]
            raise _err(
                path,
                f"no topic {', '.join(unknown)} in this bag; topics: "
                + (short_list(have, 30) if have else "none"),
            )
        types = Types(bag.ros1)
        reads = {
            t: _plan(path, bag, types, bag.topics[t], reqs, fast) for t, reqs in by_topic.items()
        }
        for topic, block in bag.iter_blocks(list(reads)):
            reads[topic].add(block)
        out: dict[str, Series] = {}
        for tr in reads.values():
            out.update(tr.finish())
        for series in out.values():
            series.notes.extend(bag.common_notes)
        return {req.name: out[req.name] for req in requests}


def _plan(
    path: Path, bag: _Bag, types: Types, topic: Topic, requests: list[SignalRequest], fast: bool
) -> TopicRead:
    name = topic.name
    if topic.problem:
        raise _err(path, f"topic {name} ({topic.msgtype}) cannot be read: {topic.problem}")
    first = bag.first_raw(name) if topic.count != 0 else None
    if first is None:
        raise _err(path, f"topic {name} ({topic.msgtype}) has no messages")
    decoder, note = types.choose(topic, first)
    if decoder is None:
        raise _err(path, f"topic {name} ({topic.msgtype}) {note}")
    tr = TopicRead(str(path), topic, decoder, requests, fast)
    if note:
        tr.notes.append(note)
    if name in bag.qos_differs:
        tr.notes.append(_QOS_TOPIC_NOTE)
    if name in types.defaulted:
        tr.notes.append(f"decoded with the default {types.default_name} typestore (no definition)")
    tr.notes += topic.notes
    return tr

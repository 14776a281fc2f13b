"""ROS 1 bags (v2.0; uncompressed, bz2 or lz4 chunks) as a container for the ROS layer.

The bag's own index (connection, chunk-info and index-data records) is read with numpy, so counts
and log times need no payload; chunks are decompressed once per read and message records are
located by offset (their headers are checked against the index, vectorized), then handed to
`ros.columns` as blocks. rosbags' reader yields message by message in Python: on the 1-hour log
it takes 190 s for the container alone where this path reads the signals in 7 s
(`bench/bench_readers.py --container`).
"""

from __future__ import annotations

import bz2
import struct
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.errors import LogError
from slpv_cli.io.messages import BAG_MAGIC, I64, U8
from slpv_cli.io.ros.columns import Block, Container, majority_type, plural
from slpv_cli.io.ros.columns import path_error as _err
from slpv_cli.io.ros.fields import short_list
from slpv_cli.io.ros.locate import gather
from slpv_cli.io.ros.typesys import Topic

# ROS 1 record ops
_OP_MSGDATA, _OP_BAGHEADER, _OP_IDXDATA = 2, 3, 4
_OP_CHUNK, _OP_CHUNK_INFO, _OP_CONNECTION = 5, 6, 7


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


class Ros1Bag(Container):
    """A ROS 1 bag v2.0, indexed: connections, chunk infos and per-chunk index data."""

    fmt = "ros1bag"
    ros1 = True

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.size = path.stat().st_size
        self.f = path.open("rb")
        try:
            self._read_index()
        except LogError:
            self.f.close()
            raise
        except _TruncatedError as err:
            self.f.close()
            raise _err(path, f"truncated ROS 1 bag ({err}); the file was cut short") from err
        except (struct.error, ValueError, KeyError, IndexError, OSError) as err:
            self.f.close()
            raise _err(path, f"damaged ROS 1 bag ({type(err).__name__}: {err})") from err

    def close(self) -> None:
        self.f.close()

    def _read(self, n: int) -> bytes:
        at = self.f.tell()
        data = self.f.read(n)
        if len(data) != n:
            raise _TruncatedError(f"{n} bytes expected at byte {at}, {len(data)} left")
        return data

    def _record(self, expect: int) -> tuple[dict[str, bytes], int]:
        """Read a record header; return its fields and the data length (data not read)."""
        (hlen,) = struct.unpack("<I", self._read(4))
        if hlen > self.size:
            raise ValueError(f"record header of {hlen} bytes at byte {self.f.tell() - 4}")
        hb = self._read(hlen)
        fields = {k: hb[a:b] for k, (a, b) in _parse_fields(hb).items()}
        (dlen,) = struct.unpack("<I", self._read(4))
        op = fields.get("op", b"\xff")[:1]
        if op != bytes([expect]):
            raise ValueError(f"record op {op!r} where {expect} was expected")
        return fields, dlen

    def _read_index(self) -> None:
        from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
        from rosbags.rosbag1.reader import normalize
        from rosbags.typesys.msg import normalize_msgtype

        magic = self.f.readline(64)
        if not magic.startswith(b"#ROSBAG V2.0"):
            if magic.startswith(BAG_MAGIC):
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
            infos.append((chunk_pos, dict(struct.iter_unpack("<II", self._read(dlen)))))
        # chunks, each followed by its index data records
        self.chunks: list[tuple[str, int, int, int]] = []  # compression, data pos, len, size
        per_conn: dict[int, list[tuple[np.ndarray, int]]] = {cid: [] for cid in conns}
        dtype = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("off", "<u4")])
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
            self.f.seek(data_pos + dlen)
            for _ in range(len(counts)):
                rec, dlen = self._record(_OP_IDXDATA)
                (cid,) = struct.unpack("<I", rec["conn"])
                (count,) = struct.unpack("<I", rec["count"])
                if dlen != 12 * count:
                    raise ValueError(f"index data of connection {cid} has a wrong size")
                entries = np.frombuffer(self._read(dlen), dtype=dtype)
                per_conn.setdefault(cid, []).append((entries, chunk_no))
        compressions = {c for c, *_ in self.chunks}
        if unknown := compressions - {"none", "bz2", "lz4"}:
            raise _err(self.path, f"chunk compression {sorted(unknown)} is not supported")
        self.details.update(
            compression=",".join(sorted(compressions)) or "none",
            chunks=len(self.chunks),
            connections=len(conns),
        )
        # per topic: index entries of all its connections
        self._entries: dict[str, tuple[I64, npt.NDArray[np.int32], I64, I64]] = {}
        by_topic: dict[str, list[int]] = {}
        for cid, c in conns.items():
            by_topic.setdefault(c["topic"], []).append(cid)
        for topic, cids in sorted(by_topic.items()):
            types: Counter[str] = Counter()
            for cid in cids:
                types[conns[cid]["type"]] += sum(e.size for e, _ in per_conn[cid])
            msgtype, notes = majority_type(types)
            same = [cid for cid in cids if conns[cid]["type"] == msgtype]
            parts = [(e, k, cid) for cid in same for e, k in per_conn.get(cid, [])]
            sizes = np.array([e.size for e, _, _ in parts], dtype=np.int64)
            entries = np.concatenate([e for e, _, _ in parts]) if parts else np.zeros(0, dtype)
            times = entries["sec"].astype(np.int64) * 10**9 + entries["nsec"].astype(np.int64)
            order = np.argsort(times, kind="stable")
            self._entries[topic] = (
                times[order],
                np.repeat(np.array([k for _, k, _ in parts], dtype=np.int32), sizes)[order],
                entries["off"].astype(np.int64)[order],
                np.repeat(np.array([c for _, _, c in parts], dtype=np.int64), sizes)[order],
            )
            src = next((conns[c] for c in same if conns[c]["msgdef"]), conns[same[0]])
            msgdef = MessageDefinition(MessageDefinitionFormat.MSG, src["msgdef"])
            self.topics[topic] = Topic(topic, msgtype, order.size, msgdef, src["md5"], notes=notes)
        multi = [t for t, c in by_topic.items() if len(c) > 1]
        for t in multi:
            self.topics[t].notes.append(f"{len(by_topic[t])} connections, merged")
        if multi:
            self.notes.append(
                f"{plural(len(multi), 'topic')} recorded over several connections, "
                f"merged: {short_list(sorted(multi))}"
            )

    def all_times(self) -> dict[str, I64]:
        return {topic: entries[0] for topic, entries in self._entries.items()}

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
            raise _err(self.path, f"chunk {chunk_no} does not decompress ({err})") from err
        if len(data) != usize:
            raise _err(self.path, f"chunk {chunk_no}: {len(data)} bytes where {usize} expected")
        return bytes(data)

    def _records(
        self, data: bytes, offsets: I64, conn_ids: I64, times: I64, chunk_no: int
    ) -> tuple[I64, I64]:
        """Payload starts and lengths of the message records at `offsets` (vectorized, with
        every header checked against the index; odd records one by one)."""
        starts, lengths, hlen = np.zeros((3, offsets.size), dtype=np.int64)
        todo = np.ones(offsets.size, dtype=np.bool_)
        buf = np.frombuffer(data, dtype=np.uint8)
        size = len(data)
        inside = offsets + 4 <= size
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
            good = np.ones(idx.size, dtype=np.bool_)
            ref = np.frombuffer(hb, dtype=np.uint8)
            for j in sorted(set(range(h)) - set(range(c0, c1)) - set(range(t0, t1))):
                good &= buf[o + 4 + j] == ref[j]  # the header bytes other than conn and time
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
            raise _err(self.path, f"damaged chunk {chunk_no} ({err})") from err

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
            for part in np.split(order, bounds):  # each in index order (the sort is stable)
                if part.size:
                    per_chunk.setdefault(int(chunk_nos[part[0]]), []).append((topic, part))
        for chunk_no in sorted(per_chunk):
            data = self._chunk(chunk_no)
            for topic, sel in per_chunk[chunk_no]:
                times, _, offsets, ids = self._entries[topic]
                starts, lengths = self._records(data, offsets[sel], ids[sel], times[sel], chunk_no)
                yield topic, Block(data, starts, lengths, times[sel])

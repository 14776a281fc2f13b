"""ROS 2 bag folders (metadata.yaml + .db3 / .mcap storage files, split bags, zstd file or
message compression, old and new metadata versions), a folder of storage files without
metadata.yaml, or a single .db3 / .mcap file, as a container for the ROS layer.

The storage files are read *directly*, topic by topic: rosbags' folder reader matches
metadata.yaml's QoS against the storage's and silently yields nothing when they differ. sqlite
files: log times and payloads are aggregated inside SQLite (group_concat), not fetched row by
row (rosbags' storage reader takes 54 s for the container alone on the 1-hour log, this path
5 s for the signals: `bench/bench_readers.py --container`); they are read from a temporary copy
(reading a .db3 in place can leave -shm/-wal files beside it; a non-empty -wal is applied to the
copy). mcap files: the MCAP reader's container (`mcap_file.McapFile`). zstd-compressed files are
decompressed into the temporary folder, zstd-compressed messages one by one.
"""

from __future__ import annotations

import contextlib
import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path, PurePath
from typing import Any, NamedTuple, cast

import numpy as np

from slpv_cli.errors import LogError
from slpv_cli.io.mcap_file import CorruptError, McapFile
from slpv_cli.io.messages import I64, LFS_PREFIX, MCAP_MAGIC, SQLITE_MAGIC, ZSTD_MAGIC, read_head
from slpv_cli.io.ros.columns import Block, Container, block_from_payloads, majority_type, plural
from slpv_cli.io.ros.columns import path_error as _err
from slpv_cli.io.ros.fields import short_list
from slpv_cli.io.ros.typesys import Topic

_DEFINITION_FORMATS = ("ros2msg", "ros2idl")
_ENDS = (".db3", ".mcap", ".db3.zstd", ".mcap.zstd")  # storage files (of a folder without metadata)


class _Conn(NamedTuple):
    """A storage file's connection: its definition (a rosbags MessageDefinition: ros2msg /
    ros2idl text, else none), serialization format, QoS profiles, message count (-1: unknown)."""

    id: int
    topic: str
    msgtype: str
    msgdef: Any
    fmt: str
    qos: Any
    msgcount: int = -1


def _connection(
    cid: Any,
    topic: Any,
    msgtype: Any,
    fmt: Any,
    qos: Any,
    definition: tuple[str, str],
    count: int = -1,
) -> _Conn:
    """The `_Conn` of fields as stored (converted here; QoS profiles as text or a list)."""
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
    from rosbags.rosbag2.metadata import parse_qos

    formats = {"ros2msg": MessageDefinitionFormat.MSG, "ros2idl": MessageDefinitionFormat.IDL}
    encoding, text = definition
    msgdef = MessageDefinition(formats.get(encoding, MessageDefinitionFormat.NONE), text)
    return _Conn(int(cid), str(topic), str(msgtype), msgdef, str(fmt), parse_qos(qos or []), count)


class _SqliteStorage:
    """A rosbag2 sqlite3 storage file, opened read-only (``immutable=1``): its topics and
    definitions (message counts would need a full scan and are left to the readers)."""

    indexed = True

    def __init__(self, path: Path) -> None:
        import apsw

        self.path = path
        self.first_from: dict[int, int] = {}  # connection → a rowid at or before its first message
        self.scanned = False  # `times` ran (and filled `first_from`)
        self.dbconn: Any = apsw.Connection(
            f"file:{path}?immutable=1", flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI
        )
        try:
            query = "SELECT name FROM sqlite_master WHERE type='table'"
            tables = {r[0] for r in self.dbconn.execute(query)}
            if not {"messages", "topics"} <= tables:
                raise ValueError("the database has no 'messages' and 'topics' tables")
            cols = {r[1] for r in self.dbconn.execute("PRAGMA table_info(topics)")}
            qcol = "offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
            defs: dict[str, tuple[str, str]] = {}
            if "message_definitions" in tables:
                for name, enc, text, _ in self.dbconn.execute(
                    "SELECT topic_type, encoding, encoded_message_definition, "
                    "type_description_hash FROM message_definitions ORDER BY id"
                ):
                    if enc in _DEFINITION_FORMATS and name not in defs:
                        defs[name] = (enc, text or "")
            self.connections = [
                _connection(cid, name, typ, fmt, qos, defs.get(str(typ), ("", "")))
                for cid, name, typ, fmt, qos in self.dbconn.execute(
                    f"SELECT id, name, type, serialization_format, {qcol} FROM topics ORDER BY id"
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

    def _ranges(self, query: str) -> Iterator[tuple[int, Any]]:
        """(range start, row) of an aggregate `query` (count(*) first) over rowid ranges
        [a, b) small enough for SQLite's length limit (shrunk on TooBigError); ranges without
        a row are skipped."""
        import apsw

        lo, hi = self.dbconn.execute("SELECT min(id), max(id) FROM messages").fetchone()
        if lo is None:
            return
        step, a = 1 << 20, int(lo)
        while a <= int(hi):
            b = min(a + step, int(hi) + 1)
            try:
                row = self.dbconn.execute(query, (a, b)).fetchone()
            except apsw.TooBigError:
                if step == 1:
                    raise
                step = max(1, step // 16)
                continue
            if row[0]:
                yield a, row
                a = b
            else:
                a = self._next_id(b)

    def fetch(self, ids: list[int]) -> Block:
        """Log times and payloads of the messages of connections `ids`, in rowid order,
        aggregated inside SQLite per `_ranges` (group_concat over an ordered subquery: the
        columns of one aggregate step come from the same row, so they stay aligned): ~3x faster
        than fetching millions of rows. Checked against the lengths; on doubt, row by row."""
        where = f"topic_id IN ({','.join(str(int(i)) for i in ids)})"
        if self.dbconn.execute("PRAGMA encoding").fetchone()[0] != "UTF-8":
            return self._fetch_rows(where)
        query = (
            "SELECT count(*), group_concat(timestamp, ','), group_concat(length(data), ','), "
            "CAST(group_concat(data, x'') AS BLOB) FROM (SELECT timestamp, data FROM messages "
            f"WHERE {where} AND id >= ? AND id < ? ORDER BY id)"
        )
        times: list[I64] = [np.zeros(0, np.int64)]
        lengths: list[I64] = [np.zeros(0, np.int64)]
        blobs: list[bytes] = []
        for _, (count, stamps, sizes, blob) in self._ranges(query) if ids else ():
            ts = np.fromstring(stamps, dtype=np.int64, sep=",")
            ln = np.fromstring(sizes, dtype=np.int64, sep=",")
            if ts.size != count or ln.size != count or int(ln.sum()) != len(blob or b""):
                return self._fetch_rows(where)
            times.append(ts)
            lengths.append(ln)
            blobs.append(blob or b"")
        return Block.of(b"".join(blobs), np.concatenate(lengths), np.concatenate(times))

    def first(self, ids: list[int]) -> bytes | None:
        """The payload of the first message of connections `ids` (none if a scan of the times
        found none)."""
        if self.scanned and not any(c in self.first_from for c in ids):
            return None
        start = min((self.first_from.get(c, 0) for c in ids), default=0)
        row = self.dbconn.execute(
            f"SELECT data FROM messages WHERE topic_id IN ({','.join(str(int(c)) for c in ids)}) "
            f"AND id >= {int(start)} ORDER BY id LIMIT 1"
        ).fetchone()
        return None if row is None else bytes(row[0])

    def read(self, groups: list[list[int]]) -> Iterator[tuple[int, Block]]:
        """Per group of connections (a topic's), their messages as one block."""
        for ids in groups:
            if (block := self.fetch(ids)).size:
                yield ids[0], block

    def times(self, wanted: set[int]) -> dict[int, I64]:
        """Log times of every connection in one pass over the table (rowid order); remembers
        the rowid range where each connection's first message is (all connections are
        scanned: `wanted` only names those the caller needs)."""
        query = (
            "SELECT count(*), group_concat(topic_id, ','), group_concat(timestamp, ',') FROM "
            "(SELECT topic_id, timestamp FROM messages WHERE id >= ? AND id < ? ORDER BY id)"
        )
        ids: list[I64] = [np.zeros(0, np.int64)]
        times: list[I64] = [np.zeros(0, np.int64)]
        for a, row in self._ranges(query):
            tid = np.fromstring(row[1], dtype=np.int64, sep=",")
            ts = np.fromstring(row[2], dtype=np.int64, sep=",")
            if tid.size != row[0] or ts.size != row[0]:
                raise ValueError("unexpected timestamps in the messages table")
            small = tid.min() >= 0 and tid.max() < 1 << 20
            for cid in (np.flatnonzero(np.bincount(tid)) if small else np.unique(tid)).tolist():
                self.first_from.setdefault(int(cid), a)
            ids.append(tid)
            times.append(ts)
        all_ids, all_ts = np.concatenate(ids), np.concatenate(times)
        self.scanned = True
        if len(self.first_from) <= 16:
            return {cid: all_ts[all_ids == cid] for cid in self.first_from}
        order = np.argsort(all_ids, kind="stable")
        ids_sorted = all_ids[order]
        cuts = {cid: np.searchsorted(ids_sorted, [cid, cid + 1]) for cid in self.first_from}
        return {cid: all_ts[order[a:b]] for cid, (a, b) in cuts.items()}

    def _fetch_rows(self, where: str) -> Block:
        rows = self.dbconn.execute(
            f"SELECT timestamp, data FROM messages WHERE {where} ORDER BY id"
        ).fetchall()
        return block_from_payloads([r[0] for r in rows], [bytes(r[1]) for r in rows])


class Ros2Bag(Container):
    """A ROS 2 bag folder (or loose storage files), read storage file by storage file."""

    fmt = "ros2bag"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.storages: list[_SqliteStorage | _McapStorage] = []
        self.kinds: list[str] = []
        self.origins: list[Path] = []  # the user's file of each storage
        self.meta_counts: dict[str, int] = {}
        self._tmp = tempfile.TemporaryDirectory(prefix="slpv-ros2bag-")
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

    def _metadata(self, meta: Path) -> dict[str, Any]:
        from ruamel.yaml import YAML
        from ruamel.yaml.error import YAMLError

        try:
            text = meta.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise _err(meta, f"cannot read metadata.yaml ({err})") from err
        if text.startswith(LFS_PREFIX.decode()):
            raise _err(meta, "is a Git LFS pointer, not the metadata (run `git lfs pull`)")
        try:
            doc = YAML(typ="safe").load(text)
        except YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(err, "problem", None) or str(err).splitlines()[0]
            raise _err(meta, f"metadata.yaml is not valid YAML: {problem}{where}") from err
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
                # old metadata prefixes the folder name ("bag/bag_0.db3")
                cands = [(path / PurePath(str(r)).name, path / str(r)) for r in rel]
                hits = [next((c for c in pair if c.is_file()), None) for pair in cands]
                if missing := [str(r) for r, hit in zip(rel, hits, strict=True) if hit is None]:
                    raise _err(path, f"storage files of metadata.yaml are missing: {missing}")
                files = [hit for hit in hits if hit is not None]
            else:
                files = sorted(p for p in path.iterdir() if p.is_file() and p.name.endswith(_ENDS))
                if not files:
                    raise _err(
                        path, "not a ROS 2 bag: no metadata.yaml and no .db3/.mcap storage files"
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
        head = read_head(file, what="the data", empty="the storage file is empty (0 bytes)")
        work = Path(self._tmp.name) / f"{i:03d}"
        work.mkdir()
        src = file
        if head.startswith(ZSTD_MAGIC) or file_compressed or file.suffix == ".zstd":
            import zstandard

            src = work / "storage"
            try:
                with file.open("rb") as fin, src.open("wb") as fout:
                    zstandard.ZstdDecompressor().copy_stream(fin, fout)
            except zstandard.ZstdError as err:
                raise _err(file, f"is not a valid zstd-compressed file ({err})") from err
            with src.open("rb") as fh:
                head = fh.read(64)
        with self._errors(file, "cannot open the storage file"):
            if head.startswith(SQLITE_MAGIC):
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
                self.storages.append(_SqliteStorage(src))
            elif head.startswith(MCAP_MAGIC):
                self.storages.append(_McapStorage(src))
            else:
                raise _err(file, "not a ROS 2 storage file (neither sqlite3 nor MCAP)")
        self.kinds.append("sqlite3" if head.startswith(SQLITE_MAGIC) else "mcap")
        self.origins.append(file)

    @staticmethod
    def _checkpoint(db: Path) -> None:
        with contextlib.suppress(sqlite3.Error), contextlib.closing(sqlite3.connect(db)) as conn:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")

    def _collect(self, info: dict[str, Any] | None) -> None:
        from rosbags.rosbag2.metadata import parse_qos

        meta_topics: dict[str, dict[str, Any]] = {}
        for item in (info or {}).get("topics_with_message_count") or []:
            tm = item.get("topic_metadata") if isinstance(item, dict) else None
            if isinstance(tm, dict) and "name" in tm:
                meta_topics[str(tm["name"])] = tm
                with contextlib.suppress(TypeError, ValueError):
                    self.meta_counts[str(tm["name"])] = int(item.get("message_count"))
        by_topic: dict[str, list[tuple[int, Any]]] = {}  # topic → (storage no, connection)
        for s_no, storage in enumerate(self.storages):
            for conn in storage.connections:
                by_topic.setdefault(conn.topic, []).append((s_no, conn))
        for name, conns in sorted(by_topic.items()):
            types: dict[str, tuple[int, int]] = {}
            for _, c in conns:
                n, k = types.get(c.msgtype, (0, 0))
                types[c.msgtype] = (n + max(c.msgcount, 0), k + 1)
            msgtype, notes = majority_type(types)
            conns[:] = [(s, c) for s, c in conns if c.msgtype == msgtype]
            self._owner.update({(s, c.id): name for s, c in conns})
            known = all(c.msgcount >= 0 for _, c in conns)
            count = sum(c.msgcount for _, c in conns) if known else -1
            msgdef = next((c.msgdef for _, c in conns if c.msgdef.data.strip()), None)
            fmts = {c.fmt for _, c in conns}
            if (mt := meta_topics.get(name)) is not None:
                fmts.add(str(mt.get("serialization_format", "cdr")))
                with contextlib.suppress(Exception):  # unreadable QoS: nothing to compare
                    meta_qos = parse_qos(mt.get("offered_qos_profiles") or [])
                    if any(c.qos != meta_qos for _, c in conns):
                        self.qos_differs.add(name)
            bad = ", ".join(repr(f) for f in sorted(fmts) if f != "cdr")
            problem = f"serialization format {bad} is not supported (only 'cdr')" if bad else None
            self.topics[name] = Topic(name, msgtype, count, msgdef, "", problem, notes)
        for name, mt in meta_topics.items():  # in metadata.yaml only
            self.topics.setdefault(name, Topic(name, str(mt.get("type", "?")), 0, None))

    def count_notes(self, name: str, count: int) -> list[str]:
        if (meta := self.meta_counts.get(name)) is None or meta == count:
            return []
        return [f"metadata.yaml counts {meta} messages, the storage files hold {count}"]

    def qos_note(self, counts: dict[str, int]) -> str | None:
        if not (hit := sorted(t for t in self.qos_differs if counts.get(t, 0) > 0)):
            return None
        return (
            f"metadata.yaml's QoS profiles differ from the storage files' for {short_list(hit)}: "
            "rosbags' AnyReader returns no messages for such topics; the storage files were "
            "read directly"
        )

    @cached_property
    def _decompressor(self) -> Any:
        import zstandard

        return zstandard.ZstdDecompressor()

    def _payload(self, data: bytes) -> bytes:
        """A message blob, zstd-decompressed when it is a zstd frame (message compression;
        a CDR payload always starts with 0x00)."""
        if data[:4] != ZSTD_MAGIC:
            return bytes(data)
        import zstandard

        try:
            return cast(bytes, self._decompressor.decompress(data))
        except zstandard.ZstdError:
            try:
                return cast(bytes, self._decompressor.decompressobj().decompress(data))
            except zstandard.ZstdError as err:
                raise _err(self.display, f"a message does not decompress ({err})") from err

    @contextlib.contextmanager
    def _errors(self, file: Path, doing: str) -> Iterator[None]:
        """Any error with storage file `file` as one LogError naming it (the user's file, not
        our temporary copy), e.g. "`file`: `doing`: why"."""
        try:
            yield
        except LogError as err:
            raise LogError(self._clean(str(err))) from err
        except CorruptError as err:
            raise _err(file, f"corrupt MCAP storage: {err}") from err
        except Exception as err:
            msg = self._clean(str(err)) or type(err).__name__
            if "end magic" in msg or "Truncated" in msg:
                msg += " (the file is truncated, or its recording was not finished)"
            raise _err(file, f"{doing}: {msg}") from err

    def _reading(self, s_no: int) -> contextlib.AbstractContextManager[None]:
        return self._errors(self.origins[s_no], f"cannot read the {self.kinds[s_no]} storage")

    def _payloads(self, block: Block) -> Block:
        """Message-compressed payloads decompressed."""
        if not block.size or ZSTD_MAGIC not in (block.raw(0)[:4], block.raw(block.size - 1)[:4]):
            return block
        datas = [self._payload(bytes(block.raw(i))) for i in range(block.size)]
        return block_from_payloads(block.times, datas)


class _McapStorage(McapFile):
    """A rosbag2 mcap storage file: `McapFile` (the MCAP reader's container) with the
    connections rosbag2 describes in its channels (type, definition, QoS metadata)."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        counts = self.stats.channel_message_counts if self.stats else None
        self.connections = []
        for cid, ch in sorted(self.channels.items()):
            schema = self.schemas.get(ch.schema_id)
            name = schema.name if schema is not None else ""
            definition = ("", "")
            if schema is not None and schema.encoding in _DEFINITION_FORMATS:
                definition = (schema.encoding, schema.data.decode("utf-8", "replace"))
            qos = ch.metadata.get("offered_qos_profiles", "")
            count = -1 if counts is None else counts.get(cid, 0)
            self.connections.append(
                _connection(cid, ch.topic, name, ch.message_encoding, qos, definition, count)
            )

"""MCAP logs: `inspect_mcap` (topics, counts, rates, field paths) and `read_mcap` (signals).

Supported messages: ROS 2 CDR (schema encoding ros2msg or ros2idl, decoded through the ROS
layer `ros/`: the schema's definition, else the default ROS 2 typestore) and JSON (schema
jsonschema or none; `mcap_json`); chunks uncompressed, zstd or lz4; indexed files (summary with
chunk indexes) and unindexed ones (read in file order). Channels with other encodings
(protobuf, flatbuffer, ros1, ...) are listed with a note and skipped; requesting one of them
is a LogError. The container is `mcap_file.McapFile` (the `mcap` library parses it; a compiled
scan finds the message records in the chunks); the payloads go through `ros.columns`, the step
every message-log reader shares (same fields, same policies).

Inspecting an indexed file reads only the summary section plus, per channel, the message index
records of a bounded number of chunks (about 200 k times per channel at most, spread over the
file; the first / last chunks by time give exact start / end): no payload is decompressed
except one message of each JSON channel (for its field names). Unindexed files are read whole.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.errors import LogError
from slpv_cli.io.mcap_file import CorruptError, McapFile
from slpv_cli.io.mcap_json import JsonRead, json_fields
from slpv_cli.io.messages import LogInfo, Series, SignalRequest, TopicInfo, interval_rate
from slpv_cli.io.ros import fields as rf
from slpv_cli.io.ros.columns import Block, TopicRead, finish
from slpv_cli.io.ros.typesys import Topic, Types

I64 = npt.NDArray[np.int64]
MI_SAMPLE_CHUNKS = 12  # chunks whose message index feeds the rate / jitter of a channel
MI_SAMPLE_RECORDS = 200_000  # ... or fewer once this many times are collected
MI_BOUND_READS = 32  # message index reads per channel to pin its exact start / end
SCAN_LIMIT = 64 << 20  # an indexed file without message indexes is scanned up to this size
SUPPORTED = "supported: ROS 2 CDR with ros2msg / ros2idl schemas, and JSON"


def support(f: McapFile, cid: int) -> tuple[str, str]:
    """("cdr" | "json" | "none", why not) of channel `cid`."""
    ch = f.channels[cid]
    schema = f.schemas.get(ch.schema_id) if ch.schema_id else None
    enc = ch.message_encoding
    if enc == "json":
        return "json", ""
    if enc == "cdr":
        if schema is None:
            return "none", "CDR messages without a schema cannot be decoded"
        if schema.encoding not in ("ros2msg", "ros2idl"):
            return "none", (
                f"CDR messages with schema encoding '{schema.encoding}' (expected ros2msg or "
                "ros2idl) cannot be decoded"
            )
        return "cdr", ""
    sch = f", schema '{schema.name}' ({schema.encoding})" if schema else ""
    return "none", f"message encoding '{enc}'{sch} is not supported ({SUPPORTED})"


def topic_of(f: McapFile, cid: int, count: int) -> Topic:
    """The ROS layer's view of a CDR channel: type name and definition of its schema."""
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
    from rosbags.typesys.msg import normalize_msgtype

    ch = f.channels[cid]
    schema = f.schemas[ch.schema_id]
    fmt = (
        MessageDefinitionFormat.MSG if schema.encoding == "ros2msg" else MessageDefinitionFormat.IDL
    )
    try:
        msgtype = normalize_msgtype(schema.name)
    except Exception:  # a name rosbags cannot normalize: its definition will not parse either
        msgtype = schema.name
    text = schema.data.decode("utf-8", "replace")
    return Topic(ch.topic, msgtype, count, MessageDefinition(fmt, text))


# ----------------------------------------------------------------------------- reading


def _listing(paths: Sequence[str]) -> str:
    return rf.short_list(list(paths), 40) if paths else "(none)"


def _channel_list(files: Sequence[McapFile]) -> str:
    topics = sorted({ch.topic for f in files for ch in f.channels.values()})
    return f" (channels: {', '.join(topics)})" if topics else " and no channels"


def _check_topics(files: Sequence[McapFile], wanted: Sequence[str], where: str) -> None:
    types = {
        ch.topic: (s.name if (s := f.schemas.get(ch.schema_id)) else ch.message_encoding)
        for f in files
        for ch in f.channels.values()
    }
    missing = [t for t in wanted if t not in types]
    if missing:
        listing = _listing([f"{t} [{types[t]}]" for t in sorted(types)])
        raise LogError(f"{where}: no topic '{missing[0]}'; the topics are: {listing}")


@dataclass
class _Reading:
    """The reads of the requested topics over the files of one log."""

    where: str
    requests: dict[str, list[SignalRequest]]
    fast: bool
    types: Types = field(default_factory=lambda: Types(False))
    reads: dict[str, TopicRead | JsonRead] = field(default_factory=dict)
    schema_of: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    other_types: dict[str, set[str]] = field(default_factory=dict)

    def check(self, f: McapFile, cid: int) -> str:
        kind, why = support(f, cid)
        if kind == "none":
            raise LogError(f"{f.where}: topic {f.channels[cid].topic}: {why}")
        return kind

    def add(self, f: McapFile, cid: int, block: Block) -> None:
        ch = f.channels[cid]
        name = ch.topic
        kind = self.check(f, cid)
        schema = f.schemas.get(ch.schema_id)
        key = (schema.name, schema.data) if schema is not None else (ch.message_encoding, b"")
        if name not in self.reads:
            self.schema_of[name] = key
            if kind == "json":
                self.reads[name] = JsonRead(f.where, name, self.requests[name])
            else:
                topic = topic_of(f, cid, -1)
                decoder, note = self.types.choose(topic, bytes(block.raw(0)))
                if decoder is None:
                    raise LogError(f"{f.where}: topic {name} ({topic.msgtype}) {note}")
                rd = TopicRead(self.where, topic, decoder, self.requests[name], self.fast)
                rd.notes += [f"{name}: {note}"] if note else []
                self.reads[name] = rd
        elif self.schema_of[name] != key:
            self.other_types.setdefault(name, set()).add(key[0])
            return
        self.reads[name].add(block)

    def series(self) -> dict[str, Series]:
        out: dict[str, Series] = {}
        for name, rd in self.reads.items():
            if name in self.other_types:
                others = ", ".join(sorted(self.other_types[name]))
                rd.notes.append(f"{name}: channels of other types ({others}) skipped")
            source = rd.decoder.source if isinstance(rd, TopicRead) else "JSON"
            out.update(finish(self.where, name, rd, source))
        return out


def read_mcap(
    paths: list[Path], requests: list[SignalRequest], fast: bool = True
) -> dict[str, Series]:
    """The requested signals from one MCAP file or a split log (several files, concatenated);
    every series sorted by its time (stable: equal stamps keep log order).

    `fast=False` reads through the mcap library's `iter_messages` and decodes every message
    with the library's deserializer (slow; the reference the fast path is tested against)."""
    if not paths:
        raise LogError("no MCAP file given")
    where = str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} more files)"
    by_topic: dict[str, list[SignalRequest]] = {}
    for req in requests:
        by_topic.setdefault(req.path.topic, []).append(req)
    files: list[McapFile] = []
    reading = _Reading(where, by_topic, fast)
    try:
        for p in paths:
            files.append(McapFile(p))
        if all(f.indexed for f in files):
            _check_topics(files, list(by_topic), where)
        total = 0
        for f in files:
            ids = None
            if f.indexed:
                ids = [cid for cid, ch in f.channels.items() if ch.topic in by_topic]
                for cid in ids:
                    reading.check(f, cid)
            try:
                for cid, block in f.blocks(ids, fast):
                    total += block.size
                    if f.channels[cid].topic in by_topic:
                        reading.add(f, cid, block)
            except CorruptError as err:
                raise LogError(f"{f.where}: corrupt MCAP: {err}") from err
            if f.indexed and f.stats is not None:
                total += f.stats.message_count
        if total == 0:
            raise LogError(f"{where}: the log holds no messages{_channel_list(files)}")
        _check_topics(files, list(by_topic), where)
        for name in by_topic:
            if name not in reading.reads:
                raise LogError(f"{where}: topic {name} has no messages")
        out = reading.series()
        return {req.name: out[req.name] for req in requests}
    finally:
        for f in files:
            f.close()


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
    """Rate / jitter from the intervals between consecutive times (each array: one contiguous
    stretch in file order; `exact`: all of them): `rate_and_jitter` while the time never goes
    backwards; backward jumps (restarts) are left out."""
    parts = list(times_in_order)
    if exact and parts:
        parts = [np.concatenate(parts)]
        back = int(np.count_nonzero(np.diff(parts[0]) < 0))
        if back:
            stat.notes.append(
                f"log time goes backwards {back} times (concatenated runs?); rate from the "
                "forward intervals"
            )
    dts = [np.diff(t) for t in parts if t.size > 1]
    if dts:
        dt = np.concatenate(dts)
        stat.rate, stat.jitter = interval_rate(dt[dt >= 0])


def _bound(first: I64, times: Callable[[int], I64 | None]) -> int | None:
    """The earliest time of a channel: its chunks by their earliest time `first`, until none
    can hold an earlier one (at most MI_BOUND_READS message index reads; the latest time is
    the same search on negated times)."""
    best: int | None = None
    for j in np.argsort(first, kind="stable").tolist()[:MI_BOUND_READS]:
        if best is not None and first[j] >= best:
            break
        t = times(j)
        if t is not None and t.size:
            best = int(t.min()) if best is None else min(best, int(t.min()))
    return best


def _inspect_indexed(f: McapFile, details: dict[str, object]) -> dict[int, _ChanStat]:
    stats: dict[int, _ChanStat] = {}
    table = f.chunk_table
    if f.map_chan.size == 0:
        usize = int(table[:, 4].sum())
        if usize <= SCAN_LIMIT:
            details["timing"] = "no message indexes: all chunks scanned"
            return _inspect_scan(f)
        details["timing"] = "no message indexes: rates estimated from counts and chunk times"
    counts = dict(f.stats.channel_message_counts) if f.stats else {}
    sampled_total = 0
    chunk_total = 0
    for cid in f.channels:
        rows = np.flatnonzero(f.map_chan == cid)
        st = stats.setdefault(cid, _ChanStat())
        if rows.size == 0:
            st.count = counts.get(cid, 0)
            if st.count and f.stats:
                st.start, st.end = f.stats.message_start_time, f.stats.message_end_time
                if st.count > 1 and st.end > st.start:
                    st.rate = (st.count - 1) * 1e9 / (st.end - st.start)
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
                total += int.from_bytes(f._pread(int(offs[j]) + 11, 4), "little") // 16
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
        st.start = _bound(table[chunks, 0], times)
        end = _bound(-table[chunks, 1], lambda j: None if (t := times(j)) is None else -t)
        st.end = None if end is None else -end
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


def _inspect_scan(f: McapFile) -> dict[int, _ChanStat]:
    stats: dict[int, _ChanStat] = {}
    for cid, block in f.blocks(None):
        st = stats.setdefault(cid, _ChanStat())
        st.count += block.size
        st.times.append(block.times)
        if st.first is None and block.size:
            st.first = bytes(block.raw(0))
    for st in stats.values():
        allt = np.concatenate(st.times)
        st.start, st.end = int(allt.min()), int(allt.max())
        _rate_from(st.times, st, exact=True)
        st.times = []
    return stats


def _first_json(f: McapFile, cid: int) -> Any:
    rows = np.flatnonzero(f.map_chan == cid)
    if rows.size == 0:
        return None
    j = int(rows[np.argsort(f.chunk_table[f.map_chunk[rows], 2], kind="stable")[0]])
    got = f.message_index(int(f.map_off[j]), cid)
    if got is None or got[1].size == 0:
        return None
    data = f.read_chunk(int(f.map_chunk[j]))
    pos = int(got[1][0])
    if pos < 0 or pos + 31 > len(data) or data[pos] != 0x05:
        return None
    ln = int.from_bytes(data[pos + 1 : pos + 9], "little")
    try:
        return json.loads(bytes(data[pos + 31 : pos + 9 + ln]))
    except (ValueError, UnicodeDecodeError):
        return None


def inspect_mcap(path: Path) -> LogInfo:
    """Topics (type, count, start / end, rate, jitter, numeric field paths) of one MCAP file.
    Indexed files: the summary and a bounded number of message index records only."""
    f = McapFile(path)
    try:
        return _inspect(f, path)
    except CorruptError as err:
        raise LogError(f"{path}: corrupt MCAP: {err}") from err
    finally:
        f.close()


def _inspect(f: McapFile, path: Path) -> LogInfo:
    details: dict[str, object] = {"profile": f.profile, "library": f.library}
    stats = _inspect_indexed(f, details) if f.indexed else _inspect_scan(f)
    if f.indexed:
        comps = sorted({c.compression or "none" for c in f.chunks})
        n_chunks = len(f.chunks)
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
    starts = [t.start_ns for t in topics if t.start_ns is not None]
    ends = [t.end_ns for t in topics if t.end_ns is not None]
    start: int | None = min(starts) if starts else None
    end: int | None = max(ends) if ends else None
    if f.stats and f.stats.message_count:
        start, end = f.stats.message_start_time, f.stats.message_end_time
    return LogInfo(
        path=str(path),
        format="mcap",
        start_ns=start,
        end_ns=end,
        topics=topics,
        notes=f.notes + notes,
        details=details,
    )


def cdr_fields(types: Types, f: McapFile, cid: int) -> tuple[list[str], list[str]]:
    """Numeric field paths and notes of a CDR channel (the rule of every reader)."""
    topic = topic_of(f, cid, 0)
    decoder, note = types.choose(topic, None)
    if decoder is None:
        return [], [note or "cannot be decoded"]
    rel, dynamic, strings = rf.numeric_fields(decoder.fielddefs, topic.msgtype)
    paths, notes = rf.listed(topic.name, rel, dynamic, strings)
    return paths, ([note] if note else []) + notes


def _topic_infos(f: McapFile, stats: dict[int, _ChanStat]) -> tuple[list[TopicInfo], list[str]]:
    by_topic: dict[str, list[int]] = {}
    for cid, ch in sorted(f.channels.items()):
        by_topic.setdefault(ch.topic, []).append(cid)
    types = Types(False)
    infos: list[TopicInfo] = []
    notes: list[str] = []
    for topic, cids in by_topic.items():
        names: list[str] = []
        numeric: list[str] = []
        tnotes: list[str] = []
        best: _ChanStat | None = None
        chan_stats = [stats.get(cid, _ChanStat()) for cid in cids]
        for cid, st in zip(cids, chan_stats, strict=True):
            ch = f.channels[cid]
            schema = f.schemas.get(ch.schema_id) if ch.schema_id else None
            tname = schema.name if schema and schema.name else f"({ch.message_encoding}, no schema)"
            names += [tname] if tname not in names else []
            if st.count and (best is None or st.count > best.count):
                best = st
            tnotes += st.notes
            kind, why = support(f, cid)
            if kind == "none":
                tnotes.append(f"skipped: {why}")
                notes.append(f"{topic}: skipped: {why}")
                continue
            if kind == "cdr":
                num, more = cdr_fields(types, f, cid)
            else:
                first: Any = None
                if st.first is not None:
                    with contextlib.suppress(ValueError, UnicodeDecodeError):
                        first = json.loads(st.first)
                elif f.indexed and st.count:
                    first = _first_json(f, cid)
                num, more = rf.listed(topic, *json_fields(first))
                if first is not None and not isinstance(first, dict):
                    more.append("JSON messages are not objects: no field paths")
            numeric += [p for p in num if p not in numeric]
            tnotes += more
        count = sum(st.count for st in chan_stats)
        if count == 0:
            tnotes.append("no messages")
        starts = [st.start for st in chan_stats if st.start is not None]
        ends = [st.end for st in chan_stats if st.end is not None]
        infos.append(
            TopicInfo(
                name=topic,
                type=" | ".join(names),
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

"""Message logs → `LogInfo` (inspect) and `Series` (read): one front end over every container
(`ros.columns.Container`: `mcap_file.McapLog` for MCAP files and split MCAP logs, `ros1_bag`,
`ros2_bag` for bag folders, their metadata.yaml or a .db3) and the one ROS layer (`ros/`; JSON:
`mcap_json`), as the README's "Reading message logs" describes: only requested topics are
decoded, inspect reads log times and each topic's first message. Every problem with the input
is a `LogError` naming the path.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from slpv_cli.errors import LogError
from slpv_cli.io.mcap_file import McapLog
from slpv_cli.io.mcap_json import JsonRead, json_fields
from slpv_cli.io.messages import LogInfo, Series, SignalRequest, TopicInfo, rate_and_jitter
from slpv_cli.io.ros import fields as rf
from slpv_cli.io.ros.columns import EPOCH_NEAR_NS, Container, Read, TopicRead, fmt_ns
from slpv_cli.io.ros.columns import path_error as _err
from slpv_cli.io.ros.fields import short_list
from slpv_cli.io.ros.typesys import Topic, Types, ros1_md5
from slpv_cli.io.ros1_bag import Ros1Bag
from slpv_cli.io.ros2_bag import Ros2Bag

_QOS_TOPIC_NOTE = "metadata.yaml's QoS differs from the storage's: read from the storage directly"


@contextlib.contextmanager
def _open(paths: Sequence[Path], fast: bool) -> Iterator[Container]:
    from slpv_cli.io.read_log import detect_format

    if not paths:
        raise LogError("no log given")
    path = Path(paths[0])
    fmt = "mcap" if len(paths) > 1 else detect_format(path)
    bag: Container
    if fmt == "mcap":
        bag = McapLog([Path(p) for p in paths], fast)
    elif fmt == "ros1bag":
        bag = Ros1Bag(path)
    elif fmt == "ros2bag":
        bag = Ros2Bag(path.parent if path.name == "metadata.yaml" else path)
    else:
        raise _err(path, "not a message log (neither MCAP nor a ROS 1 or ROS 2 bag)")
    with contextlib.closing(bag):
        yield bag


def inspect_messages(path: Path) -> LogInfo:
    """Topics, types, counts, log-time spans, rates, jitter and numeric field paths of a log
    (log times only: no payload is decoded except the first message of each topic)."""
    path = Path(path)
    with _open([path], True) as bag:
        all_times = bag.all_times()  # (an unindexed MCAP knows its topics once read)
        names = sorted(bag.topics)
        types = Types(bag.ros1)
        infos: list[TopicInfo] = []
        decodable = 0
        problems: list[str] = []
        counts: dict[str, int] = {}
        for name in names:
            tp = bag.topics[name]
            times = all_times[name]
            count = counts[name] = int(times.size)
            notes = list(tp.notes) + bag.count_notes(name, count)
            if name in bag.qos_differs and count:
                notes.append(_QOS_TOPIC_NOTE)
            fields: list[str] = []
            if tp.problem:
                notes.append(tp.problem)
                problems.append(f"{name}: {tp.problem}")
            elif tp.json:
                fields, more = _json_fields(bag.first_raw(name) if count else None, name)
                notes += more
                decodable += count > 0
            else:
                need_test = not bag.ros1 or _ros1_suspect(types, tp)
                first = bag.first_raw(name) if count and need_test else None
                decoder, note = types.choose(tp, first)
                notes += [note] if note else []
                if decoder is None and count:
                    problems.append(f"{name}: {note}")
                else:
                    decodable += count > 0
                # the fields of the definition a reader would use, decodable or not
                listed_by = decoder or next(iter(types.candidates(tp)[0]), None)
                if listed_by is not None:
                    try:
                        listing = rf.numeric_fields(listed_by.fielddefs, tp.msgtype, bag.ros1)
                    except rf.PathError as err:
                        listing = ([], [], [])
                        notes.append(f"fields not listed ({err})")
                    fields, more = rf.listed(name, *listing)
                    notes += more
            if not count:
                notes.append("no messages")
            if back := int((times[1:] < times[:-1]).sum()):
                notes.append(
                    f"log time goes backwards {back} times (concatenated runs?); rate from the "
                    "sorted times"
                )
            rate, jitter = rate_and_jitter(times)
            t0, t1 = (int(times.min()), int(times.max())) if count else (None, None)
            joined = "; ".join(dict.fromkeys(notes)) if notes else None
            infos.append(TopicInfo(name, tp.msgtype, count, t0, t1, rate, jitter, fields, joined))
        if not any(counts.values()):
            names_ = short_list(names) if names else "none"
            raise _err(path, f"the log holds no messages (topics: {names_})")
        notes = list(bag.notes)
        if decodable == 0:  # listed all the same: what the log holds, and why it is no use
            notes.append("no topic of the log can be decoded: " + "; ".join(problems))
        notes += [n for n in (bag.qos_note(counts), types.defaulted_note()) if n is not None]
        start = min(t.start_ns for t in infos if t.start_ns is not None)
        end = max(t.end_ns for t in infos if t.end_ns is not None)
        if start < EPOCH_NEAR_NS:
            notes.append(
                f"log times start {fmt_ns(start)} after the epoch: relative or simulated "
                "time, not wall-clock time"
            )
        if bag.meta is not None and (note := _metadata_span_note(bag.meta, start, end)):
            notes.append(note)
        return LogInfo(str(path), bag.fmt, start, end, infos, notes, dict(bag.details))


def _json_fields(raw: bytes | None, name: str) -> tuple[list[str], list[str]]:
    first: Any = None
    with contextlib.suppress(ValueError, UnicodeDecodeError, TypeError):
        first = json.loads(raw)  # type: ignore[arg-type]
    fields, notes = rf.listed(name, *json_fields(first))
    if first is not None and not isinstance(first, dict):
        notes.append("JSON messages are not objects: no field paths")
    return fields, notes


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


def read_messages(
    paths: Path | Sequence[Path], requests: list[SignalRequest], *, fast: bool = True
) -> dict[str, Series]:
    """The requested signals (only their topics are decoded) of a log (several paths: the
    parts of a split MCAP log), each sorted by its time stamps (stable: equal stamps keep log
    order). `fast=False` decodes every message with the library (the reference path)."""
    with _open([paths] if isinstance(paths, Path) else list(paths), fast) as bag:
        by_topic: dict[str, list[SignalRequest]] = {}
        for req in requests:
            by_topic.setdefault(req.path.topic, []).append(req)
        if bag.complete:
            _check_topics(bag, by_topic, None)
        types = Types(bag.ros1)
        reads: dict[str, Read] = {}
        for name, block in bag.iter_blocks(list(by_topic)):
            if name not in reads:
                reads[name] = _plan(bag, types, name, by_topic[name], fast, block)
            reads[name].add(block)
        _check_topics(bag, by_topic, reads)
        out = {key: series for rd in reads.values() for key, series in rd.finish().items()}
        for series in out.values():
            series.notes.extend(bag.common_notes)
        return {req.name: out[req.name] for req in requests}


def _check_topics(bag: Container, wanted: dict[str, Any], read: dict[str, Any] | None) -> None:
    """Every wanted topic exists, can be read and has messages (once `read`: had a block)."""
    for name in wanted:
        tp = bag.topics.get(name)
        if tp is None:
            have = [f"{t} [{bag.topics[t].msgtype}]" for t in sorted(bag.topics)]
            listing = short_list(have, 40) if have else "(none)"
            raise _err(bag.display, f"no topic '{name}'; the topics are: {listing}")
        if tp.problem:
            raise _err(bag.display, f"topic {name} ({tp.msgtype}) cannot be read: {tp.problem}")
        if tp.count == 0 if read is None else name not in read:
            raise _err(bag.display, f"topic {name} ({tp.msgtype}) has no messages")


def _plan(
    bag: Container, types: Types, name: str, requests: list[SignalRequest], fast: bool, block: Any
) -> Read:
    """The read of topic `name`, planned on its first block."""
    topic = bag.topics[name]
    if topic.problem:
        raise _err(bag.display, f"topic {name} ({topic.msgtype}) cannot be read: {topic.problem}")
    rd: Read
    if topic.json:
        rd = JsonRead(bag.display, name, requests)
    else:
        decoder, note = types.choose(topic, bytes(block.raw(0)))
        if decoder is None:
            raise _err(bag.display, f"topic {name} ({topic.msgtype}) {note}")
        rd = TopicRead(bag.display, topic, decoder, requests, fast)
        rd.notes += [note] if note else []
    if name in bag.qos_differs:
        rd.notes.append(_QOS_TOPIC_NOTE)
    if name in types.defaulted:
        rd.notes.append(f"decoded with the default {types.default_name} typestore (no definition)")
    rd.notes += topic.notes
    return rd

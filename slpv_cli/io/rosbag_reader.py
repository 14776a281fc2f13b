"""ROS 1 bags and ROS 2 bag folders → `LogInfo` (inspect) and `Series` (read).

Accepted inputs: a ROS 1 ``.bag`` (`ros1_bag`), a ROS 2 bag folder, its metadata.yaml, a folder
of storage files without metadata.yaml, or a single .db3 / .mcap file (`ros2_bag`). The
containers only yield raw payload blocks and log times; the ROS layer (`ros/`) chooses the
definition (`ros.typesys`: the bag's own, else the default typestore; topics neither can decode
are skipped with a note), resolves the signal paths and turns the blocks into series with the
policy every reader shares (`ros.columns`). Only requested topics are decoded. Every problem
with the input is a `LogError` naming the path.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.io.messages import MCAP_MAGIC as _MCAP_MAGIC
from slpv_cli.io.messages import SQLITE_MAGIC as _SQLITE_MAGIC
from slpv_cli.io.messages import ZSTD_MAGIC as _ZSTD_MAGIC
from slpv_cli.io.messages import (
    LogInfo,
    Series,
    SignalRequest,
    TopicInfo,
    rate_and_jitter,
    read_head,
)
from slpv_cli.io.ros import fields as rf
from slpv_cli.io.ros.columns import EPOCH_NEAR_NS, Container, TopicRead, fmt_ns
from slpv_cli.io.ros.columns import path_error as _err
from slpv_cli.io.ros.fields import short_list
from slpv_cli.io.ros.typesys import Topic, Types, ros1_md5
from slpv_cli.io.ros1_bag import Ros1Bag
from slpv_cli.io.ros2_bag import Ros2Bag

I64 = npt.NDArray[np.int64]

_QOS_TOPIC_NOTE = "metadata.yaml's QoS differs from the storage's: read from the storage directly"


@contextlib.contextmanager
def _open(path: Path) -> Iterator[Container]:
    path = Path(path)
    if not path.exists():
        raise _err(path, "no such file or directory")
    if path.is_file() and path.name == "metadata.yaml":
        path = path.parent
    bag: Container
    if path.is_dir():
        bag = Ros2Bag(path)
    else:
        head = read_head(path, empty="the file is empty (0 bytes)")
        if head.startswith(b"#ROSBAG"):
            bag = Ros1Bag(path)
        elif head.startswith((_SQLITE_MAGIC, _MCAP_MAGIC, _ZSTD_MAGIC)):
            bag = Ros2Bag(path)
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
    path: Path,
    bag: Container,
    types: Types,
    topic: Topic,
    requests: list[SignalRequest],
    fast: bool,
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

"""Payload blocks → signal columns: the one decoding step under every message-log reader.

A container reader (MCAP, ROS 1 bag, ROS 2 sqlite3 / mcap storage; a bag is a `Container`)
yields `Block`s: the raw payloads of one topic (one buffer, starts, lengths, log times).
`TopicRead` decodes the requested leaves of every block, by byte offset (`ros.locate`,
cross-checked against the library's deserializer) or by the deserializer, and `Read.finish`
turns them into `Series` with ONE policy for every format: short arrays, undecodable messages,
cross-check failures and backward stamps as the README's table ("Reading message logs") says.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.errors import LogError
from slpv_cli.io.messages import B8, I64, Series, SignalRequest
from slpv_cli.io.ros import fields as rf
from slpv_cli.io.ros.locate import Extracted, Locator, extract, unread
from slpv_cli.io.ros.typesys import Decoder, Topic
from slpv_cli.spill import trim_heap

EPOCH_NEAR_NS = 365 * 86400 * 10**9  # stamps before 1971: relative or simulated time


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def fmt_ns(ns: int) -> str:
    return f"{ns} ns" if abs(ns) < 10**6 else f"{ns * 1e-9:.3f} s"


@dataclass
class Block:
    """Serialized messages of one topic, in one buffer (a chunk, a query result, ...)."""

    data: bytes | memoryview
    starts: I64
    lengths: I64
    times: I64

    @property
    def size(self) -> int:
        return int(self.starts.size)

    def raw(self, i: int) -> memoryview:
        s = int(self.starts[i])
        return memoryview(self.data)[s : s + int(self.lengths[i])]

    @classmethod
    def of(cls, data: bytes, lengths: I64, times: Sequence[int] | I64) -> Block:
        """The block of payloads laid end to end in `data`."""
        starts = np.zeros(lengths.size, dtype=np.int64)
        np.cumsum(lengths[:-1], out=starts[1:])
        return cls(data, starts, lengths, np.asarray(times, dtype=np.int64))


def block_from_payloads(times: Sequence[int] | I64, payloads: Sequence[bytes]) -> Block:
    lengths = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
    return Block.of(b"".join(payloads), lengths, times)


def path_error(path: Path | str, msg: str) -> LogError:
    return LogError(f"{path}: {msg}")


def majority_type(weights: dict[str, Any], what: str = "connections") -> tuple[str, list[str]]:
    """The message type of a topic recorded over connections (channels) of several types: the
    one of largest weight (message count, ...); a note names the others, which are skipped."""
    msgtype = max(weights, key=lambda t: weights[t])
    others = ", ".join(t for t in weights if t != msgtype)
    return msgtype, [f"{what} of other types ({others}) skipped"] if others else []


class Container:
    """A log as the ROS layer sees it (`mcap_file.McapLog`, `ros1_bag.Ros1Bag`,
    `ros2_bag.Ros2Bag`): its topics, notes and details, per topic its log times and blocks.

    The containers of several storage files (split MCAP logs, ROS 2 bags) share one reading
    path: `storages` (each with `indexed`, `times(ids)`, `first(ids)`, `read(groups)` and
    `close()`), and `_owner` mapping (storage no, channel / connection id) to its topic."""

    fmt = ""
    ros1 = False
    complete = True  # every topic known before the data are read (not so: unindexed MCAP)
    meta: dict[str, Any] | None = None  # metadata.yaml (ROS 2)

    def __init__(self, path: Path) -> None:
        self.path = path
        self.display = str(path)
        self.notes: list[str] = []  # for LogInfo.notes
        self.common_notes: list[str] = []  # also for every Series
        self.details: dict[str, object] = {}
        self.topics: dict[str, Topic] = {}
        self.qos_differs: set[str] = set()  # topics whose metadata.yaml QoS is not the storage's
        self.storages: list[Any] = []
        self._owner: dict[tuple[int, int], str] = {}  # (storage no, id) → topic
        self._times: dict[str, I64] | None = None

    def close(self) -> None:
        for storage in self.storages:
            storage.close()

    def _reading(self, s_no: int) -> AbstractContextManager[None]:
        """Any error of storage `s_no` as a LogError naming its file."""
        raise NotImplementedError

    def _met(self, s_no: int) -> None:
        """Storage `s_no` was read (an unindexed MCAP makes its channels known as it goes)."""

    def _ids(self, s_no: int, names: Iterable[str]) -> list[int]:
        """The ids (channels, connections) of storage `s_no` that make up topics `names`."""
        want = set(names)
        return [cid for (s, cid), name in self._owner.items() if s == s_no and name in want]

    def all_times(self) -> dict[str, I64]:
        """The log times of every topic (after this, `topics` is complete)."""
        if self._times is not None:
            return self._times
        parts: dict[str, list[I64]] = {}
        for s_no, storage in enumerate(self.storages):
            with self._reading(s_no):
                got = storage.times(set(self._ids(s_no, self.topics)) if storage.indexed else None)
            self._met(s_no)
            for cid, t in got.items():
                if (name := self._owner.get((s_no, cid))) is not None:
                    parts.setdefault(name, []).append(t)
        empty = np.zeros(0, np.int64)
        self._times = {n: np.concatenate(parts[n]) if n in parts else empty for n in self.topics}
        return self._times

    def first_raw(self, topic: str) -> bytes | None:
        """The payload of the topic's first message (the first storage holding one)."""
        for s_no, storage in enumerate(self.storages):
            with self._reading(s_no):
                raw = storage.first(ids) if (ids := self._ids(s_no, [topic])) else None
            if raw is not None:
                return self._payload(raw)
        return None

    def iter_blocks(self, topics: list[str]) -> Iterator[tuple[str, Block]]:
        """Storage by storage, the blocks of the requested topics (indexed storages: of their
        ids, a group per topic; the others are read whole)."""
        want = set(topics)
        for s_no, storage in enumerate(self.storages):
            groups = [ids for n in topics if (ids := self._ids(s_no, [n]))]
            if storage.indexed and not groups:
                continue
            with self._reading(s_no):
                for cid, block in storage.read(groups if storage.indexed else None):
                    self._met(s_no)
                    if (name := self._owner.get((s_no, cid))) in want:
                        yield name, self._payloads(block)

    def _payload(self, raw: bytes) -> bytes:
        """A payload as the ROS layer decodes it (ROS 2: decompressed, as in `_payloads`)."""
        return raw

    def _payloads(self, block: Block) -> Block:
        return block

    def count_notes(self, name: str, count: int) -> list[str]:
        """Notes on a topic once its message count is known."""
        return []

    def qos_note(self, counts: dict[str, int]) -> str | None:
        return None


@dataclass
class Leaf:
    resolved: rf.Resolved
    label: bool = False  # a string (or number) read as text

    def of(self, v: Any) -> Any:
        return str(v) if self.label else float(v)


@dataclass
class Want:
    request: SignalRequest
    value: int  # leaf index
    time: list[int]  # leaf indices ([] = log time; [sec, nanosec] or [seconds])
    time_is_struct: bool


class _MismatchError(Exception):
    pass


class Read:
    """What `finish` turns into series, for any topic read (`TopicRead`; MCAP's JSON:
    `mcap_json.JsonRead`): per block the log times, the leaves' values and where they are valid,
    and which messages decoded."""

    def __init__(self, where: str, name: str, source: str) -> None:
        self.where, self.name, self.source = where, name, source
        self.notes: list[str] = []
        self.wants: list[Want] = []
        self.times: list[I64] = []
        self.values: list[list[npt.NDArray[Any]]] = []  # per leaf, per block
        self.valid: list[list[B8]] = []
        self.decoded: list[B8] = []
        self.undecodable = 0

    def _err(self, msg: str) -> LogError:
        return LogError(f"{self.where}: {msg}")

    def add(self, block: Block) -> None:
        raise NotImplementedError

    def finish(self) -> dict[str, Series]:
        """The series of the topic's wants, with the policy of the module doc (a read is made on
        a topic's first block, and the containers yield no empty blocks). It consumes the
        blocks (each list is emptied once joined: no second copy of an hour's columns)."""
        where, name, source = self.where, self.name, self.source
        times, decoded = _joined(self.times), _joined(self.decoded)
        values, valid = [_joined(v) for v in self.values], [_joined(v) for v in self.valid]
        trim_heap()  # the blocks' arrays, freed by the joins (≈ 60 MB of an hour's topic)
        base_notes = list(self.notes)
        if bad := self.undecodable:
            base_notes.append(
                f"{name}: {plural(bad, 'message')} could not be decoded ({source}): skipped"
            )
            if not decoded.any():
                raise LogError(f"{where}: topic {name}: no message could be decoded ({source})")
        out: dict[str, Series] = {}
        handed: set[int] = set()  # leaves whose own array a series holds already
        for want in self.wants:
            req = want.request
            notes = list(base_notes)
            mask = decoded & valid[want.value]
            for j in want.time:
                mask &= valid[j]
            if missing := int((decoded & ~mask).sum()):
                notes.append(
                    f"{plural(missing, 'message')} without {req.path} (array too short, or the "
                    "field missing): skipped"
                )
            if not mask.any():
                raise LogError(
                    f"{where}: {req.path}: no message of {name} holds this field (its arrays are "
                    "too short, or the field is missing)"
                )
            every = bool(mask.all())  # the usual case: no copies of the whole columns
            t = [values[j][mask] for j in want.time]  # the time leaves
            if not t:
                stamps = times if every else times[mask]
            elif want.time_is_struct:
                stamps = t[0].astype(np.int64) * 10**9 + t[1].astype(np.int64)
            else:
                stamps = _seconds_to_ns(where, req, t[0].astype(np.float64))
            if t and abs(offset := np.median((stamps - times[mask]).astype(np.float64))) > 1e8:
                notes.append(  # more than 0.1 s
                    f"time '{req.time}' runs {offset * 1e-9:+.3f} s (median) from the log times"
                )
            if stamps.size and int(stamps.min()) < EPOCH_NEAR_NS:
                notes.append(
                    f"stamps start {fmt_ns(int(stamps.min()))} after the epoch: relative or "
                    "simulated time"
                )
            back = int(np.count_nonzero(stamps[1:] < stamps[:-1]))
            raw_vals = values[want.value] if every else values[want.value][mask]
            if back:
                order = np.argsort(stamps, kind="stable")
                stamps, raw_vals = stamps[order], raw_vals[order]
                notes.append(
                    f"{name}: the time goes backwards {back} times in log order (concatenated runs "
                    "or restarts?): the samples were sorted by time"
                )
            if dup := int(np.count_nonzero(stamps[1:] == stamps[:-1])):
                notes.append(f"{name}: {dup} messages repeat an earlier time stamp (kept)")
            if req.kind == "label":
                labels = np.asarray([str(v) for v in raw_vals], dtype=np.str_)
                out[req.name] = Series(name, str(req.path), stamps, np.zeros(0), labels, notes)
            else:
                # raw_vals is the leaf's own array (all kept, in order) or a fresh one; a leaf's
                # own array goes to one series only (two wants of one leaf: the second copies)
                leaf = every and not back
                vals = raw_vals.astype(np.float64, copy=leaf and want.value in handed)
                if leaf:
                    handed.add(want.value)
                out[req.name] = Series(name, str(req.path), stamps, vals, None, notes)
        return out


def _joined(parts: list[npt.NDArray[Any]]) -> npt.NDArray[Any]:
    """np.concatenate(parts), emptying `parts` (its blocks go as soon as they are joined)."""
    out = np.concatenate(parts) if len(parts) != 1 else parts[0]
    parts.clear()
    return out


class TopicRead(Read):
    """Everything read of one topic: per block the log times and the leaves' values."""

    def __init__(
        self, where: str, topic: Topic, decoder: Decoder, requests: list[SignalRequest], fast: bool
    ) -> None:
        super().__init__(where, topic.name, decoder.source)
        self.topic, self.decoder = topic, decoder
        self.leaves: list[Leaf] = []
        self.wants = [self._want(req) for req in requests]
        # None: the deserializer decodes (asked for, or the byte offsets failed the cross-check)
        self.locator = Locator(decoder.fielddefs, cdr=not decoder.ros1) if fast else None

    def _listing(self) -> str:
        rel, _, _ = rf.numeric_fields(self.decoder.fielddefs, self.topic.msgtype, self.decoder.ros1)
        return rf.short_list([f"{self.topic.name}.{p}" for p in rel], 40) if rel else "none"

    def _add(self, res: rf.Resolved, label: bool) -> int:
        for i, leaf in enumerate(self.leaves):  # (a step's attr follows from its name)
            if (leaf.resolved.steps, leaf.label) == (res.steps, label):
                return i
        self.leaves.append(Leaf(res, label))
        self.values.append([])
        self.valid.append([])
        return len(self.leaves) - 1

    def _want(self, req: SignalRequest) -> Want:
        defs, msgtype, name = self.decoder.fielddefs, self.topic.msgtype, self.topic.name
        shown = str(req.path)
        try:
            res = rf.resolve(defs, msgtype, req.path.fields)
        except rf.PathError as err:
            raise self._err(
                f"{shown}: {err}; numeric fields of {name} ({msgtype}): {self._listing()}"
            ) from err
        label = req.kind == "label"
        if res.struct is not None:
            raise self._err(
                f"{shown}: '{res.text}' of {name} is a {res.struct} message, not a "
                f"{'text' if label else 'number'}; numeric fields: {self._listing()}"
            )
        if not label and res.base not in rf.NUMERIC:
            raise self._err(
                f"{shown}: field '{res.text}' of {name} is a {res.base}, not numeric "
                f"(numeric fields: {self._listing()})"
            )
        if label and res.base not in rf.NUMERIC and res.base not in rf.STRINGS:
            raise self._err(f"{shown}: field '{res.text}' of {name} is a {res.base}")
        value = self._add(res, label)
        try:
            tfields = rf.time_fields(req.time, name)
        except rf.PathError as err:
            raise self._err(f"{shown}: {err}") from err
        if tfields is None:
            return Want(req, value, [], False)
        if req.time.strip() == "header":
            hdr = dict(rf.fields_of(defs, msgtype)).get("header")
            if hdr is None or rf.type_label(hdr) != "std_msgs/msg/Header":
                raise self._err(
                    f'{shown}: time = "header" but {name} ({msgtype}) has no std_msgs/Header; '
                    'use time = "log" (the receive time) or a time field'
                )
        try:
            tl = rf.time_leaves(defs, msgtype, tfields)
        except rf.PathError as err:
            raise self._err(
                f"{shown}: time field '{req.time}' of {name}: {err}; numeric fields: "
                f"{self._listing()}"
            ) from err
        return Want(req, value, [self._add(t, False) for t in tl], len(tl) == 2)

    def add(self, block: Block) -> None:
        labels = [leaf.label for leaf in self.leaves]
        ext = None
        if (locator := self.locator) is not None and block.size:
            locate = partial(locator.locate, self.topic.msgtype, [x.resolved for x in self.leaves])
            buf = np.frombuffer(block.data, dtype=np.uint8)
            ext = extract(buf, block.starts, block.lengths, locate, labels)
            try:
                self._verify(block, ext)
            except _MismatchError as err:
                ext = self.locator = None
                self.notes.append(
                    f"{self.topic.name}: the byte-offset reader disagreed with the "
                    f"deserializer ({err}); the deserializer decoded the topic from there on"
                )
        if ext is None:
            ext = Extracted(*unread(labels, block.size), samples=[])
        if (todo := np.flatnonzero(~ext.done)).size:
            self._library(block, todo, ext.values, ext.valid, ext.done)
        self.times.append(block.times)
        for j in range(len(self.leaves)):
            self.values[j].append(ext.values[j])
            self.valid[j].append(ext.valid[j])
        self.decoded.append(ext.done)

    def _library(self, block: Block, idx: I64, vals: list[Any], valid: list[B8], done: B8) -> None:
        """Decode messages `idx` of `block` with the library and walk the leaves."""
        decode = self.decoder.decode
        for i in idx.tolist():
            try:
                msg = decode(block.raw(i))
            except Exception:  # rosbags' SerdeError and whatever malformed data provokes
                self.undecodable += 1
                continue
            done[i] = True
            for j, leaf in enumerate(self.leaves):
                try:
                    vals[j][i] = leaf.of(rf.walk(msg, leaf.resolved.steps))
                except rf.MissingIndexError:
                    continue
                valid[j][i] = True

    def _verify(self, block: Block, ext: Extracted) -> None:
        for i in ext.samples:
            try:
                msg = self.decoder.decode(block.raw(i))
            except Exception:
                continue  # the deserializer rejects it; the offsets stand on their own proof
            for j, leaf in enumerate(self.leaves):
                try:
                    ref: Any = leaf.of(rf.walk(msg, leaf.resolved.steps))
                except rf.MissingIndexError:
                    ref = None
                got = leaf.of(ext.values[j][i]) if ext.valid[j][i] else None
                if ref != got and not (ref != ref and got != got):  # x != x: NaN, equal here
                    raise _MismatchError(f"message {i}, field {leaf.resolved.text}: {got} vs {ref}")


def _seconds_to_ns(where: str, req: SignalRequest, secs: npt.NDArray[np.float64]) -> I64:
    ok = np.isfinite(secs) & (np.abs(secs) < 9.2e9)
    if not ok.all():
        raise LogError(
            f"{where}: {req.path}: time field {req.path.topic}.{req.time} holds "
            f"{secs[~ok][0]:.6g}, not a number of seconds (nanoseconds or microseconds?): use a "
            "Time field (sec, nanosec) or time = 'log'"
        )
    return np.rint(secs * 1e9).astype(np.int64)

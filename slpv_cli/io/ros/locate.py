"""ROS 1 and CDR serialized messages, read by byte offset (the fast path of every reader).

A field's byte offset depends only on the length prefixes (strings, sequences) before it, so
the `Locator` walks one message, records the positions of those prefixes, and every message of
the same length whose prefixes (and CDR header) hold the same values has the field at the same
offset: `extract` then reads it from all of them at once with numpy. This is exact, not a guess;
`ros.columns` also checks a few messages per class against the library's deserializer.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import as_strided
from rosbags.interfaces import Nodetype

from slpv_cli.io.messages import B8, I64, U8
from slpv_cli.io.ros import fields as rf

Hit = tuple[int, str, int]  # (absolute offset, base type, byte count: strings only)
Located = tuple[list[Hit | None], list[int], str]  # `Locator.locate`
MAX_CLASSES = 16  # layouts `extract` reads per block (the deserializer decodes the rest)


class ShortArrayError(LookupError):
    """The message's dynamic array is too short for the index (the `lens` so far explain why)."""


class UnlocatableError(ValueError):
    """The bytes do not follow the definition (or use a type the locator does not handle)."""


@dataclass
class _Cursor:
    raw: bytes
    base: int  # payload start (CDR: after the 4-byte encapsulation)
    u32: struct.Struct
    pos: int = 0  # relative to base
    lens: list[int] = field(default_factory=list)  # absolute positions of the u32 prefixes


class Locator:
    """Byte offsets of fields in ROS 1 or CDR serialized messages (see the module doc)."""

    def __init__(self, fielddefs: rf.Fielddefs, cdr: bool) -> None:
        self.fielddefs, self.cdr = fielddefs, cdr

    def locate(self, typename: str, leaves: Sequence[rf.Resolved], raw: bytes) -> Located:
        """Per leaf (absolute offset, base type, string length), or None where the message is
        too short for the leaf's index; the positions of the length prefixes they depend on;
        the byte order."""
        order, base = "<", 0
        if self.cdr:
            if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
                raise UnlocatableError("not a CDR payload")
            order, base = ("<" if raw[1] == 1 else ">"), 4
        u32 = struct.Struct(order + "I")
        out: list[Hit | None] = []
        lens: set[int] = set()
        for leaf in leaves:
            if leaf.base not in rf.NUMERIC and leaf.base != "string":
                raise UnlocatableError("not a numeric or string leaf")
            cur = _Cursor(raw, base, u32)
            try:
                pos, bname, nbytes = self._locate(cur, typename, list(leaf.steps), 0)
            except ShortArrayError:
                out.append(None)
            except UnlocatableError:
                raise
            except Exception as err:  # struct.error, KeyError, … : bytes that do not fit
                raise UnlocatableError(str(err)) from err
            else:
                if pos + rf.SIZES.get(bname, nbytes) > len(raw):
                    raise UnlocatableError("field beyond the end of the message")
                out.append((pos, bname, nbytes))
            lens.update(cur.lens)
        return out, sorted(lens), order

    def _align(self, cur: _Cursor, size: int) -> None:
        if self.cdr and size > 1:
            a = min(size, 8)
            cur.pos = (cur.pos + a - 1) & -a

    def _count(self, cur: _Cursor) -> int:
        self._align(cur, 4)
        at = cur.base + cur.pos
        (n,) = cur.u32.unpack_from(cur.raw, at)
        cur.lens.append(at)
        cur.pos += 4
        return int(n)

    def _locate(self, cur: _Cursor, typename: str, steps: list[rf.Step], depth: int) -> Hit:
        if depth > rf.MAX_DEPTH:
            raise UnlocatableError("too deep")
        target = steps[0].name
        for name, desc in self.fielddefs[typename][1]:
            if name == target:
                return self._into(cur, desc, steps[1:], depth)
            if name == rf.EMPTY_MEMBER and not self.cdr:
                continue
            self._skip(cur, desc, depth)
        raise UnlocatableError(f"no field {target}")

    def _into(self, cur: _Cursor, desc: Any, steps: list[rf.Step], depth: int) -> Hit:
        kind = rf.kind_of(desc)
        if kind == Nodetype.BASE:
            bname = str(desc[1][0])
            if bname == "string" and not steps:
                n = self._count(cur) - (1 if self.cdr else 0)  # CDR strings end in a NUL
                if n < 0:
                    raise UnlocatableError("CDR string without its NUL")
                return cur.base + cur.pos, bname, n
            if steps or bname not in rf.SIZES:
                raise UnlocatableError("not a numeric leaf")
            self._align(cur, rf.SIZES[bname])
            return cur.base + cur.pos, bname, 0
        if kind == Nodetype.NAME:
            return self._locate(cur, desc[1], steps, depth + 1)
        sub, n = desc[1]
        index = steps[0].index
        if index is None:
            raise UnlocatableError("array without index")
        if kind == Nodetype.SEQUENCE:
            n = self._count(cur)
        if index >= n:
            raise ShortArrayError(index)
        self._skip_n(cur, sub, index, depth)
        return self._into(cur, sub, steps[1:], depth + 1)

    def _skip_n(self, cur: _Cursor, sub: Any, k: int, depth: int) -> None:
        if not k:
            return
        if rf.kind_of(sub) == Nodetype.BASE and sub[1][0] in rf.SIZES:
            size = rf.SIZES[sub[1][0]]
            self._align(cur, size)
            cur.pos += k * size
        else:
            limit = len(cur.raw)
            for _ in range(k):
                self._skip(cur, sub, depth + 1)
                if cur.base + cur.pos > limit:
                    raise UnlocatableError("past the end")

    def _skip(self, cur: _Cursor, desc: Any, depth: int) -> None:
        if depth > rf.MAX_DEPTH:
            raise UnlocatableError("too deep")
        kind = rf.kind_of(desc)
        if kind == Nodetype.BASE:
            bname = desc[1][0]
            if bname == "string":
                n = self._count(cur)  # (first: it moves cur.pos)
                cur.pos += n
                if cur.base + cur.pos > len(cur.raw):
                    raise UnlocatableError("string past the end")
            elif bname in rf.SIZES:
                self._align(cur, rf.SIZES[bname])
                cur.pos += rf.SIZES[bname]
            else:
                raise UnlocatableError(f"cannot skip {bname}")
        elif kind == Nodetype.NAME:
            for name, sub in self.fielddefs[desc[1]][1]:
                if name == rf.EMPTY_MEMBER and not self.cdr:
                    continue
                self._skip(cur, sub, depth + 1)
        else:
            sub, n = desc[1]
            self._skip_n(cur, sub, n if kind == Nodetype.ARRAY else self._count(cur), depth)


@dataclass
class Extracted:
    """Fast-path result for one block of messages: per leaf the values and where they are valid
    (False: the dynamic array was too short); `done` marks the messages read by offset, the rest
    must go through the deserializer; `samples` are message indices to cross-check."""

    values: list[npt.NDArray[Any]]
    valid: list[B8]
    done: B8
    samples: list[int]


def gather(buf: U8, at: I64, size: int) -> U8:
    """The `size` bytes at each of the positions `at`: an (n, size) array."""
    n = at.size
    if n > 1:
        step = int(at[1] - at[0])
        fits = step >= size and int(at[0]) + step * (n - 1) + size <= buf.size
        if fits and np.all(np.diff(at) == step):  # equally spaced: a strided view, copied once
            return np.array(as_strided(buf[int(at[0]) :], (n, size), (step, 1), writeable=False))
    out = np.empty((n, size), dtype=np.uint8)
    for j in range(size):
        out[:, j] = buf[at + j]
    return out


def extract(
    buf: U8, starts: I64, lengths: I64, locate: Callable[[bytes], Located], labels: Sequence[bool]
) -> Extracted:
    """Read the leaves of every message in `buf` (messages at `starts`, `lengths`) by offset,
    one class of identically laid-out messages at a time (float64 values; str for labels):
    the compiled `kernels.match_gather` checks each message against the class's reference and
    copies the fields' bytes, numpy views them as numbers."""
    from slpv_cli.io.ros.kernels import match_gather

    n = starts.size
    values, valid, done = unread(labels, n)
    samples: list[int] = []
    remaining = np.arange(n, dtype=np.int64)
    classes = tries = 0
    while remaining.size and classes < MAX_CLASSES and tries < 2 * MAX_CLASSES:
        tries += 1
        rep = int(remaining[0])
        s, length = int(starts[rep]), int(lengths[rep])
        raw = buf[s : s + length].tobytes()
        try:
            found, lens, order = locate(raw)
        except UnlocatableError:
            remaining = remaining[1:]  # the deserializer decides about this one
            continue
        checks = [(p, 4) for p in lens] + (
            [(0, 2)] if order == ">" or raw[:2] == b"\x00\x01" else []
        )
        fields = [(h[0], rf.SIZES.get(h[1], h[2])) for h in found if h is not None]
        c_off = np.array([p for p, _ in checks], dtype=np.int64)  # the bytes that must match
        c_len = np.array([w for _, w in checks], dtype=np.int64)
        expect = np.frombuffer(b"".join(raw[p : p + w] for p, w in checks), dtype=np.uint8)
        f_off = np.array([o for o, _ in fields], dtype=np.int64)  # the bytes to copy
        f_size = np.array([w for _, w in fields], dtype=np.int64)
        mask, mat = match_gather(
            buf, starts, lengths, remaining, length, c_off, c_len, expect, f_off, f_size
        )
        members = remaining[mask] if not mask.all() else remaining
        cols = _columns(mat if members is remaining else mat[mask], found, order)
        if cols is not None and members.size == n:  # one layout for the whole block: no scatter
            for i, col in cols.items():  # (the leaves not in `cols` are too short everywhere)
                values[i] = col.astype(object if labels[i] else np.float64, copy=False)
                valid[i] = np.ones(n, dtype=np.bool_)
            return Extracted(values, valid, np.ones(n, dtype=np.bool_), sorted({0, n // 2, n - 1}))
        if cols is not None:
            for i, col in cols.items():
                values[i][members] = col
                valid[i][members] = True
            done[members] = True
            samples += sorted({int(members[0]), int(members[members.size // 2]), int(members[-1])})
        remaining = remaining[~mask]
        classes += 1
    return Extracted(values, valid, done, samples)  # the deserializer decodes the rest


def _columns(mat: U8, found: list[Hit | None], order: str) -> dict[int, npt.NDArray[Any]] | None:
    """The located leaves of one class of messages from their gathered bytes (one row a
    message); None: a string is not UTF-8, so the deserializer decides about these messages."""
    out: dict[int, npt.NDArray[Any]] = {}
    col, k = 0, mat.shape[0]
    for i, hit in enumerate(found):
        if hit is None:
            continue
        _, bname, nbytes = hit
        size = rf.SIZES.get(bname, nbytes)
        part = mat if size == mat.shape[1] else np.ascontiguousarray(mat[:, col : col + size])
        col += size
        if bname != "string":
            data = part.view(order + rf.DTYPES[bname]).ravel()
            out[i] = (data != 0) if bname == "bool" else data
        elif not size:
            out[i] = np.full(k, "", dtype=object)
        else:
            try:
                out[i] = np.char.decode(part.view(f"S{size}").ravel(), "utf-8")
            except UnicodeDecodeError:
                return None
    return out


def unread(labels: Sequence[bool], n: int) -> tuple[list[npt.NDArray[Any]], list[B8], B8]:
    """Columns of `n` messages not read yet: values ("" for labels, else NaN), valid, done."""
    values = [np.full(n, "", dtype=object) if b else np.full(n, np.nan) for b in labels]
    return values, [np.zeros(n, dtype=np.bool_) for _ in labels], np.zeros(n, dtype=np.bool_)

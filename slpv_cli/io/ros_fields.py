"""ROS message definitions and messages, field by field.

Works on rosbags' type descriptors (``Typestore.fielddefs``: per type a list of
``(name, (Nodetype, …))``) and on the objects its deserializers return:

- `numeric_fields`: every numeric leaf of a type as a config path (``linear.x``, ``position[0]``);
- `resolve`: a signal path (names and indices) checked against a type, once per topic;
- `walk`: the same path on a decoded message (the library path);
- `Locator` / `extract`: the same path in the *serialized* bytes (the fast path). A field's byte
  offset depends only on the length prefixes (strings, sequences) before it, so the locator walks
  one message, records the positions of those prefixes, and every message of the same length whose
  prefixes hold the same values has the field at the same offset: numpy then reads it from all of
  them at once. This is exact, not a guess; the reader also checks a few messages per class
  against the deserializer and falls back to it on any difference.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Nodetype
from rosbags.typesys.base import normalize_fieldname

from slpv_cli.errors import ConfigError

Fielddefs = dict[str, tuple[Any, list[tuple[str, Any]]]]
I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

SIZES: dict[str, int] = {
    "bool": 1,
    "byte": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "int64": 8,
    "uint64": 8,
    "float32": 4,
    "float64": 8,
}
NUMERIC = frozenset(SIZES)
STRINGS = frozenset({"string", "wstring"})
# numpy dtypes of the base types (rosbags: byte is signed, char unsigned)
DTYPES: dict[str, str] = {
    "bool": "u1",
    "byte": "i1",
    "char": "u1",
    "int8": "i1",
    "uint8": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "int64": "i8",
    "uint64": "u8",
    "float32": "f4",
    "float64": "f8",
}
TIME_TYPES = frozenset({"builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration"})
# ROS 1 spells the time fields secs/nsecs; rosbags maps ROS 1 time to builtin_interfaces/Time
ROS1_TIME_NAMES = {"sec": "secs", "nanosec": "nsecs"}
TIME_ALIASES = {"secs": "sec", "nsecs": "nanosec"}
EMPTY_MEMBER = "structure_needs_at_least_one_member"  # rosbags' filler of empty ROS 2 structs
MAX_FIXED_EXPANDED = 64
_MAX_DEPTH = 24


class PathError(ValueError):
    """A signal path does not fit the message type (the reader adds the topic and the fields)."""


@dataclass(frozen=True)
class Step:
    """One step of a resolved path: a field (definition name, Python attribute) or an index."""

    name: str | None = None
    attr: str | None = None
    index: int | None = None
    dynamic: bool = False


@dataclass(frozen=True)
class Resolved:
    """A path checked against a type: `base` for a basic-type leaf, `struct` for a message."""

    steps: tuple[Step, ...]
    base: str | None
    struct: str | None
    text: str  # the path as the user wrote it (relative to the message)


def kind_of(desc: Any) -> Nodetype:
    return Nodetype(desc[0])


def type_label(desc: Any) -> str:
    kind = kind_of(desc)
    if kind == Nodetype.BASE:
        return str(desc[1][0])
    if kind == Nodetype.NAME:
        return str(desc[1])
    sub, n = desc[1]
    return f"{type_label(sub)}[{n if kind == Nodetype.ARRAY else ''}]"


def fields_of(fielddefs: Fielddefs, typename: str) -> list[tuple[str, Any]]:
    try:
        return list(fielddefs[typename][1])
    except KeyError:
        raise PathError(f"no definition of type {typename}") from None


# ------------------------------------------------------------------------------- listing


def numeric_fields(
    fielddefs: Fielddefs, typename: str, ros1: bool = False
) -> tuple[list[str], list[str]]:
    """All numeric leaves of `typename` as relative paths, and the arrays listed by their [0]
    (dynamic arrays, and fixed ones longer than MAX_FIXED_EXPANDED)."""
    paths: list[str] = []
    dynamic: list[str] = []

    def visit(tname: str, prefix: str, depth: int) -> None:
        if depth > _MAX_DEPTH:
            return
        for name, desc in fields_of(fielddefs, tname):
            if name == EMPTY_MEMBER:
                continue
            shown = ROS1_TIME_NAMES.get(name, name) if ros1 and tname in TIME_TYPES else name
            leaf(desc, f"{prefix}.{shown}" if prefix else shown, depth)

    def leaf(desc: Any, path: str, depth: int) -> None:
        kind = kind_of(desc)
        if kind == Nodetype.BASE:
            if desc[1][0] in NUMERIC:
                paths.append(path)
        elif kind == Nodetype.NAME:
            visit(desc[1], path, depth + 1)
        else:
            sub, n = desc[1]
            if kind == Nodetype.ARRAY and n <= MAX_FIXED_EXPANDED:
                for i in range(n):
                    leaf(sub, f"{path}[{i}]", depth + 1)
                return
            before = len(paths)
            leaf(sub, f"{path}[0]", depth + 1)
            if len(paths) > before:
                dynamic.append(path if kind == Nodetype.SEQUENCE else f"{path} (fixed, {n})")

    visit(typename, "", 0)
    return paths, dynamic


# ------------------------------------------------------------------------------- resolving


_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def parse_relative(text: str) -> tuple[str | int, ...]:
    """``header.stamp`` / ``a.b[2].c`` → ("a", "b", 2, "c"): a field path inside a message;
    ConfigError when malformed."""
    out: list[str | int] = []
    for part in text.split("."):
        m = _PART.match(part)
        if not m:
            raise ConfigError(
                f"'{text}' is not a field path such as 'header.stamp' or 'stamp' ('{part}')"
            )
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(out)


def resolve(fielddefs: Fielddefs, typename: str, fields: Sequence[str | int]) -> Resolved:
    """Check a path against a type (fields exist, indices only on arrays and within fixed
    sizes); the leaf may be a basic type or a message."""
    steps: list[Step] = []
    desc: Any = (Nodetype.NAME, typename)
    text = ""
    for item in fields:
        kind = kind_of(desc)
        if isinstance(item, int):
            text += f"[{item}]"
            if kind not in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                raise PathError(f"'{text[: -len(str(item)) - 2] or typename}' is not an array")
            sub, n = desc[1]
            if kind == Nodetype.ARRAY and item >= n:
                raise PathError(f"index [{item}] is out of range: '{text}' has {n} elements")
            steps.append(Step(index=item, dynamic=kind == Nodetype.SEQUENCE))
            desc = sub
            continue
        where = text or "the message"
        text = f"{text}.{item}" if text else item
        if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            raise PathError(f"'{where}' is an array ({type_label(desc)}): index it, as {where}[0]")
        if kind != Nodetype.NAME:
            raise PathError(f"'{where}' is a {type_label(desc)}, it has no field '{item}'")
        tname = desc[1]
        defs = dict(fields_of(fielddefs, tname))
        name = item
        if name not in defs and tname in TIME_TYPES and name in TIME_ALIASES:
            name = TIME_ALIASES[name]
        if name not in defs or name == EMPTY_MEMBER:
            raise PathError(f"{tname} has no field '{item}' (at '{text}')")
        steps.append(Step(name=name, attr=normalize_fieldname(name)))
        desc = defs[name]
    kind = kind_of(desc)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        raise PathError(f"'{text}' is an array ({type_label(desc)}): index it, as {text}[0]")
    if kind == Nodetype.NAME:
        return Resolved(tuple(steps), None, str(desc[1]), text)
    return Resolved(tuple(steps), str(desc[1][0]), None, text)


def time_leaves(fielddefs: Fielddefs, typename: str, fields: Sequence[str | int]) -> list[Resolved]:
    """A time field: [sec, nanosec] of a builtin_interfaces Time/Duration, or [a number]."""
    res = resolve(fielddefs, typename, fields)
    if res.struct in TIME_TYPES:
        return [
            Resolved((*res.steps, Step(name=n, attr=n)), base, None, f"{res.text}.{n}")
            for n, base in (("sec", "int32"), ("nanosec", "uint32"))
        ]
    if res.struct is not None:
        raise PathError(
            f"'{res.text}' is a {res.struct} message, not a time (builtin_interfaces/Time) "
            "or a number of seconds"
        )
    if res.base not in NUMERIC:
        raise PathError(f"'{res.text}' is a {res.base}, not a time or a number of seconds")
    return [res]


# ------------------------------------------------------------------------------- decoded messages


class MissingIndexError(LookupError):
    """A dynamic array of this message is shorter than the requested index."""


def walk(msg: object, steps: Sequence[Step]) -> Any:
    obj: Any = msg
    for st in steps:
        if st.index is None:
            obj = getattr(obj, st.attr or "")
        else:
            if st.index >= len(obj):
                raise MissingIndexError(st.index)
            obj = obj[st.index]
    return obj


def as_float(value: Any) -> float:
    return float(value)


# ------------------------------------------------------------------------------- bytes


class ShortArrayError(LookupError):
    """The message's dynamic array is too short for the index (the `lens` so far explain why)."""


class UnlocatableError(ValueError):
    """The bytes do not follow the definition (or use a type the locator does not handle)."""


@dataclass
class _Cursor:
    raw: bytes
    base: int  # payload start (CDR: after the 4-byte encapsulation)
    cdr: bool
    u32: struct.Struct
    pos: int = 0  # relative to base
    lens: list[int] = field(default_factory=list)  # absolute positions of the u32 prefixes


class Locator:
    """Byte offsets of fields in ROS 1 or CDR serialized messages (see the module doc)."""

    def __init__(self, fielddefs: Fielddefs, cdr: bool) -> None:
        self.fielddefs = fielddefs
        self.cdr = cdr

    def locate(
        self, typename: str, leaves: Sequence[Resolved], raw: bytes
    ) -> tuple[list[tuple[int, str] | None], list[int], str]:
        """Per leaf (absolute offset, base type), or None where the message is too short for the
        leaf's index; the positions of the length prefixes they depend on; the byte order."""
        if self.cdr:
            if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
                raise UnlocatableError("not a CDR payload")
            order = "<" if raw[1] == 1 else ">"
            base = 4
        else:
            order, base = "<", 0
        u32 = struct.Struct(order + "I")
        out: list[tuple[int, str] | None] = []
        lens: set[int] = set()
        for leaf in leaves:
            if leaf.base is None or leaf.base not in NUMERIC:
                raise UnlocatableError("not a numeric leaf")
            cur = _Cursor(raw, base, self.cdr, u32)
            try:
                pos, bname = self._locate(cur, typename, list(leaf.steps), 0)
            except ShortArrayError:
                out.append(None)
            except UnlocatableError:
                raise
            except Exception as err:  # struct.error, KeyError, … : bytes that do not fit
                raise UnlocatableError(str(err)) from None
            else:
                if pos + SIZES[bname] > len(raw):
                    raise UnlocatableError("field beyond the end of the message")
                out.append((pos, bname))
            lens.update(cur.lens)
        return out, sorted(lens), order

    # -- walking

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
        if cur.base + cur.pos > len(cur.raw) + 1:
            raise UnlocatableError("past the end")
        return int(n)

    def _locate(
        self, cur: _Cursor, typename: str, steps: list[Step], depth: int
    ) -> tuple[int, str]:
        if depth > _MAX_DEPTH:
            raise UnlocatableError("too deep")
        target = steps[0].name
        for name, desc in self.fielddefs[typename][1]:
            if name == target:
                return self._into(cur, desc, steps[1:], depth)
            if name == EMPTY_MEMBER and not self.cdr:
                continue
            self._skip(cur, desc, depth)
        raise UnlocatableError(f"no field {target}")

    def _into(self, cur: _Cursor, desc: Any, steps: list[Step], depth: int) -> tuple[int, str]:
        kind = kind_of(desc)
        if kind == Nodetype.BASE:
            bname = str(desc[1][0])
            if steps or bname not in SIZES:
                raise UnlocatableError("not a numeric leaf")
            self._align(cur, SIZES[bname])
            return cur.base + cur.pos, bname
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
        if kind_of(sub) == Nodetype.BASE and sub[1][0] in SIZES:
            size = SIZES[sub[1][0]]
            self._align(cur, size)
            cur.pos += k * size
        else:
            limit = len(cur.raw)
            for _ in range(k):
                self._skip(cur, sub, depth + 1)
                if cur.base + cur.pos > limit:
                    raise UnlocatableError("past the end")

    def _skip(self, cur: _Cursor, desc: Any, depth: int) -> None:
        if depth > _MAX_DEPTH:
            raise UnlocatableError("too deep")
        kind = kind_of(desc)
        if kind == Nodetype.BASE:
            bname = desc[1][0]
            if bname == "string":
                n = self._count(cur)
                cur.pos += n
                if cur.base + cur.pos > len(cur.raw):
                    raise UnlocatableError("string past the end")
            elif bname in SIZES:
                self._align(cur, SIZES[bname])
                cur.pos += SIZES[bname]
            else:
                raise UnlocatableError(f"cannot skip {bname}")
        elif kind == Nodetype.NAME:
            for name, sub in self.fielddefs[desc[1]][1]:
                if name == EMPTY_MEMBER and not self.cdr:
                    continue
                self._skip(cur, sub, depth + 1)
        elif kind == Nodetype.ARRAY:
            sub, n = desc[1]
            self._skip_n(cur, sub, n, depth)
        else:
            sub, _ = desc[1]
            n = self._count(cur)
            self._skip_n(cur, sub, n, depth)


@dataclass
class Extracted:
    """Fast-path result for one block of messages: per leaf the values and where they are valid
    (False: the dynamic array was too short); `done` marks the messages read by offset, the rest
    must go through the deserializer; `samples` are message indices to cross-check."""

    values: list[F64]
    valid: list[B8]
    done: B8
    samples: list[int]
    classes: int


def gather(buf: npt.NDArray[np.uint8], at: I64, size: int) -> npt.NDArray[np.uint8]:
    """The `size` bytes at each of the positions `at`: an (n, size) array."""
    n = at.size
    if n > 1:
        step = int(at[1] - at[0])
        fits = step >= size and int(at[0]) + step * (n - 1) + size <= buf.size
        if fits and np.all(np.diff(at) == step):  # equally spaced: a strided view, copied once
            view = np.lib.stride_tricks.as_strided(
                buf[int(at[0]) :], shape=(n, size), strides=(step, 1), writeable=False
            )
            return np.array(view)
    out = np.empty((n, size), dtype=np.uint8)
    for j in range(size):
        out[:, j] = buf[at + j]
    return out


def extract(
    buf: npt.NDArray[np.uint8],
    starts: I64,
    lengths: I64,
    locate: Callable[[bytes], tuple[list[tuple[int, str] | None], list[int], str]],
    n_leaves: int,
    cdr: bool,
    max_classes: int = 16,
) -> Extracted:
    """Read the leaves of every message in `buf` (messages at `starts`, `lengths`) by offset,
    one class of identically laid-out messages at a time."""
    n = starts.size
    values = [np.full(n, np.nan) for _ in range(n_leaves)]
    valid = [np.zeros(n, dtype=np.bool_) for _ in range(n_leaves)]
    done = np.zeros(n, dtype=np.bool_)
    samples: list[int] = []
    remaining = np.arange(n, dtype=np.int64)
    classes = tries = 0
    while remaining.size and classes < max_classes and tries < 2 * max_classes:
        tries += 1
        rep = int(remaining[0])
        s, length = int(starts[rep]), int(lengths[rep])
        raw = buf[s : s + length].tobytes()
        try:
            found, lens, order = locate(raw)
        except UnlocatableError:
            remaining = remaining[1:]  # the deserializer decides about this one
            continue
        members = remaining[lengths[remaining] == length]
        m_starts = starts[members]
        mask = np.ones(members.size, dtype=np.bool_)
        checks = [(p, 4) for p in lens] + (
            [(0, 2)] if order == ">" or raw[:2] == b"\x00\x01" else []
        )
        for p, width in checks:
            for j in range(width):
                mask &= buf[m_starts + p + j] == raw[p + j]
        members, m_starts = members[mask], m_starts[mask]
        for i, hit in enumerate(found):
            if hit is None:
                continue
            off, bname = hit
            size = SIZES[bname]
            data = gather(buf, m_starts + off, size).view(order + DTYPES[bname]).ravel()
            vals = (data != 0).astype(np.float64) if bname == "bool" else data.astype(np.float64)
            values[i][members] = vals
            valid[i][members] = True
        done[members] = True
        samples += sorted({int(members[0]), int(members[members.size // 2]), int(members[-1])})
        if members.size == remaining.size:
            remaining = remaining[:0]
        else:
            keep = np.ones(remaining.size, dtype=np.bool_)
            keep[np.searchsorted(remaining, members)] = False
            remaining = remaining[keep]
        classes += 1
    return Extracted(values, valid, done, samples, classes)

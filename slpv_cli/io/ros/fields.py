"""ROS message definitions, field by field: the one place that knows signal paths.

Works on rosbags' type descriptors (``Typestore.fielddefs``: per type a list of
``(name, (Nodetype, …))``) and on the objects its deserializers return, for every reader:

- `numeric_fields` / `listed`: the numeric leaves of a type as config paths (``/t.linear.x``,
  ``/t.position[0]``), one rule for arrays (fixed ones up to MAX_FIXED_EXPANDED elements
  expanded, longer and dynamic ones shown by their ``[0]``), at most FIELD_CAP listed;
- `resolve`: a signal path (names and indices) checked against a type, once per topic;
- `time_fields` / `time_leaves`: the one time-source rule ("log", "header" or a field path);
- `walk`: the same path on a decoded message (the library path; `ros.locate` is the byte path);
- `DTYPES`: the numpy dtype of every basic type (``bool`` read as ``u1``, non-zero = 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rosbags.interfaces import Nodetype
from rosbags.typesys.base import normalize_fieldname

from slpv_cli.io.messages import parse_fields

Fielddefs = dict[str, tuple[Any, list[tuple[str, Any]]]]

# numpy dtypes of the base types (rosbags: byte is signed, char unsigned)
DTYPES: dict[str, str] = {
    "bool": "u1", "byte": "i1", "char": "u1", "float32": "f4", "float64": "f8",
    "int8": "i1", "int16": "i2", "int32": "i4", "int64": "i8",
    "uint8": "u1", "uint16": "u2", "uint32": "u4", "uint64": "u8",
}  # fmt: skip
SIZES: dict[str, int] = {name: int(dt[1]) for name, dt in DTYPES.items()}  # bytes
NUMERIC = frozenset(SIZES)
STRINGS = frozenset({"string", "wstring"})
TIME_TYPES = frozenset({"builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration"})
# ROS 1 spells the time fields secs/nsecs; rosbags maps ROS 1 time to builtin_interfaces/Time
ROS1_TIME_NAMES = {"sec": "secs", "nanosec": "nsecs"}
TIME_ALIASES = {"secs": "sec", "nsecs": "nanosec"}
EMPTY_MEMBER = "structure_needs_at_least_one_member"  # rosbags' filler of empty ROS 2 structs
MAX_FIXED_EXPANDED = 64
FIELD_CAP = 200  # numeric fields listed per topic by inspect
MAX_DEPTH = 24


class PathError(ValueError):
    """A signal path does not fit the message type (the reader adds the topic and the fields)."""


@dataclass(frozen=True)
class Step:
    """One step of a resolved path: a field (definition name, Python attribute) or an index."""

    name: str | None = None
    attr: str | None = None
    index: int | None = None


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


def numeric_fields(
    fielddefs: Fielddefs, typename: str, ros1: bool = False
) -> tuple[list[str], list[str], list[str]]:
    """All numeric leaves of `typename` as relative paths, the arrays listed by their [0]
    (dynamic arrays, and fixed ones longer than MAX_FIXED_EXPANDED) and the string leaves."""
    paths: list[str] = []
    dynamic: list[str] = []
    strings: list[str] = []

    def visit(tname: str, prefix: str, depth: int) -> None:
        if depth > MAX_DEPTH or len(paths) > 4 * FIELD_CAP:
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
            elif desc[1][0] in STRINGS:
                strings.append(path)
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
    return paths, dynamic, strings


def short_list(items: Sequence[str], limit: int = 12) -> str:
    shown = ", ".join(items[:limit])
    return shown + (f", … ({len(items)} in all)" if len(items) > limit else "")


def listed(
    topic: str, rel: Sequence[str], dynamic: Sequence[str], strings: Sequence[str]
) -> tuple[list[str], list[str]]:
    """What inspect shows of a topic's fields, whatever the container: the numeric paths
    (topic included, at most FIELD_CAP) and the notes on the rest."""
    paths = [f"{topic}.{p}" for p in rel]
    notes: list[str] = []
    if dynamic:
        notes.append(
            "dynamic arrays (shown as [0]; any index may be used): " + short_list(dynamic, 8)
        )
    if len(paths) > FIELD_CAP:
        notes.append(f"{len(paths) - FIELD_CAP} more numeric fields not listed")
        paths = paths[:FIELD_CAP]
    if strings:
        notes.append("string fields (labels): " + short_list([f"{topic}.{p}" for p in strings]))
    return paths, notes


def time_fields(time: str, topic: str) -> tuple[str | int, ...] | None:
    """The time source of a signal: None for the log time, else the field path (relative to
    the message) that holds the stamp; "header" is ``header.stamp``. PathError if malformed."""
    text = time.strip()
    if text in ("", "log"):
        return None
    if text == "header":
        return ("header", "stamp")
    if (got := parse_fields(text.removeprefix(topic + "."))) is None:
        raise PathError(
            f"time source '{time}' is not 'log', 'header' or a field path such as "
            "'header.stamp' or 't'"
        )
    return got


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
            steps.append(Step(index=item))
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
        name = TIME_ALIASES.get(item, item) if tname in TIME_TYPES and item not in defs else item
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

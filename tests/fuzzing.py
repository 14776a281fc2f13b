"""Helpers of the fuzzing suite (tests/test_fuzz_*.py): a TOML writer that also writes NaN, inf
and raw text, mutations of log files (truncation, byte flips, zeroed blocks, oversized length
fields at the formats' real length fields), and the property every run must have.

Bounded by default (CI); `SLPV_FUZZ_EXAMPLES=1000` runs that many examples per test (random,
not derandomized), see README "Fuzzing".
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from typer.testing import CliRunner, Result

from slpv_cli.cli import app
from slpv_cli.config import load_schema

LONG = int(os.environ.get("SLPV_FUZZ_EXAMPLES", "0"))
TIMEOUT_S = 120  # an example running longer than this is a hang


def fuzz_settings(ci_examples: int) -> settings:
    """`ci_examples` per test, derandomized (the same inputs on every CI run); with
    SLPV_FUZZ_EXAMPLES set, that many, random."""
    phases = [Phase.explicit, Phase.reuse, Phase.generate, Phase.target]
    return settings(
        max_examples=LONG or ci_examples,
        derandomize=not LONG,
        # the long run reports a failing input as found (shrinking a log mutant can take hours)
        phases=phases if LONG else [*phases, Phase.shrink],
        deadline=None,
        database=None,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
        ],
    )


# ------------------------------------------------------------------------------ TOML writing


class Raw(str):
    """TOML text written as is (e.g. a 600-deep array)."""


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v: Any) -> str:
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {v!r}")


def _table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _table_array(v):
            out.append(f"{_key(k)} = {toml_value(v)}")
    for k, v in table.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, Mapping):
            out.append(f"\n[{name}]")
            _emit(v, name, out)
        elif _table_array(v):
            for item in v:
                out.append(f"\n[[{name}]]")
                _emit(item, name, out)


def dump_toml(doc: Mapping[str, Any]) -> str:
    out: list[str] = []
    _emit(doc, "", out)
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------- hostile values

SPECIAL_FLOATS = [
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-308, 5e-324, 0.0, -0.0, -1.0, 1e300,
    1e-300, 1e-12, 1e9, 1e12, 0.5, 2.0,
]  # fmt: skip
SPECIAL_INTS = [0, -1, 1, 2, 3, 7, 9, 2**31, 2**53 + 1, 10**18, -(2**63), 2**63 - 1]
DELETE = object()  # remove the key


def _deep(depth: int) -> Raw:
    return Raw("[" * depth + "]" * depth)


hostile_scalars = st.one_of(
    st.sampled_from(SPECIAL_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(SPECIAL_INTS),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.text(max_size=12),
    st.booleans(),
)
hostile_values = st.one_of(
    hostile_scalars,
    st.lists(hostile_scalars, max_size=4),
    st.lists(st.sampled_from(SPECIAL_FLOATS), min_size=1, max_size=9),
    st.dictionaries(st.text(min_size=1, max_size=5), hostile_scalars, max_size=2),
    st.integers(min_value=1, max_value=600).map(_deep),
    st.just(DELETE),
)


RANGES: dict[tuple[str | int, ...], Mapping[str, Any]] = {}  # key path → its number schema


def schema_keys(schema: Mapping[str, Any] | None = None) -> list[tuple[str | int, ...]]:
    """Every key path of the config schema (arrays of tables: their first and second item);
    fills RANGES with the numeric keys' schemas."""
    root = schema or load_schema("config.schema.json")
    defs = root.get("$defs", {})
    out: list[tuple[str | int, ...]] = []

    def walk(node: Mapping[str, Any], path: tuple[str | int, ...]) -> None:
        if "$ref" in node:
            node = {**defs[node["$ref"].split("/")[-1]], **node}
        if path:
            out.append(path)
            if node.get("type") in ("number", "integer"):
                RANGES[path] = node
        if node.get("type") == "object":
            for k, sub in node.get("properties", {}).items():
                walk(sub, (*path, k))
            for pattern in node.get("patternProperties", {}):
                if pattern == "^[ab][0-9]$":
                    for k in ("a0", "a1", "a2", "b0", "b1", "a9"):
                        out.append((*path, k))
        elif node.get("type") == "array" and node.get("items", {}).get("type") == "object":
            for i in (0, 1):
                walk(node["items"], (*path, i))
            out.append((*path, 5))  # an item that does not exist

    walk(root, ())
    return out


def _in_range(node: Mapping[str, Any]) -> st.SearchStrategy[Any]:
    """Values the schema accepts for a number key, its bounds included: odd but valid."""
    lo = node.get("minimum", node.get("exclusiveMinimum", -1e12))
    hi = node.get("maximum", node.get("exclusiveMaximum", 1e12))
    if node.get("type") == "integer":
        return st.integers(min_value=int(lo), max_value=int(min(hi, 2**63 - 1)))
    edges = [v for v in (lo, hi) if v is not None]
    return st.one_of(
        st.sampled_from(edges),
        st.floats(min_value=lo, max_value=hi, exclude_min=True, exclude_max=True),
        st.floats(min_value=-30, max_value=30).map(lambda e: 10.0**e).filter(lambda v: lo < v < hi),
    )


def key_and_value(keys: list[tuple[str | int, ...]]) -> st.SearchStrategy[tuple[Any, Any]]:
    """A key path and a value for it: hostile, or (for number keys) inside its range."""

    def value_for(path: tuple[str | int, ...]) -> st.SearchStrategy[tuple[Any, Any]]:
        values = hostile_values
        if path in RANGES:
            values = st.one_of(hostile_values, _in_range(RANGES[path]), _in_range(RANGES[path]))
        return st.tuples(st.just(path), values)

    return st.sampled_from(keys).flatmap(value_for)


def set_key(doc: dict[str, Any], path: tuple[str | int, ...], value: Any) -> None:
    """Set (or with DELETE remove) the key at `path`, creating tables on the way."""
    node: Any = doc
    for part in path[:-1]:
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                return
            node = node[part]
        else:
            if not isinstance(node, dict):
                return
            node = node.setdefault(part, {})
    last = path[-1]
    if isinstance(last, int):
        if isinstance(node, list) and last < len(node):
            if value is DELETE:
                del node[last]
            else:
                node[last] = value
        return
    if not isinstance(node, dict):
        return
    if value is DELETE:
        node.pop(last, None)
    else:
        node[last] = value


# --------------------------------------------------------------------------- log mutations

MCAP_MAGIC = b"\x89MCAP0\r\n"


def mcap_length_fields(data: bytes) -> list[tuple[int, int]]:
    """(offset, width) of every top-level record's u64 length in an MCAP file."""
    out = []
    pos = len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        out.append((pos + 1, 8))
        if data[pos] == 0x06 and pos + 9 + 40 <= len(data):  # chunk: records length at +36
            out.append((pos + 9 + 32, 8))
        pos += 9 + length
    return out


def ros1_length_fields(data: bytes) -> list[tuple[int, int]]:
    """(offset, width) of every record's header and data length (u32) in a ROS 1 bag, and of
    the header fields' lengths."""
    out = []
    pos = data.find(b"\n") + 1
    while pos + 4 <= len(data):
        (hlen,) = struct.unpack_from("<I", data, pos)
        out.append((pos, 4))
        f = pos + 4
        while f + 4 <= min(pos + 4 + hlen, len(data)):
            (flen,) = struct.unpack_from("<I", data, f)
            out.append((f, 4))
            f += 4 + flen
        dpos = pos + 4 + hlen
        if dpos + 4 > len(data):
            break
        (dlen,) = struct.unpack_from("<I", data, dpos)
        out.append((dpos, 4))
        pos = dpos + 4 + dlen
    return out


def sqlite_length_fields(data: bytes) -> list[tuple[int, int]]:
    """The page size (u16 BE at 16), the page count (u32 BE at 28) and the freelist fields."""
    return [(16, 2), (28, 4), (32, 4), (36, 4)] if data.startswith(b"SQLite format 3") else []


def length_fields(name: str, data: bytes) -> list[tuple[int, int]]:
    if data.startswith(MCAP_MAGIC):
        return mcap_length_fields(data)
    if data.startswith(b"#ROSBAG V2.0"):
        return ros1_length_fields(data)
    if name.endswith(".db3"):
        return sqlite_length_fields(data)
    return []


@dataclass(frozen=True)
class Mutation:
    kind: str  # truncate | flip | zero | oversize
    where: float  # 0..1: position in the file (or index among its length fields)
    size: int  # flips: count; zero: block length; oversize: which big value
    bit: int = 0


mutations = st.lists(
    st.builds(
        Mutation,
        kind=st.sampled_from(["truncate", "flip", "zero", "oversize", "oversize"]),
        where=st.floats(min_value=0.0, max_value=1.0),
        size=st.integers(min_value=1, max_value=4096),
        bit=st.integers(min_value=0, max_value=7),
    ),
    min_size=1,
    max_size=3,
)
BIG = [2**31 - 1, 2**32 - 1, 2**63 - 1, 2**64 - 1, 2**40, 0]


def mutate(name: str, data: bytes, ops: list[Mutation]) -> bytes:
    buf = bytearray(data)
    for op in ops:
        if not buf:
            break
        at = min(int(op.where * len(buf)), len(buf) - 1)
        if op.kind == "truncate":
            del buf[at:]
        elif op.kind == "flip":
            step = max(1, len(buf) // op.size)
            for k in range(min(op.size, 16)):
                i = (at + k * step) % len(buf)
                buf[i] ^= 1 << ((op.bit + k) % 8)
        elif op.kind == "zero":
            buf[at : at + op.size] = bytes(len(buf[at : at + op.size]))
        else:
            fields = length_fields(name, bytes(buf)) or [(at, 4)]
            off, width = fields[min(int(op.where * len(fields)), len(fields) - 1)]
            value = BIG[op.size % len(BIG)] % (1 << (8 * width))
            order = ">" if name.endswith(".db3") else "<"
            fmt = {2: "H", 4: "I", 8: "Q"}[width]
            if off + width <= len(buf):
                struct.pack_into(order + fmt, buf, off, value)
    return bytes(buf)


# ------------------------------------------------------------------------------ the property


class Hang(BaseException):
    """An example ran longer than TIMEOUT_S (a BaseException: no `except Exception` eats it)."""


@contextlib.contextmanager
def time_limit(seconds: int = TIMEOUT_S) -> Iterator[None]:
    def fire(_sig: int, _frame: object) -> None:
        raise Hang(f"no result after {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def invoke(*args: str | Path) -> Result:
    with time_limit():
        return CliRunner().invoke(app, [str(a) for a in args])


def check_outcome(res: Result, what: str) -> str:
    """Exit 0, or exit 2 with one line and no traceback; never anything else. Returns 'ok' or
    'error' (for the counts)."""
    out = res.output
    assert res.exit_code in (0, 2), f"{what}: exit {res.exit_code}\n{out}\n{res.exception!r}"
    assert "Traceback" not in out, f"{what}: a traceback\n{out}"
    if res.exit_code == 2:
        lines = [ln for ln in out.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:"), f"{what}: not one line\n{out}"
        return "error"
    return "ok"


def check_summary(folder: Path) -> None:
    """A valid result: summary.json validates against the summary schema, and lists the files."""
    import jsonschema

    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    jsonschema.validate(summary, load_schema("summary.schema.json"))
    for name in summary["outputs"]:
        assert (folder / name).is_file(), name


COUNTS: dict[str, dict[str, int]] = {}


def count(test: str, outcome: str) -> None:
    COUNTS.setdefault(test, {}).setdefault(outcome, 0)
    COUNTS[test][outcome] += 1

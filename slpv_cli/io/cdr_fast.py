"""Fast, vectorized MCAP / CDR decoding: numba record scanners and the fixed-layout CDR path.

* `index_records` walks the records of an MCAP byte range (a decompressed chunk, the data
  section of an unindexed file or the summary section) in one compiled pass: opcode, offset,
  length and, for Message records, channel id and log time.
* `select_messages` does the same for the wanted channels only, grouped by channel.
* `parse_chunk_indexes` decodes the Chunk Index records of the summary without Python loops.
* `cdr_layout` walks a ROS 2 message definition (rosbags field definitions) over one CDR
  payload and returns where every field sits (`Layout`) plus the byte offsets of the length
  prefixes (string lengths, sequence counts) that decide the layout. If every payload of a
  channel has the same length, the same encapsulation header and the same values at those
  prefixes, all payloads share the layout (the layout is a function of the prefixes read in
  order); `extract_fixed` checks exactly that for every payload and copies the wanted fields'
  bytes side by side, ready for numpy views.

CDR (XCDR1, as ROS 2 writes it): a 4-byte encapsulation header (byte 1: 1 = little endian),
then the fields, each primitive aligned to its size (at most 8) relative to the first byte
after the header; strings are a uint32 length (with the NUL) + bytes + NUL, sequences a
uint32 count + elements, fixed arrays just the elements.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numba import njit

U8 = npt.NDArray[np.uint8]
I64 = npt.NDArray[np.int64]
I32 = npt.NDArray[np.int32]

# rosbags' CDR interpretation (serde/primitives.py): ROS 2 `byte` is read as int8, `char` as
# uint8. The fast path follows it so that both paths give identical numbers.
PRIMITIVES: dict[str, str] = {
    "bool": "?",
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
SIZES: dict[str, int] = {k: np.dtype(v).itemsize for k, v in PRIMITIVES.items()}

# rosbags.interfaces.Nodetype values (kept as ints so this module does not depend on the enum)
BASE, NAME, ARRAY, SEQUENCE = 1, 2, 3, 4

MAX_NODES = 20_000  # larger messages (e.g. long arrays of structs) use the library path


# ----------------------------------------------------------------------------- record scanning


@njit(cache=True, inline="always")
def _u64(buf: U8, pos: int) -> int:  # pragma: no cover - compiled
    v = 0
    for j in range(8):
        v += int(buf[pos + j]) << (8 * j)
    return v


@njit(cache=True, inline="always")
def _u32(buf: U8, pos: int) -> int:  # pragma: no cover - compiled
    v = 0
    for j in range(4):
        v += int(buf[pos + j]) << (8 * j)
    return v


@njit(cache=True, nogil=True)
def index_records(
    buf: U8, start: int, end: int, max_records: int
) -> tuple[int, int, U8, I64, I64, I32, I64]:  # pragma: no cover - compiled
    """Records in buf[start:end], at most `max_records` of them.

    Returns (bad, next_pos, opcode, offset, length, channel, log_time): `bad` is -1 when the
    records tile the range exactly, else the offset of the first record that does not fit;
    `next_pos` is where scanning stopped (== end when done). `channel` is -1 for non-message
    records and -2 for a message record too short to hold its header; `offset` is the start
    of the record (its opcode byte), `length` the content length.
    """
    pos = start
    n = 0
    bad = -1
    while pos < end and n < max_records:
        if end - pos < 9:
            bad = pos
            break
        ln = _u64(buf, pos + 1)
        if ln < 0 or ln > end - pos - 9:
            bad = pos
            break
        pos += 9 + ln
        n += 1
    op = np.empty(n, np.uint8)
    off = np.empty(n, np.int64)
    length = np.empty(n, np.int64)
    chan = np.empty(n, np.int32)
    logt = np.empty(n, np.int64)
    pos = start
    for i in range(n):
        o = buf[pos]
        ln = _u64(buf, pos + 1)
        op[i] = o
        off[i] = pos
        length[i] = ln
        if o == 5:
            if ln >= 22:
                chan[i] = np.int32(buf[pos + 9]) | (np.int32(buf[pos + 10]) << 8)
                logt[i] = _u64(buf, pos + 15)
            else:
                chan[i] = -2
                logt[i] = 0
        else:
            chan[i] = -1
            logt[i] = 0
        pos += 9 + ln
    return bad, pos, op, off, length, chan, logt


@njit(cache=True)
def parse_chunk_indexes(
    buf: U8, offsets: I64, lengths: I64
) -> tuple[int, npt.NDArray[np.int64], I64, I32, I64]:  # pragma: no cover - compiled
    """Decode Chunk Index records (opcode 0x08) starting at `offsets` (record starts).

    Returns (bad, table, map_chunk, map_channel, map_offset): `bad` = -1 or the index of a
    malformed record; `table[i]` = message_start_time, message_end_time, chunk_start_offset,
    chunk_length, message_index_length, compressed_size, uncompressed_size, compression code
    (0 none, 1 zstd, 2 lz4, 3 other), compression string offset, its length; the message index
    offsets of all chunks flattened into (chunk, channel, file offset) rows.
    """
    n = offsets.size
    table = np.zeros((n, 10), np.int64)
    total = 0
    bad = -1
    for i in range(n):
        p = offsets[i] + 9
        mlen = _u32(buf, p + 32) if lengths[i] >= 36 else 0
        if lengths[i] < 36 or mlen + 36 + 8 + 4 + 16 > lengths[i]:
            bad = i
            break
        total += mlen // 10
    map_chunk = np.empty(total, np.int64)
    map_chan = np.empty(total, np.int32)
    map_off = np.empty(total, np.int64)
    if bad >= 0:
        return bad, table, map_chunk[:0], map_chan[:0], map_off[:0]
    k = 0
    for i in range(n):
        p = offsets[i] + 9
        end = p + lengths[i]
        table[i, 0] = _u64(buf, p)
        table[i, 1] = _u64(buf, p + 8)
        table[i, 2] = _u64(buf, p + 16)
        table[i, 3] = _u64(buf, p + 24)
        mlen = _u32(buf, p + 32)
        q = p + 36
        if q + mlen + 8 + 4 > end:
            bad = i
            break
        for _ in range(mlen // 10):
            map_chunk[k] = i
            map_chan[k] = np.int32(buf[q]) | (np.int32(buf[q + 1]) << 8)
            map_off[k] = _u64(buf, q + 2)
            k += 1
            q += 10
        q = p + 36 + mlen
        table[i, 4] = _u64(buf, q)
        q += 8
        clen = _u32(buf, q)
        q += 4
        if q + clen + 16 > end:
            bad = i
            break
        code = 3
        if clen == 0:
            code = 0
        elif clen == 4 and buf[q] == 122 and buf[q + 1] == 115 and buf[q + 2] == 116:
            code = 1 if buf[q + 3] == 100 else 3  # "zstd"
        elif clen == 3 and buf[q] == 108 and buf[q + 1] == 122 and buf[q + 2] == 52:
            code = 2  # "lz4"
        table[i, 7] = code
        table[i, 8] = q
        table[i, 9] = clen
        q += clen
        table[i, 5] = _u64(buf, q)
        table[i, 6] = _u64(buf, q + 8)
    return bad, table, map_chunk[:k], map_chan[:k], map_off[:k]


@njit(cache=True, nogil=True)
def select_messages(
    buf: U8, start: int, end: int, slot_of: I32, nslots: int
) -> tuple[int, I64, I64, I64, I64]:  # pragma: no cover - compiled
    """The Message records of buf[start:end] whose channel has a slot (slot_of[channel] >= 0),
    grouped by slot, in record order within a slot.

    Returns (bad, bounds, log_time, payload_start, payload_length): slot k's messages are
    [bounds[k], bounds[k + 1]); `bad` = -1, or the offset of the first malformed record
    (records that do not tile the range, or a message record shorter than its header).
    """
    counts = np.zeros(nslots + 1, np.int64)
    pos = start
    bad = -1
    while pos < end:
        if end - pos < 9:
            bad = pos
            break
        ln = _u64(buf, pos + 1)
        if ln < 0 or ln > end - pos - 9:
            bad = pos
            break
        if buf[pos] == 5:
            if ln < 22:
                bad = pos
                break
            c = np.int64(buf[pos + 9]) | (np.int64(buf[pos + 10]) << 8)
            k = slot_of[c]
            if k >= 0:
                counts[k + 1] += 1
        pos += 9 + ln
    bounds = np.cumsum(counts)
    n = bounds[nslots]
    logt = np.empty(n, np.int64)
    dstart = np.empty(n, np.int64)
    dlen = np.empty(n, np.int64)
    fill = bounds[:nslots].copy()
    stop = end if bad < 0 else bad
    pos = start
    while pos < stop:
        ln = _u64(buf, pos + 1)
        if buf[pos] == 5:
            c = np.int64(buf[pos + 9]) | (np.int64(buf[pos + 10]) << 8)
            k = slot_of[c]
            if k >= 0:
                i = fill[k]
                logt[i] = _u64(buf, pos + 15)
                dstart[i] = pos + 31
                dlen[i] = ln - 22
                fill[k] = i + 1
        pos += 9 + ln
    return bad, bounds, logt, dstart, dlen


@njit(cache=True, nogil=True)
def extract_fixed(
    buf: U8,
    starts: I64,
    lengths: I64,
    size: int,
    check_off: I64,
    check_len: I64,
    expect: U8,
    field_off: I64,
    field_size: I64,
) -> tuple[bool, U8]:  # pragma: no cover - compiled
    """Verify that every payload has length `size` and the bytes `expect` at the check
    ranges (header, length prefixes), and copy the fields' bytes of every payload into one
    row per message (fields side by side)."""
    k = starts.size
    width = 0
    for f in range(field_size.size):
        width += field_size[f]
    out = np.empty(k * width, np.uint8)
    for i in range(k):
        if lengths[i] != size:
            return False, out[:0]
        s = starts[i]
        e = 0
        for c in range(check_off.size):
            o = s + check_off[c]
            for j in range(check_len[c]):
                if buf[o + j] != expect[e]:
                    return False, out[:0]
                e += 1
        w = i * width
        for f in range(field_off.size):
            o = s + field_off[f]
            for j in range(field_size[f]):
                out[w] = buf[o + j]
                w += 1
    return True, out


# ----------------------------------------------------------------------------- CDR layout


@dataclass(frozen=True)
class Prim:
    """A primitive at `offset` (bytes from the payload start, header included)."""

    offset: int
    base: str


@dataclass(frozen=True)
class PrimArray:
    """`count` primitives from `offset` (fixed array or sequence of primitives)."""

    offset: int
    count: int
    base: str


@dataclass(frozen=True)
class Str:
    """A string of `length` bytes (without the NUL) from `offset`."""

    offset: int
    length: int


Node = Prim | PrimArray | Str | dict[str, "Node"] | list["Node"]


@dataclass
class Layout:
    """Where the fields of one CDR payload sit; `prefixes` = (offset, value) of every uint32
    that decides the layout (string lengths, sequence counts)."""

    root: dict[str, Node]
    size: int
    header: int  # the first two bytes as little-endian uint16 (0x0100 = CDR_LE)
    little: bool
    prefixes: list[tuple[int, int]] = field(default_factory=list)


class _LayoutError(Exception):
    pass


class _Walker:
    def __init__(
        self, fielddefs: dict[str, tuple[object, list[tuple[str, object]]]], data: bytes
    ) -> None:
        self.defs = fielddefs
        self.data = data
        self.little = data[1] == 1
        self.order = "<" if self.little else ">"
        self.pos = 0  # relative to the byte after the encapsulation header
        self.nodes = 0
        self.prefixes: list[tuple[int, int]] = []

    def _count(self, k: int = 1) -> None:
        self.nodes += k
        if self.nodes > MAX_NODES:
            raise _LayoutError("too many fields")

    def _align(self, size: int) -> None:
        self.pos = (self.pos + size - 1) & -size

    def _need(self, nbytes: int) -> None:
        if self.pos + 4 + nbytes > len(self.data):
            raise _LayoutError("payload too short")

    def _u32(self) -> int:
        self._align(4)
        self._need(4)
        at = self.pos + 4
        value = int.from_bytes(self.data[at : at + 4], "little" if self.little else "big")
        self.prefixes.append((at, value))
        self.pos += 4
        return value

    def _string(self) -> Str:
        n = self._u32()
        if n < 1:
            raise _LayoutError("empty CDR string (no NUL)")
        self._need(n)
        node = Str(self.pos + 4, n - 1)
        self.pos += n
        return node

    def _base(self, name: str, count: int | None) -> Node:
        if name == "string":
            if count is None:
                return self._string()
            self._count(count)
            return [self._string() for _ in range(count)]
        if name not in SIZES:
            raise _LayoutError(f"type {name} not supported by the fast path")
        size = SIZES[name]
        n = 1 if count is None else count
        if n:  # an empty sequence has no element to align (CDR; rosbags does the same)
            self._align(size)
        self._need(size * n)
        at = self.pos + 4
        self.pos += size * n
        self._count()
        return Prim(at, name) if count is None else PrimArray(at, count, name)

    def desc(self, desc: tuple[int, object]) -> Node:
        kind, arg = int(desc[0]), desc[1]
        if kind == BASE:
            assert isinstance(arg, tuple)
            return self._base(str(arg[0]), None)
        if kind == NAME:
            return self.struct(str(arg))
        assert isinstance(arg, tuple)
        sub, n = arg
        count = int(n) if kind == ARRAY else self._u32()
        if count > len(self.data):
            raise _LayoutError("sequence longer than the payload")
        if int(sub[0]) == BASE:
            return self._base(str(sub[1][0]), count)
        self._count(count)
        return [self.struct(str(sub[1])) for _ in range(count)]

    def struct(self, typename: str) -> dict[str, Node]:
        if typename not in self.defs:
            raise _LayoutError(f"unknown type {typename}")
        out: dict[str, Node] = {}
        for fname, fdesc in self.defs[typename][1]:
            self._count()
            out[fname] = self.desc(fdesc)  # type: ignore[arg-type]
        return out


def cdr_layout(
    fielddefs: dict[str, tuple[object, list[tuple[str, object]]]], typename: str, data: bytes
) -> Layout | None:
    """The layout of one CDR payload of `typename`, or None if the fast path cannot use it
    (unknown encapsulation, wstring / float128 fields, a malformed or huge message)."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        return None
    walker = _Walker(fielddefs, data)
    try:
        root = walker.struct(typename)
    except (_LayoutError, RecursionError, IndexError, TypeError, ValueError):
        return None
    size = walker.pos + 4
    if not size <= len(data) <= size + 3:  # what rosbags accepts (alignment padding)
        return None
    return Layout(
        root=root,
        size=len(data),
        header=data[0] | (data[1] << 8),
        little=walker.little,
        prefixes=walker.prefixes,
    )


def dtype_of(base: str, little: bool) -> np.dtype[np.generic]:
    dt = np.dtype(PRIMITIVES[base])
    return dt.newbyteorder("<" if little else ">") if dt.itemsize > 1 else dt

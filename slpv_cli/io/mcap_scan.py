"""Compiled MCAP record scans (numba): where the speed of reading MCAP comes from.

* `index_records` walks the records of an MCAP byte range (a decompressed chunk) in one
  compiled pass: opcode, offset, length and, for Message records, channel id and log time.
* `select_messages` does the same for the wanted channels only, grouped by channel: the
  payload starts / lengths / log times of each, ready for `ros.columns` (numpy extraction).

Summary, chunk indexes, decompression and CRC checks are the `mcap` library's
(`mcap_file.McapFile`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

U8 = npt.NDArray[np.uint8]
I64 = npt.NDArray[np.int64]
I32 = npt.NDArray[np.int32]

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

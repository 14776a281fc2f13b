"""The compiled MCAP record scan (numba), where the speed of reading MCAP comes from:
`select_messages` finds, in one compiled call over a decompressed chunk, the Message records
of the wanted channels grouped by channel (payload starts / lengths / log times, for
`ros.columns`' numpy extraction) and where the other records (schemas, channels) are.
Summary, chunk indexes, decompression and CRC checks are the `mcap` library's (`mcap_file`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from slpv_cli.io.messages import I32, I64, U8


@njit(cache=True, inline="always")
def _u64(buf: U8, pos: int) -> int:  # pragma: no cover - compiled
    v = 0
    for j in range(8):
        v += int(buf[pos + j]) << (8 * j)
    return v


@njit(cache=True, nogil=True)
def select_messages(
    buf: U8, start: int, end: int, slot_of: I32, nslots: int
) -> tuple[int, I64, I64, I64, I64, I64]:  # pragma: no cover - compiled
    """The Message records of buf[start:end] whose channel has a slot (slot_of[channel] >= 0),
    grouped by slot, in record order within a slot, and the offsets of the other records.

    Returns (bad, bounds, log_time, payload_start, payload_length, others): slot k's messages
    are [bounds[k], bounds[k + 1]); `others` holds the offsets (opcode byte) of the records that
    are not messages; `bad` = -1, or the offset of the first malformed record (records that do
    not tile the range, or a message record shorter than its header).
    """
    counts = np.zeros(nslots + 1, np.int64)
    n_other = 0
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
        else:
            n_other += 1
        pos += 9 + ln
    bounds = np.cumsum(counts)
    n = bounds[nslots]
    logt = np.empty(n, np.int64)
    dstart = np.empty(n, np.int64)
    dlen = np.empty(n, np.int64)
    others = np.empty(n_other, np.int64)
    fill = bounds[:nslots].copy()
    stop = end if bad < 0 else bad
    pos = start
    j = 0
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
        else:
            others[j] = pos
            j += 1
        pos += 9 + ln
    return bad, bounds, logt, dstart, dlen, others

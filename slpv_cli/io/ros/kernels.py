"""The compiled inner loop of the byte-offset reader (`ros.locate.extract`), numba.

Imported on first use only: `slpv inspect` of a bag needs no compiled code.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.io.messages import I64, U8


@njit(cache=True, nogil=True)
def match_gather(
    buf: U8,
    starts: I64,
    lengths: I64,
    idx: I64,
    length: int,
    check_off: I64,
    check_len: I64,
    expect: U8,
    field_off: I64,
    field_size: I64,
) -> tuple[npt.NDArray[np.bool_], U8]:  # pragma: no cover - compiled
    """Which messages `idx` have `length` bytes and the bytes `expect` at the check ranges
    (length prefixes, CDR header): one layout with the reference message. Their fields' bytes
    side by side, one row per message (rows of the others are left undefined)."""
    k = idx.size
    width = 0
    for f in range(field_size.size):
        width += field_size[f]
    mask = np.zeros(k, np.bool_)
    out = np.empty((k, width), np.uint8)
    for r in range(k):
        i = idx[r]
        if lengths[i] != length:
            continue
        s = starts[i]
        ok = True
        e = 0
        for c in range(check_off.size):
            o = s + check_off[c]
            for j in range(check_len[c]):
                if buf[o + j] != expect[e]:
                    ok = False
                e += 1
        if not ok:
            continue
        mask[r] = True
        w = 0
        for f in range(field_off.size):
            o = s + field_off[f]
            for j in range(field_size[f]):
                out[r, w] = buf[o + j]
                w += 1
    return mask, out

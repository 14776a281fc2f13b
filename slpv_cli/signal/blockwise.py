"""The grid's whole-log passes over stamps and values, block by block: the same numbers as the
one-pass numpy calls (`np.diff`, `np.median`, `np.interp`, `np.searchsorted`), with at most a
block of temporaries at a time and the pages of spilled inputs released after each block
(`spill.release` of the pass's own arrays: `release_all` walks every live mapping, once at the
end), so that putting a long log on its grid costs memory set by `BLOCK` and not by the log.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.spill import Spill, release, release_all

F64 = npt.NDArray[np.float64]
BLOCK = 1 << 20  # samples a pass holds at a time (tests set it small)


def spans(n: int) -> Iterator[tuple[int, int]]:
    """[a, b) blocks covering range(n)."""
    step = BLOCK
    for a in range(0, n, step):  # blocks, not samples
        yield a, min(a + step, n)


def _diffs(t: F64, a: int, b: int) -> F64:
    """np.diff(t)[a:b], computed for that block only."""
    return t[a + 1 : b + 1] - t[a:b]


@dataclass(frozen=True)
class StampSteps:
    """What the cleaning needs of the steps dt = np.diff(t)."""

    first_back: int  # the first i with dt[i] < 0 (-1: none)
    backs: int  # how many dt < 0
    repeats: int  # how many dt == 0


def stamp_steps(t: F64) -> StampSteps:
    """Backward and repeated steps of `t` (as `np.diff(t) < 0`, `== 0`)."""
    first, backs, repeats = -1, 0, 0
    for a, b in spans(t.size - 1):
        dt = _diffs(t, a, b)
        back = np.flatnonzero(dt < 0)
        if back.size and first < 0:
            first = a + int(back[0])
        backs += int(back.size)
        repeats += int(np.count_nonzero(dt == 0))
        release(t)
    release_all()
    return StampSteps(first, backs, repeats)


def step_max(t: F64) -> float:
    """float(np.diff(t).max())."""
    best = -np.inf
    for a, b in spans(t.size - 1):
        best = max(best, float(_diffs(t, a, b).max()))
        release(t)
    release_all()
    return best


_SIGN = np.uint64(1 << 63)


def _keys(v: F64) -> npt.NDArray[np.uint64]:
    """uint64 keys that order as the float64 values `v` (none NaN): the sign bit flipped on
    non-negative values, all bits on negative ones (bits ^ mask, the mask from the sign)."""
    bits = v.view(np.uint64)
    key = bits >> np.uint64(63)
    key *= np.uint64(0x7FFF_FFFF_FFFF_FFFF)
    key |= _SIGN
    key ^= bits
    return key


def _value(key: int) -> float:
    """The float64 whose `_keys` key is `key`."""
    bits = key & ~(1 << 63) if key >> 63 else ~key & ((1 << 64) - 1)
    return float(np.array([bits], dtype=np.uint64).view(np.float64)[0])


COLLECT = 1 << 20  # values gathered and selected at once when their prefix holds no more


def order_statistics(
    blocks: Callable[[], Iterator[F64]],
    ranks: list[int],
    after_block: Callable[[], None] | None = None,
) -> list[float]:
    """The values of rank `ranks` (0-based, ascending) among all the values that `blocks()`
    yields (none NaN, the same on every call): exact, by a radix selection on order-keeping
    bits, 16 bits a pass over the blocks — a block of memory, whatever their number. The
    ranks are selected together: one histogram per distinct prefix (the two middle ranks of
    a median share theirs on nearly every pass). Once each rank's prefix holds at most
    COLLECT values, one more pass gathers them (at most 8 MB of keys per distinct prefix: a
    median has one or two) and they are selected by np.partition: 2 passes instead of 4 on
    values spread over a range (noise levels).
    `after_block()` after each block (e.g. the release of a spilled source's pages)."""
    state = [(0, k) for k in ranks]  # per rank: the bits found so far, the rank among them
    for shift in (48, 32, 16, 0):
        prefixes = sorted({p for p, _ in state})
        counts = {p: np.zeros(1 << 16, dtype=np.int64) for p in prefixes}
        for v in blocks():
            keys = _keys(np.ascontiguousarray(v, dtype=np.float64))
            for p in prefixes:
                sel = keys
                if shift < 48:  # only the values that share the bits found so far
                    sel = keys[(keys >> np.uint64(shift + 16)) == np.uint64(p)]
                digit = (sel >> np.uint64(shift)) & np.uint64(0xFFFF)
                counts[p] += np.bincount(digit.astype(np.intp), minlength=1 << 16)
            if after_block is not None:
                after_block()
        release_all()
        found = []
        sizes = []
        for p, rank in state:
            below = np.cumsum(counts[p])
            digit_k = int(np.searchsorted(below, rank, side="right"))
            rank -= int(below[digit_k - 1]) if digit_k else 0
            found.append(((p << 16) | digit_k, rank))
            sizes.append(int(counts[p][digit_k]))
        state = found
        if shift > 0 and max(sizes) <= COLLECT:
            return _gathered(blocks, state, shift, after_block)
    return [_value(p) for p, _ in state]


def _gathered(
    blocks: Callable[[], Iterator[F64]],
    state: list[tuple[int, int]],
    shift: int,
    after_block: Callable[[], None] | None,
) -> list[float]:
    """The values of `state`'s ranks among the values whose keys >> shift equal their
    prefixes, those values gathered in one pass."""
    prefixes = sorted({p for p, _ in state})
    parts: dict[int, list[npt.NDArray[np.uint64]]] = {p: [] for p in prefixes}
    for v in blocks():
        keys = _keys(np.ascontiguousarray(v, dtype=np.float64))
        top = keys >> np.uint64(shift)
        for p in prefixes:  # one or two
            parts[p].append(keys[top == np.uint64(p)])
        if after_block is not None:
            after_block()
    release_all()
    got = {p: np.concatenate(parts[p]) for p in prefixes}
    return [_value(int(np.partition(got[p], rank)[rank])) for p, rank in state]


def median(
    blocks: Callable[[], Iterator[F64]], n: int, after_block: Callable[[], None] | None = None
) -> float:
    """float(np.median(v)) of the n values (none NaN) that `blocks()` yields."""
    if n % 2:
        return order_statistics(blocks, [n // 2], after_block)[0]
    lo, hi = order_statistics(blocks, [n // 2 - 1, n // 2], after_block)
    return float(np.mean(np.array([lo, hi])))  # as np.median: the mean of the middle two


def step_median(t: F64) -> float:
    """float(np.median(np.diff(t)))."""
    m = t.size - 1
    if m <= BLOCK:  # one block: numpy's own
        return float(np.median(np.diff(t)))
    return median(lambda: (_diffs(t, a, b) for a, b in spans(m)), m, lambda: release(t))


def steps_over(t: F64, limit: float) -> npt.NDArray[np.intp]:
    """np.flatnonzero(np.diff(t) > limit)."""
    parts = []
    for a, b in spans(t.size - 1):
        parts.append(a + np.flatnonzero(_diffs(t, a, b) > limit))
        release(t)
    release_all()
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.intp)


def max_abs_diff(a: F64, b: F64) -> float:
    """float(np.max(np.abs(a - b))) for arrays of one size."""
    best = -np.inf
    for i, j in spans(a.size):
        best = max(best, float(np.max(np.abs(a[i:j] - b[i:j]))))
        release(a, b)
    release_all()
    return best


def interp(x: F64, xp: F64, fp: F64, spill: Spill) -> F64:
    """np.interp(x, xp, fp) for increasing `x`, a block of `x` at a time on the stretch of
    `xp` around it (the same interval found, hence the same values)."""
    out = spill.empty(x.size)
    for a, b in spans(x.size):
        xa = x[a:b]
        lo = max(int(np.searchsorted(xp, xa[0], side="left")) - 2, 0)
        hi = min(int(np.searchsorted(xp, xa[-1], side="right")) + 2, xp.size)
        out[a:b] = np.interp(xa, xp[lo:hi], fp[lo:hi])
        release(x, xp, fp, out)
    release_all()
    return out


def hold_index(t: F64, grid: F64, h: float, a: int, b: int) -> npt.NDArray[np.intp]:
    """Index of the last sample of `t` at or before each of grid[a:b] (the first before the log
    starts)."""
    return np.clip(np.searchsorted(t, grid[a:b] + 1e-6 * h, side="right") - 1, 0, t.size - 1)


def held(values: F64, t: F64, grid: F64, h: float, spill: Spill) -> F64:
    """values[hold_index(t, grid, h)] (a zero-order hold onto the grid)."""
    out = spill.empty(grid.size, values.dtype)
    for a, b in spans(grid.size):
        out[a:b] = values[hold_index(t, grid, h, a, b)]
        release(values, t, grid, out)
    release_all()
    return out


def lattice(h: float, ranges: list[tuple[float, int, int]], spill: Spill) -> F64:
    """The grid origin + k h over each range (origin, k_start, k_end), one after the other."""
    out = spill.empty(int(sum(b - a for _, a, b in ranges)))
    at = 0
    for origin, k0, k1 in ranges:
        for a, b in spans(k1 - k0):
            out[at + a : at + b] = origin + np.arange(k0 + a, k0 + b, dtype=np.int64) * h
            release(out)
        at += k1 - k0
    release_all()
    return out


def code_counts(codes: npt.NDArray[np.integer], q: int) -> npt.NDArray[np.int64]:
    """How many of `codes` equal 0 … q − 1 (and, last, how many are negative), block by block
    (a spilled array's pages released after each): no mask of N per code."""
    out = np.zeros(q + 1, dtype=np.int64)
    for a, b in spans(codes.size):
        c = np.asarray(codes[a:b])
        out[:q] += np.bincount(c[(c >= 0) & (c < q)], minlength=q)[:q]
        out[q] += int(np.count_nonzero(c < 0))
        release(codes)
    return out

"""From the two one-sided readings to a mode sequence with a bracket per switch.

σ̂_past (Algorithm 1 on causal windows) lags: it shows at k a mode that held at some time ≤ k.
σ̂_future (Algorithm 1 run backwards on anti-causal windows) leads: a mode that held at some time
≥ k. Where both show the same mode the mode is known (an anchor). Between two anchors the modes
met are the old one, then those the leading side shows in order, then the new one; each switch
lies in the span where the leading side already shows its new mode and the lagging side does
not yet. Near the start of a gap-free piece only the leading side is defined, near its end only
the lagging one. Where both agree on one mode on either side of a span and the leading side
shows nothing else, a mode the lagging side shows there for at least T + ξ is a dwell the
leading side held through (measured: a jittered log whose future windows had mode 2's b0 ≈ 10,
outside its inflated box, lost a 15.8 s dwell and two switches) — unless an anchor just
before it lies inside a dwell of that mode already met (`_stale_overlap`). Beside a gap
shorter than T the mode on its other side tells a blend from a dwell (`_blend`). All loops
run over runs of constant (past, future), never over samples.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.signal.runs import true_runs

I16 = npt.NDArray[np.int16]
B8 = npt.NDArray[np.bool_]

LAGGING_DWELLS = True  # a mode only the lagging side shows, for ≥ T + ξ, is a dwell (`_region`)
STALE_ANCHORS = True  # a leading run of m before an anchor and a lagging one after it: one dwell
PIECE_END_REACH = True  # at a piece's end a bracket reaches T + ξ past the leading side's sight
ADJACENT_DWELL = True  # the dwell a lagging run continues is the one met just before the anchor


@dataclass(frozen=True)
class Bracket:
    old: int  # mode index before
    new: int  # mode index after
    lo: int  # first candidate sample of the new mode
    hi: int  # last candidate sample (inclusive)


@dataclass(frozen=True)
class PiecePlan:
    start: int  # first sample of the gap-free piece
    end: int  # one past its last sample
    modes: list[int]  # the mode sequence met in the piece (len = len(brackets) + 1), may be []
    brackets: list[Bracket]


def pieces(missing: B8) -> list[tuple[int, int]]:
    """Maximal runs of samples outside gaps, [start, end)."""
    starts, ends = true_runs(~missing)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def spans_without(mask: B8, a: int, b: int) -> list[tuple[int, int]]:
    """Runs of ~mask inside [a, b)."""
    starts, ends = true_runs(~mask[a:b])
    return [(a + s, a + e) for s, e in zip(starts.tolist(), ends.tolist(), strict=True)]


def _runs(f: I16, b: I16) -> list[tuple[int, int, int, int]]:
    """Runs of constant (f, b): (start, end, f, b), end exclusive."""
    n = f.size
    change = np.flatnonzero((f[1:] != f[:-1]) | (b[1:] != b[:-1])) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]])
    return [(int(s), int(e), int(f[s]), int(b[s])) for s, e in zip(starts, ends, strict=True)]


def _dedupe(seq: list[int]) -> list[int]:
    out: list[int] = []
    for v in seq:
        if v >= 0 and (not out or out[-1] != v):
            out.append(v)
    return out


def _region(
    runs: list[tuple[int, int, int, int]],
    lo: int,
    hi: int,
    old: int | None,
    new: int | None,
    reach: int,
    min_block: int,
    beside: frozenset[int] = frozenset(),
    lead_in: int | None = None,
    lead_out: int | None = None,
    keep_end: int | None = None,
) -> tuple[list[int], list[Bracket]]:
    """Modes and brackets in the span [lo, hi) between an anchor of `old` (None: the piece
    start) and one of `new` (None: the piece end). `reach` (T + ξ in samples) bounds how far
    either reading can trail the switch it reports; `min_block` is the shortest dwell of a
    mode between two others that is taken as a dwell (see below); `beside`: modes a dwell
    the lagging side alone shows continues rather than begins (`_stale_overlap`); `lead_in`:
    at a piece's start, the mode the piece before a short gap ended in; `lead_out`: at its
    end, the mode the piece after a short gap begins with; `keep_end`: a mode whose leading run
    up to `hi` is a dwell however short (`_continued`)."""
    inner = [(max(s, lo), min(e, hi), f, b) for s, e, f, b in runs if e > lo and s < hi]
    blocks = _merged([(b, s, e) for s, e, _f, b in inner if b >= 0])  # the leading side's modes
    # a window straddling a switch blends the two modes, and the blend may fall in a third box
    # (a mode "between" them): a mode the leading side shows for less than `min_block` between
    # two others is such a blend, not a dwell — at a piece's start after a short gap too, the
    # mode before the gap being the first of the two when the next differs from it (measured:
    # n = 2 with four modes, a 1.1 s blend of M0 and M3 read as M2 right after a 26 ms gap,
    # taken for an 8 s dwell of M2; where the next is the mode before the gap the short one is
    # a dwell: a mode cannot be a blend of one mode with itself)
    first_blends = len(blocks) > 1 and _blend(lead_in, blocks[0][0], blocks[1][0])
    kept = [
        blk
        for k, blk in enumerate(blocks)
        if blk[2] - blk[1] >= min_block
        or blk[0] in (old, new)
        or (k == 0 and old is None and not first_blends)
        or (k == len(blocks) - 1 and new is None)
        or (blk[0] == keep_end and blk[2] == hi)
    ]
    if new is None and kept and kept[-1][2] - kept[-1][1] < min_block:  # the piece's end, the
        before = kept[-2][0] if len(kept) > 1 else old  # same (the block or anchor before it)
        if _blend(before, kept[-1][0], lead_out):
            kept = kept[:-1]
    blocks = _merged(kept)
    if old is not None and old == new and all(m == old for m, _s, _e in blocks):
        # both readings agree on `old` on either side, the leading one shows nothing else: a
        # mode the lagging side alone shows for at least `reach` is a dwell the leading side
        # held through (its windows in no box keep Algorithm 1's last mode)
        shown = _merged([(f, s, e) for s, e, f, _b in inner])  # the lagging side's modes
        dwell = [
            x
            for x in shown
            if x[0] >= 0 and x[0] != old and x[2] - x[1] >= reach and x[0] not in beside
        ]
        if dwell and LAGGING_DWELLS:
            m, s, e = max(dwell, key=lambda x: x[2] - x[1])
            return [old, m, new], [  # the anchor before held `old` wrongly in its last T + ξ
                Bracket(old, m, max(0, s - reach), s),
                Bracket(m, new, max(s, e - reach), e),
            ]
    if old is None and new is None and not blocks:
        # only the lagging side decided: each of its changes trails its switch by ≤ reach
        seq: list[int] = []
        out: list[Bracket] = []
        for s, _e, f, _b in inner:
            if f < 0 or (seq and seq[-1] == f):
                continue
            if seq:
                out.append(Bracket(seq[-1], f, max(lo, s - reach), s))
            seq.append(f)
        return seq, out
    tail: list[int] = []
    if new is None:  # the piece's end: the lagging side alone shows what came last, once it
        # has caught up with the leading side's last mode (before that it shows older ones)
        lag = _dedupe([f for _s, _e, f, _b in inner])
        last = blocks[-1][0] if blocks else old
        if last is None:
            tail = lag
        elif last in lag:
            tail = lag[len(lag) - lag[::-1].index(last) :]
        if tail and last is not None:
            # the lagging side's last mode before a short gap, shown for less than
            # `min_block`, between the mode before it and the one after the gap: a blend
            seen_for = sum(e - s for s, e, f, _b in inner if f == tail[-1])
            before = tail[-2] if len(tail) > 1 else last
            if seen_for < min_block and _blend(before, tail[-1], lead_out):
                tail = tail[:-1]
    seq = _dedupe(
        ([old] if old is not None else [])
        + [m for m, _s, _e in blocks]
        + tail
        + ([new] if new is not None else [])
    )
    brackets: list[Bracket] = []
    bi, cursor = 0, lo
    for j in range(len(seq) - 1):
        target = seq[j + 1]
        while bi < len(blocks) and blocks[bi][0] != target:
            bi += 1
        if bi < len(blocks):  # the leading side moved to `target` here: the switch is later
            b_lo, b_end = max(blocks[bi][1], cursor), blocks[bi][2]
            bi += 1
        else:  # only the anchor after shows `target`
            b_lo, b_end = cursor, hi
        # the lagging side's first sight of `target` is the upper bound (the anchor after, if
        # it sees it there first). Not b_lo + T + ξ: both readings hold their mode through
        # windows in no box (Algorithm 1), so the leading one can show the new mode far
        # earlier than T + ξ before the switch (measured: 8.5 s on the paper's system, where
        # the drifting θ left both boxes)
        seen = [s for s, _e, f, _b in inner if f == target and s >= b_lo]
        if seen:
            b_hi = seen[0]
        elif new is not None:
            b_hi = hi
        else:  # the piece's end: the lagging side never caught up — the switch may lie
            # anywhere up to T + ξ after the leading side saw it, not only within the leading
            # side's run, which ends T + ξ before the piece does (measured: a switch 1.9 s
            # before a gap bracketed 1.7 s short of it)
            b_hi = min(hi - 1 if PIECE_END_REACH else b_end, b_lo + reach)  # hi: exclusive
        if new is not None and j == len(seq) - 2:
            b_hi = min(max(b_hi, b_lo), hi)
        brackets.append(Bracket(seq[j], target, b_lo, max(b_lo, b_hi)))
        cursor = max(b_lo, min(b_end, b_hi))
    return seq, brackets


def _merged(items: list[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
    """(mode, start, end) items in order, neighbours of one mode joined."""
    out: list[tuple[int, int, int]] = []
    for m, s, e in items:  # runs, not samples
        if out and out[-1][0] == m:
            out[-1] = (m, out[-1][1], e)
        else:
            out.append((m, s, e))
    return out


def _blend(before: int | None, mode: int, after: int | None) -> bool:
    """Whether `mode` reads as a blend of the modes before and after it: all three known and
    different (a mode is no blend of one mode with itself)."""
    return before is not None and after is not None and len({before, mode, after}) == 3


def _stale_overlap(
    runs: list[tuple[int, int, int, int]], i0: int, modes: list[int], before: list[int]
) -> frozenset[int]:
    """The mode m the leading side shows in the run just before anchor run i0 when the modes
    met so far already end in m and then the anchor's mode — m met in the region just before
    the anchor (`before`: that region's modes, the anchor's last), not an older dwell of m
    whose run here was too short to keep. Both readings hold their last
    mode through windows in no box, from opposite ends of a dwell of m: there they can agree
    on the mode before and after it, an anchor inside the dwell (measured: n = 4 at 5 ms,
    noise-free, 1.4 s of both showing "slow" inside a 10 s "fast" dwell, the future side
    showing "fast" before it, the past side after it). A lagging-only run of m beyond that
    anchor continues the dwell already met; it is not a second one."""
    if i0 == 0 or len(modes) < 2:
        return frozenset()
    m = runs[i0 - 1][3]
    if ADJACENT_DWELL and before[-2:] != [m, runs[i0][2]]:
        return frozenset()
    return frozenset({m}) if m >= 0 and modes[-2:] == [m, runs[i0][2]] else frozenset()


def _continued(runs: list[tuple[int, int, int, int]], i1: int) -> int | None:
    """The mode m of the leading side's run just before anchor run i1 when the lagging side
    shows m right after that anchor: both readings held stale decisions from opposite ends of
    a dwell of m, the anchor inside it (measured: jittered paper seed 64, 3.4 s of the leading
    side's m before such an anchor, 6.4 s of the lagging side's after it, a 10.9 s dwell)."""
    if i1 == 0 or i1 + 1 >= len(runs):
        return None
    m = runs[i1 - 1][3]
    return m if m >= 0 and m != runs[i1][2] and runs[i1 + 1][2] == m else None


def plan_piece(
    f: I16,
    b: I16,
    start: int,
    end: int,
    reach: int,
    min_block: int,
    lead_in: int | None = None,
    lead_out: int | None = None,
) -> PiecePlan:
    """The modes and switch brackets of one gap-free piece [start, end) (global indices);
    `lead_in` / `lead_out`: the mode the piece before ended in / the piece after begins with,
    when the gap between is short."""
    fp, bp = f[start:end], b[start:end]
    runs = _runs(fp, bp)
    at = [i for i, (_s, _e, fv, bv) in enumerate(runs) if fv >= 0 and fv == bv]
    anchors = [runs[i][:3] for i in at]
    modes: list[int] = []
    brackets: list[Bracket] = []
    n = end - start

    def add(seq: list[int], brs: list[Bracket]) -> None:
        for m in seq:
            if not modes or modes[-1] != m:
                modes.append(m)
        brackets.extend(Bracket(x.old, x.new, x.lo + start, x.hi + start) for x in brs)

    if not anchors:
        seq, brs = _region(
            runs, 0, n, None, None, reach, min_block, lead_in=lead_in, lead_out=lead_out
        )
        add(seq, brs)
        return PiecePlan(start, end, modes, brackets)
    first = anchors[0]
    seq, brs = _region(runs, 0, first[0], None, first[2], reach, min_block, lead_in=lead_in)
    add(seq, brs)
    add([first[2]], [])
    before = seq  # the modes of the region before the anchor, the anchor's last
    for i0, i1 in itertools.pairwise(at):
        (_s0, e0, m0), (s1, _e1, m1) = runs[i0][:3], runs[i1][:3]
        beside = _stale_overlap(runs, i0, modes, before)
        keep = _continued(runs, i1) if STALE_ANCHORS else None
        seq, brs = _region(runs, e0, s1, m0, m1, reach, min_block, beside, keep_end=keep)
        add(seq, brs)
        before = seq
        if STALE_ANCHORS and beside and not brs and brackets and brackets[-1].old in beside:
            # the dwell of m continues past the anchor inside it: its end is bounded by the
            # lagging side's last sight of m after the anchor, not by the anchor
            prev = brackets[-1]
            ends = [e for s_, e, f_, _b in runs if f_ == prev.old and e0 <= s_ < s1]
            own = prev.lo >= runs[i0 - 1][0] + start  # the bracket of the run before the anchor
            if ends and own and prev.new == m0:
                brackets[-1] = Bracket(prev.old, prev.new, prev.lo, max(prev.hi, ends[-1] + start))
    last = anchors[-1]
    seq, brs = _region(runs, last[1], n, last[2], None, reach, min_block, lead_out=lead_out)
    add(seq, brs)
    return PiecePlan(start, end, modes, brackets)

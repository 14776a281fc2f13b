"""Algorithm 1 (discrete state estimation), vectorized, for any number of modes q ≥ 2.

Rule (method.md §5): mode i is assigned at sample k when Ω_iδ is the only inflated box holding θ̂
at the `confirm` samples k-confirm+1 … k (the paper: confirm = 2, i.e. k and k+1); otherwise σ̂
holds its last value. σ̂ is undefined (-1) before the first assignment and after any sample where
θ̂ is invalid (gap, incomplete or untrusted window) until the next assignment: a decision is never
carried across a span the tool could not see.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.modes.kernels import algorithm1
from slpv_cli.signal.runs import true_runs
from slpv_cli.types import Candidate, Segment

I64 = npt.NDArray[np.int64]
Ints = npt.NDArray[np.signedinteger[Any]]
B8 = npt.NDArray[np.bool_]
F64 = npt.NDArray[np.float64]


def run_starts(values: npt.NDArray[np.int64]) -> I64:
    """Index of the first sample of the run of equal values each sample belongs to."""
    n = values.size
    change = np.ones(n, dtype=bool)
    change[1:] = values[1:] != values[:-1]
    starts = np.where(change, np.arange(n), 0)
    return np.asarray(np.maximum.accumulate(starts), dtype=np.int64)


def candidates(inbox: B8, valid: B8) -> I64:
    """The unique box per sample from a membership table (N, q): its index, else a `Candidate`
    state: NO_BOX when no box holds θ̂, AMBIGUOUS when several do, INVALID where θ̂ is invalid.
    (Reference for `kernels.box_candidates`, which computes the same without the table.)"""
    count = inbox.sum(axis=1)
    none_or_many = np.where(count == 0, Candidate.NO_BOX, Candidate.AMBIGUOUS)
    cand = np.where(count == 1, np.argmax(inbox, axis=1), none_or_many)
    return np.where(valid, cand, Candidate.INVALID).astype(np.int64)


def classify(cand: npt.NDArray[np.integer], confirm: int = 2) -> npt.NDArray[np.int16]:
    """σ̂ index per sample (UNDECIDED, -1: undefined) from the per-sample candidates (see
    `candidates`);
    one compiled pass (``kernels.algorithm1``)."""
    return algorithm1(np.asarray(cand, dtype=np.int16), confirm)


def segments(sigma: Ints, t: F64, h: float, names: list[str]) -> list[Segment]:
    """Runs of a defined σ̂ as [start, end) in seconds."""
    if sigma.size == 0:
        return []
    starts = np.flatnonzero(np.concatenate([[True], sigma[1:] != sigma[:-1]]))
    ends = np.concatenate([starts[1:], [sigma.size]])
    return [
        Segment(names[int(sigma[a])], float(t[a]), float(t[b - 1] + h))
        for a, b in zip(starts, ends, strict=True)
        if sigma[a] >= 0
    ]


def spans(mask: B8, t: F64, h: float) -> list[tuple[float, float]]:
    """Runs of True as [start, end) in seconds."""
    a, b = true_runs(mask)
    return [(float(t[i]), float(t[j - 1] + h)) for i, j in zip(a, b, strict=True)]


@dataclass(frozen=True)
class TruthSwitch:
    """A true switch (`old` → `new`, None: a label that is no configured mode) and whether σ̂
    reached the new mode before the next true switch, after `delay` s."""

    time: float
    old: str | None
    new: str | None
    detected: bool
    delay: float | None


@dataclass(frozen=True)
class Accuracy:
    accuracy: float  # outside the T + ξ + ζ after the start and after each switch
    accuracy_all: float  # over every sample
    excluded_fraction: float
    switches: list[TruthSwitch]


ACCURACY_BLOCK = 1 << 20  # samples per step of `accuracy`


def accuracy(
    sigma: Ints,
    truth_idx: Ints,
    t: F64,
    settle: float,
    names: list[str],
    after_block: Callable[[], None] | None = None,
) -> Accuracy:
    """Mode accuracy against the truth and each true switch's detection delay.

    `truth_idx` is the true mode index per sample (-1: a label that is no configured mode).
    Counted block by block: no log-long mask (four of them were 115 MB on an 8-hour log);
    `after_block()` after each block (e.g. the release of a spilled σ̂'s pages).
    """
    n = sigma.size
    change = np.flatnonzero(truth_idx[1:] != truth_idx[:-1]) + 1
    h = float(t[1] - t[0]) if n > 1 else 0.0
    width = int(np.ceil(settle / h)) if h > 0 else 0
    starts = np.concatenate([[0], change]).astype(np.int64)
    right, kept, excluded_n = 0, 0, 0
    for k0 in range(0, n, ACCURACY_BLOCK):  # blocks of the log, not samples
        k1 = min(n, k0 + ACCURACY_BLOCK)
        ok = np.asarray(sigma[k0:k1]) == np.asarray(truth_idx[k0:k1])
        right += int(np.count_nonzero(ok))
        excluded = np.zeros(k1 - k0, dtype=bool)
        near = starts[(starts < k1) & (starts + width > k0)]
        for s in near.tolist():  # the switches whose settling reaches this block
            excluded[max(0, s - k0) : max(0, s + width - k0)] = True
        excluded_n += int(np.count_nonzero(excluded))
        kept += int(np.count_nonzero(ok & ~excluded))
        if after_block is not None:
            after_block()
    acc = kept / (n - excluded_n) if n > excluded_n else float("nan")
    switches: list[TruthSwitch] = []
    bounds = np.concatenate([change, [n]])
    for k, s in enumerate(change.tolist()):  # loop over switches, not samples
        e = int(bounds[k + 1])
        first = _first_equal(sigma, truth_idx, s, e)
        to = int(truth_idx[s])
        switches.append(
            TruthSwitch(
                time=float(t[s]),
                old=names[int(truth_idx[s - 1])] if truth_idx[s - 1] >= 0 else None,
                new=names[to] if to >= 0 else None,
                detected=first >= 0,
                delay=float(t[first] - t[s]) if first >= 0 else None,
            )
        )
    return Accuracy(
        accuracy=acc,
        accuracy_all=right / n if n else float("nan"),
        excluded_fraction=excluded_n / n if n else float("nan"),
        switches=switches,
    )


def _first_equal(sigma: Ints, truth_idx: Ints, a: int, b: int) -> int:
    """The first k in [a, b) with sigma[k] == truth_idx[k] (-1: none), read in growing steps."""
    step = 1 << 12
    while a < b:
        c = min(b, a + step)
        hit = np.flatnonzero(np.asarray(sigma[a:c]) == np.asarray(truth_idx[a:c]))
        if hit.size:
            return a + int(hit[0])
        a, step = c, min(step * 2, ACCURACY_BLOCK)
    return -1

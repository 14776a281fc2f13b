"""Value types shared across the stages (readers → grid → identification → modes → report)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    import polars as pl

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]


def param_names(n: int, m: int) -> list[str]:
    """θ's entries in the order of eq. (2): a0 … a_{n-1}, b0 … b_m."""
    return [f"a{i}" for i in range(n)] + [f"b{j}" for j in range(m + 1)]


Tick = Callable[[int, int], None]
"""(done, total): how far a running stage is through its blocks (report/progress.py shows it)."""


class Candidate(IntEnum):
    """Algorithm 1's per-sample candidate when it is no mode index (mode indices are ≥ 0)."""

    NO_BOX = -1  # θ̂ lies in no inflated box Ω_σδ (the model or the boxes do not fit)
    AMBIGUOUS = -2  # θ̂ lies in several inflated boxes
    INVALID = -3  # no valid θ̂ (no complete window, a gap, or too poorly excited)


UNDECIDED = -1  # σ̂ where no mode is decided (before the first decision, after an invalid θ̂)


@dataclass(frozen=True)
class ModeBox:
    """Ω_σ: one interval per parameter (plus-sign convention of method.md §1), in the order of
    `param_names`."""

    name: str
    lo: F64
    hi: F64


@dataclass(frozen=True)
class RawLog:
    """Signals as read from a log, on the log's own (possibly irregular) time stamps (s).

    `t` stamps y; u, the true mode and the true states have their own stamps when they come
    from other topics (`u_t`, `truth_t`, `states_t`; None: the rows of `t`, as in a CSV). Message
    logs give times relative to `epoch_start_ns` (their first stamp, ns).
    """

    source: str
    fmt: str
    t: F64
    u: F64
    y: F64
    truth: pl.Series | npt.NDArray[np.object_] | None = None  # mode labels
    truth_states: F64 | None = None
    u_t: F64 | None = None
    truth_t: F64 | None = None
    states_t: F64 | None = None
    epoch_start_ns: int | None = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Segment:
    """A run of one decided mode σ̂ over [start, end) (s)."""

    mode: str
    start: float
    end: float


@dataclass(frozen=True)
class Gap:
    """A span with no samples longer than max_gap: never bridged."""

    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class Signals:
    """u, y on the uniform grid t = t0 + k h; `missing[k]` marks grid points inside a gap."""

    source: str
    fmt: str
    t: F64
    u: F64
    y: F64
    h: float
    missing: B8
    gaps: tuple[Gap, ...]
    raw_samples: int
    raw_median_dt: float
    raw_max_dt: float
    dropped_nonfinite: int
    truth: pl.Series | None = None  # true mode label per grid sample (an Enum of the labels)
    truth_states: F64 | None = None
    notes: list[str] = field(default_factory=list)
    epoch_start_ns: int | None = None
    # the gap limit applied to each signal (s) and whether it is signals.max_gap or the default
    gap_limits: dict[str, float] = field(default_factory=dict)
    gap_limit_given: bool = False

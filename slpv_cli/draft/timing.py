"""Sample time and max_gap from the stamps of u and y (pure numpy).

A signal is *event-driven* (published on change, e.g. a command topic) when its longest silence
is much longer than its typical interval; it is then held between messages and `max_gap` is made
long enough for its silences. Otherwise `max_gap` stays slpv's default rule (4 × the larger of
the grid step and the signal's median interval), so real dropouts remain gaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

EVENT_RATIO = 10.0  # longest interval / median interval above this: published on change


@dataclass(frozen=True)
class Timing:
    """Interval statistics of one signal's stamps (s)."""

    count: int
    median_dt: float
    mean_dt: float
    max_dt: float
    jitter: float  # std(dt) / median(dt)

    @property
    def event_driven(self) -> bool:
        return self.max_dt > EVENT_RATIO * self.median_dt


def timing(t: F64) -> Timing:
    """Statistics of the distinct, increasing stamps of `t`."""
    dt = np.diff(np.unique(t[np.isfinite(t)]))
    if dt.size == 0:
        return Timing(int(t.size), math.nan, math.nan, math.nan, math.nan)
    med = float(np.median(dt))
    return Timing(
        count=int(dt.size + 1),
        median_dt=med,
        mean_dt=float(np.mean(dt)),
        max_dt=float(dt.max()),
        jitter=float(np.std(dt) / med) if med > 0 else math.inf,
    )


def nice_up(x: float) -> float:
    """The next value ≥ x among 1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8 × 10^k."""
    if not x > 0:
        return x
    k = math.floor(math.log10(x))
    for m in (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8, 10):
        v = m * 10.0**k
        if v >= x * (1 - 1e-12):
            return float(f"{v:.6g}")
    return float(10.0 ** (k + 1))  # pragma: no cover - the loop ends at 10


def snap(h: float) -> float:
    """A nominal step: 2 significant digits within 1 %, else 3 within 0.5 % (jitter and printed
    stamps blur the nominal rate: 0.000999 s is 1 kHz)."""
    for digits, tol in ((2, 1e-2), (3, 5e-3)):
        nice = float(f"{h:.{digits}g}")
        if abs(nice - h) <= tol * h:
            return nice
    return h


def typical_dt(tm: Timing) -> float:
    """The interval a signal is sampled at: the median, or for a bursty / event-driven signal
    (median far below the mean) the mean interval, so bursts do not set a needlessly fine grid."""
    if tm.median_dt < 0.5 * tm.mean_dt:
        return tm.mean_dt
    return tm.median_dt


def sample_time(u: Timing, y: Timing) -> float:
    """The grid step: the faster signal's typical interval, snapped to a nominal value."""
    return snap(min(typical_dt(u), typical_dt(y)))


def default_max_gap(h: float, tm: Timing) -> float:
    """slpv's default: 4 × the larger of the grid step and the signal's median interval."""
    return 4.0 * max(h, tm.median_dt)


def suggest_max_gap(h: float, u: Timing, y: Timing) -> tuple[float | None, str]:
    """max_gap and why: None (keep the default) unless a signal is event-driven or bursty, then
    a value just above its longest silence."""
    reasons: list[str] = []
    need = 0.0
    for name, tm in (("u", u), ("y", y)):
        limit = default_max_gap(h, tm)
        bursty = tm.median_dt < 0.5 * tm.mean_dt
        if (tm.event_driven or bursty) and tm.max_dt > limit:
            need = max(need, tm.max_dt)
            kind = "published on change" if tm.event_driven else "bursty"
            reasons.append(
                f"{name} is {kind} (median interval {tm.median_dt:.3g} s, longest silence "
                f"{tm.max_dt:.3g} s)"
            )
    if not reasons:
        return None, (
            "the default (4 x the larger of sample_time and each signal's median interval) "
            f"= {max(default_max_gap(h, u), default_max_gap(h, y)):.3g} s: longer silences "
            "are dropouts and stay gaps"
        )
    return nice_up(1.05 * need), "; ".join(reasons) + ": max_gap lets its silences through"

"""The summary's `offline` block (schemas/summary.schema.json) from the offline estimate."""

from __future__ import annotations

from typing import Any

import numpy as np

from slpv_cli.analysis import Analysis
from slpv_cli.signal.blockwise import code_counts
from slpv_cli.signal.runs import true_runs

OFFLINE_ACCURACY_OVER = "every sample outside gaps"


def _time(t: np.ndarray, k: int, h: float) -> float:
    """The time of sample k; one past the last sample is the log's end."""
    return float(t[k]) if k < t.size else float(t[-1] + h)


def offline_summary(a: Analysis) -> dict[str, Any] | None:
    off = a.offline
    if off is None:
        return None
    sig, names, params = a.signals, a.mode_names, a.config.names
    t, h = sig.t, sig.h
    switches = [
        {
            "time": _time(t, s.index, h),
            "from": names[s.old],
            "to": names[s.new],
            "interval": [_time(t, s.lo, h), _time(t, min(s.hi + 1, t.size), h)],
            "method": s.method,
        }
        for s in off.switches
    ]
    segments = []
    for seg in off.segments:
        row: dict[str, Any] = {
            "mode": names[seg.mode],
            "start": _time(t, seg.start, h),
            "end": _time(t, seg.end, h),
            "theta": None,
            "theta_stderr": None,
            "theta_slope": None,
            "theta_ls": None,
            "theta_ls_stderr": None,
            "box_distance": seg.box_distance,
            "samples": seg.samples,
        }
        if seg.theta is not None and seg.stderr is not None:
            row["theta"] = {p: float(v) for p, v in zip(params, seg.theta, strict=True)}
            row["theta_stderr"] = {p: float(v) for p, v in zip(params, seg.stderr, strict=True)}
            if seg.theta_ls is not None and seg.stderr_ls is not None:
                row["theta_ls"] = {p: float(v) for p, v in zip(params, seg.theta_ls, strict=True)}
                row["theta_ls_stderr"] = {
                    p: float(v) for p, v in zip(params, seg.stderr_ls, strict=True)
                }
            if seg.slope is not None:
                row["theta_slope"] = {
                    p: float(v) / h for p, v in zip(params, seg.slope, strict=True)
                }
        segments.append(row)
    N = t.size
    counts = code_counts(off.sigma, len(names))  # np.mean(off.sigma == k), by blocks
    frac = {nm: int(counts[k]) / N if N else float("nan") for k, nm in enumerate(names)}
    undecided = off.undecided
    spans = [
        [_time(t, int(s), h), _time(t, int(e), h)]
        for s, e in zip(*true_runs(undecided), strict=True)
    ]
    out: dict[str, Any] = {
        "method": (
            "past (causal windows, Algorithm 1) and future (windows [t, t + T) with the filter's "
            "memory eliminated, Algorithm 1 backwards); each switch located between them by "
            "two-sided fits; theta refitted per segment"
        ),
        "segment_theta": a.config.segment_theta,
        "switches": switches,
        "segments": segments,
        "time_fraction": {
            "modes": frac,
            "gaps": float(np.mean(sig.missing)) if N else 0.0,
            "undecided": float(np.mean(undecided)) if N else 0.0,
        },
        "undecided_spans": spans[:50],
        "undecided_reason": (
            "neither the past nor the future reading decided there (too poorly excited, or a "
            "piece between gaps shorter than the window), and the span's own least-squares "
            "theta is not nearest the box of the mode around it"
            if spans
            else None
        ),
    }
    if a.offline_truth is not None:
        tr = a.offline_truth
        sw = tr.switches
        out["accuracy"] = tr.accuracy
        out["accuracy_over"] = OFFLINE_ACCURACY_OVER
        out["switch_errors"] = [
            {
                "time": switches[r.located]["time"],
                "true_time": r.true_time,
                "error": r.error,
                "inside_interval": r.inside_interval,
            }
            for r in sw.matched
        ]
        out["mean_abs_error"] = sw.mean_abs_error
        out["max_abs_error"] = sw.max_abs_error
        out["missed_switches"] = sw.missed
        out["invented_switches"] = [switches[i]["time"] for i in sw.invented]
    return out

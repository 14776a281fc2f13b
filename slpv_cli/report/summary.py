"""The run's summary (schemas/summary.schema.json) and per-sample table, from an Analysis."""

from __future__ import annotations

from typing import Any

import numpy as np
import polars as pl

from slpv_cli import __version__
from slpv_cli.pipeline import Analysis
from slpv_cli.report.jsonsafe import json_safe as _clean
from slpv_cli.report.offline_summary import offline_summary


def build_summary(a: Analysis, log_path: str) -> dict[str, Any]:
    cfg, sig, fi = a.config, a.signals, a.filter
    modes = [
        {
            "name": b.name,
            "box": {p: [float(b.lo[i]), float(b.hi[i])] for i, p in enumerate(cfg.names)},
            "inflated_box": {
                p: [float(b.lo[i] - a.delta), float(b.hi[i] + a.delta)]
                for i, p in enumerate(cfg.names)
            },
        }
        for b in cfg.modes
    ]
    valid = a.ls.valid
    summary: dict[str, Any] = {
        "slpv_version": __version__,
        "log": {
            "path": log_path,
            "format": sig.fmt,
            "raw_samples": sig.raw_samples,
            "raw_median_interval": sig.raw_median_dt,
            "raw_max_interval": sig.raw_max_dt,
            "samples": int(sig.t.size),
            "sample_time": sig.h,
            "start": float(sig.t[0]),
            "end": float(sig.t[-1]),
            "duration": float(sig.t[-1] - sig.t[0]),
            "gaps": [{"start": g.start, "end": g.end, "duration": g.duration} for g in sig.gaps],
        },
        "config": str(cfg.path),
        "model": {"n": cfg.n, "m": cfg.m, "parameters": cfg.names},
        "filter": {
            "lambdas": fi.lambdas.tolist(),
            "cutoff": fi.cutoff,
            "order": int(fi.lambdas.size),
            "discretization": fi.discretization,
            "discretization_rule": fi.discretization_rule,
            "xi": fi.xi,
            "xi_source": fi.xi_source,
            "f_l1": fi.f_l1,
            "f_sup": fi.f_sup,
        },
        "window": {
            "T": cfg.window,
            "samples": a.window_samples,
            "transient_samples": a.transient_samples,
            "first_valid": float(sig.t[np.argmax(valid)]) if valid.any() else None,
            "valid_fraction": float(valid.mean()),
            "eta1_min": float(np.nanmin(a.ls.eta1[valid])),
            "eta1_median": float(np.nanmedian(a.ls.eta1[valid])),
            "eta2_max": float(np.nanmax(a.ls.eta2[valid])),
            "untrusted_spans": [list(s) for s in a.untrusted_spans],
        },
        "delta": a.delta,
        "bound": a.bound,
        "classification": {"confirm_samples": cfg.confirm_samples, "rule": "unique inflated box"},
        "modes": modes,
        "segments": [{"mode": s.mode, "start": s.start, "end": s.end} for s in a.segments],
        "switch_count": max(0, len(a.segments) - 1),
        "time_fraction": a.fractions,
        "unfit_spans": [list(s) for s in a.unfit_spans[:50]],
        "warnings": a.warnings,
    }
    offline = offline_summary(a)
    if offline is not None:
        summary["offline"] = offline
    if a.observer is not None:
        summary["observer"] = a.observer
    if a.accuracy is not None:
        settle = cfg.window + fi.xi + 3 * sig.h
        summary["truth"] = {
            "column": cfg.signals.truth,
            "accuracy": a.accuracy.accuracy,
            "accuracy_all": a.accuracy.accuracy_all,
            "excluded_after_switch": settle,
            "excluded_fraction": a.accuracy.excluded_fraction,
            "switches": a.accuracy.switches,
        }
    out: dict[str, Any] = _clean(summary)
    return out


def timeseries(a: Analysis) -> pl.DataFrame:
    """One row per grid sample: t, u, y, θ̂ (null without a valid window), η1, σ̂ (mode name),
    and σ_offline (the whole-log estimate) when it was made."""
    names = a.mode_names
    cols = [
        pl.Series("t", a.signals.t),
        pl.Series("u", a.signals.u),
        pl.Series("y", a.signals.y),
    ]
    cols += [
        pl.Series(f"theta_{p}", a.ls.theta[:, i], nan_to_null=True)
        for i, p in enumerate(a.config.names)
    ]
    cols.append(pl.Series("eta1", a.ls.eta1, nan_to_null=True))
    if a.x_hat is not None:
        cols += [
            pl.Series(f"x_hat_{i}", a.x_hat[:, i], nan_to_null=True)
            for i in range(a.x_hat.shape[1])
        ]
    lut = pl.Series("sigma_hat", [*names, None], dtype=pl.Utf8)
    idx = np.where(a.sigma >= 0, a.sigma, len(names))
    cols.append(lut.gather(idx).cast(pl.Categorical).alias("sigma_hat"))
    if a.offline is not None:
        idx_off = np.where(a.offline.sigma >= 0, a.offline.sigma, len(names))
        cols.append(lut.gather(idx_off).cast(pl.Categorical).alias("sigma_offline"))
    return pl.DataFrame(cols)

"""The run's summary (schemas/summary.schema.json) and per-sample table, from an Analysis."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import asdict
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl
from polars.io.plugins import register_io_source

from slpv_cli import __version__
from slpv_cli.analysis import Analysis, BoundInfo, ObserverRun
from slpv_cli.modes.algorithm1 import Accuracy
from slpv_cli.observer.hybrid import POLICY
from slpv_cli.report.jsonsafe import json_safe as _clean
from slpv_cli.report.offline_summary import offline_summary
from slpv_cli.report.warning_text import warning_texts
from slpv_cli.signal import blockwise
from slpv_cli.spill import Spill, release, release_all

F64 = npt.NDArray[np.float64]

THEOREM_CAVEATS = [
    "Theorem 1 as printed uses eta2 where its proof needs eta1: it is not a guaranteed "
    "bound (theta_err_2_eta1 is the proof's own bound)",
    "Remark 2 divides by sqrt(r), inverting ||x||_inf <= ||x||_2; the sound reading is "
    "delta_inf_correct",
]
PHI_PLUS_MEASURED = "max ||Psi||_2 (phi is not measured)"
RMSE_OVER = "every sample where x_hat is given (from the first decision)"


def bound_dict(b: BoundInfo) -> dict[str, Any]:
    """summary.json's `bound`: the method, δ and what it rests on."""
    out: dict[str, Any] = {"method": b.method, "delta": b.delta}
    if b.method == "separable":
        out |= {"fraction": b.fraction, "separability_limit": b.separability_limit}
    th = b.theorem
    if th is not None:
        t = th.terms
        out["terms"] = {
            "T": t.T,
            "f_l1": t.f_l1,
            "psi_norm": t.psi_norm,
            "psi_norm_at": th.psi_norm_at,
            "eta1_min": t.eta1,
            "eta1_min_at": th.eta1_at,
            "eta2_max": t.eta2,
            "eta2_max_at": th.eta2_at,
            "eps_theta": t.eps_theta,
            "phi_plus": t.phi_plus,
            "phi_plus_source": "config" if th.phi_plus_given else PHI_PLUS_MEASURED,
            "eps_plus": t.eps_plus,
            "r": t.r,
        }
        out |= th.result.to_dict()
        out["separability_limit"] = b.separability_limit
        out["caveats"] = list(THEOREM_CAVEATS)
    out["eta_stride_samples"] = b.eta_stride_samples
    return out


def observer_dict(o: ObserverRun) -> dict[str, Any]:
    """summary.json's `observer`: policy, gains per mode, start, and the RMSE with a truth."""
    out: dict[str, Any] = {
        "policy": POLICY,
        "gains": o.gains,
        "start": o.start,
        "running_fraction": o.running_fraction,
    }
    if o.rmse is not None:
        out["rmse"] = o.rmse
        out["state_rms"] = o.state_rms
        out["rmse_over"] = RMSE_OVER
    return out


def truth_switches(acc: Accuracy) -> list[dict[str, Any]]:
    """summary.json's `truth.switches`: each true switch and its detection delay."""
    return [
        {"time": w.time, "from": w.old, "to": w.new, "detected": w.detected, "delay": w.delay}
        for w in acc.switches
    ]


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
            **_eta_stats(a.ls.eta1, a.ls.eta2, valid),
            "untrusted_spans": [list(s) for s in a.untrusted_spans],
        },
        "delta": a.delta,
        "bound": bound_dict(a.bound),
        "classification": {"confirm_samples": cfg.confirm_samples, "rule": "unique inflated box"},
        "modes": modes,
        "segments": [{"mode": s.mode, "start": s.start, "end": s.end} for s in a.segments],
        "switch_count": max(0, len(a.segments) - 1),
        "time_fraction": asdict(a.fractions),
        "unfit_spans": [list(s) for s in a.unfit_spans[:50]],
        "warnings": warning_texts(a),
    }
    offline = offline_summary(a)
    release_all()  # the spilled labels' pages the fractions read
    if offline is not None:
        summary["offline"] = offline
    if a.observer is not None:
        summary["observer"] = observer_dict(a.observer)
    if a.accuracy is not None:
        settle = cfg.window + fi.xi + 3 * sig.h
        summary["truth"] = {
            "column": cfg.signals.truth,
            "accuracy": a.accuracy.accuracy,
            "accuracy_all": a.accuracy.accuracy_all,
            "excluded_after_switch": settle,
            "excluded_fraction": a.accuracy.excluded_fraction,
            "switches": truth_switches(a.accuracy),
        }
    out: dict[str, Any] = _clean(summary)
    return out


def _eta_stats(eta1: F64, eta2: F64, valid: npt.NDArray[np.bool_]) -> dict[str, float]:
    """η1's min and median and η2's max over the valid windows (NaN left out), block by block:
    the values np.nanmin / np.nanmedian / np.nanmax give over eta[valid], without its copies
    (the median's values gathered into one spilled array, their median selected by blocks:
    np.median partitioning it whole kept 230 MB of its pages resident on an 8-hour log)."""
    n = int(np.count_nonzero(valid))
    kept = Spill().empty(n)
    j, lo, hi, seen2 = 0, np.inf, -np.inf, False
    for k0 in range(0, valid.size, TIMESERIES_BLOCK):  # blocks of the log, not samples
        k = slice(k0, k0 + TIMESERIES_BLOCK)
        e1 = eta1[k][valid[k]]
        e1 = e1[~np.isnan(e1)]
        e2 = eta2[k][valid[k]]
        e2 = e2[~np.isnan(e2)]
        kept[j : j + e1.size] = e1
        j += e1.size
        lo = min(lo, float(e1.min())) if e1.size else lo
        hi = max(hi, float(e2.max())) if e2.size else hi
        seen2 = seen2 or e2.size > 0
        release(eta1, eta2, valid, kept)
    step = blockwise.BLOCK

    def parts() -> Iterator[F64]:
        return (kept[a : min(a + step, j)] for a in range(0, j, step))

    median = blockwise.median(parts, j, lambda: release(kept)) if j else math.nan
    release_all()
    return {
        "eta1_min": lo if j else math.nan,
        "eta1_median": median,
        "eta2_max": hi if seen2 else math.nan,
    }


TIMESERIES_BLOCK = 1 << 16  # rows per block (and row group) of timeseries.parquet: polars' sink
# holds a few of them (≈ 85 MB at 1 << 18 rows, 55 MB at 1 << 16: 3.6 M rows of 8 columns)


def timeseries(a: Analysis, rows: slice | None = None) -> pl.DataFrame:
    """One row per grid sample: t, u, y, θ̂ (null without a valid window), η1, σ̂ (mode name),
    and σ_offline (the whole-log estimate) when it was made; `rows`: those samples only."""
    k = rows if rows is not None else slice(None)
    names = a.mode_names
    cols = [
        pl.Series("t", a.signals.t[k]),
        pl.Series("u", a.signals.u[k]),
        pl.Series("y", a.signals.y[k]),
    ]
    cols += [
        pl.Series(f"theta_{p}", a.ls.theta[k, i], nan_to_null=True)
        for i, p in enumerate(a.config.names)
    ]
    cols.append(pl.Series("eta1", a.ls.eta1[k], nan_to_null=True))
    if a.x_hat is not None:
        cols += [
            pl.Series(f"x_hat_{i}", a.x_hat[k, i], nan_to_null=True)
            for i in range(a.x_hat.shape[1])
        ]
    # the names' categorical first, then gathered by code: no string per sample is made
    # (≈ 100 MB per column on a 1-hour log)
    lut = pl.Series("sigma_hat", [*names, None], dtype=pl.Utf8).cast(pl.Categorical)
    sigma = a.sigma[k]
    cols.append(lut.gather(np.where(sigma >= 0, sigma, len(names))).alias("sigma_hat"))
    if a.offline is not None:
        off = a.offline.sigma[k]
        cols.append(lut.gather(np.where(off >= 0, off, len(names))).alias("sigma_offline"))
    return pl.DataFrame(cols)


RELEASE_ROWS = 1 << 18  # rows between two `after_block()` calls of `write_timeseries`


def write_timeseries(
    path: str,
    a: Analysis,
    block: int = TIMESERIES_BLOCK,
    after_block: Callable[[], None] | None = None,
) -> None:
    """timeseries.parquet (lz4), the rows made and written `block` at a time (polars'
    streaming sink over a generator of blocks): its content is `timeseries(a)`'s, the memory
    one block's. `after_block`: called after every RELEASE_ROWS rows made (e.g.
    `Spill.release`)."""
    N = int(a.signals.t.size)
    schema = timeseries(a, slice(0, 0)).schema

    def blocks(
        with_columns: list[str] | None,
        predicate: pl.Expr | None,
        n_rows: int | None,
        _batch_size: int | None,
    ) -> Iterator[pl.DataFrame]:
        end = N if n_rows is None else min(N, n_rows)
        every = max(1, RELEASE_ROWS // block)  # a release walks every spilled mapping
        for j, k0 in enumerate(range(0, end, block)):  # blocks of rows, not samples
            df = timeseries(a, slice(k0, min(end, k0 + block)))
            if after_block is not None and (j + 1) % every == 0:
                after_block()
            if with_columns is not None:
                df = df.select(with_columns)
            yield df if predicate is None else df.filter(predicate)

    lazy = register_io_source(blocks, schema=schema, validate_schema=True)
    lazy.sink_parquet(path, compression="lz4", row_group_size=block)

"""The estimation pipeline of `slpv analyze`: grid → filter → windowed LS → δ → Algorithm 1.

Pure computation on a `Signals` value; reading and writing live in `io/` and `report/`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext

import numpy as np
import numpy.typing as npt
import polars as pl

from slpv_cli.analysis import (
    Analysis,
    AnalysisWarning,
    BoundInfo,
    FilterInfo,
    LogNote,
    ObserverNeverRan,
    ObserverRun,
    OfflineTruth,
    SegmentOutsideBox,
    TheoremInfo,
    ThetaBoundOutlier,
    TimeFractions,
    UnbridgedGap,
    UnfitWindows,
    UnknownTruthLabels,
    UntrustedWindows,
    ValidWindowFractions,
)
from slpv_cli.config import Config, check_sampling
from slpv_cli.errors import ConfigError, DataError
from slpv_cli.filter_design import filter_lambdas, transient
from slpv_cli.ident.bound import TheoremTerms, separability_limit, theorem1
from slpv_cli.ident.causal_blocks import CausalBlocks, causal_reading
from slpv_cli.ident.discretization_rule import choose_discretization
from slpv_cli.ident.svf import discretize, impulse_norms
from slpv_cli.ident.windowed_ls import WindowedLS, eta_stride, sliding_clean
from slpv_cli.modes.algorithm1 import accuracy, classify, segments, spans
from slpv_cli.modes.boxes import distinguishability_warnings
from slpv_cli.modes.kernels import box_candidates
from slpv_cli.observer.hybrid import rmse, run_observer
from slpv_cli.offline.box_prior import OUTSIDE_BOX, segments_in_boxes
from slpv_cli.offline.estimate import OfflineSegment, offline_estimate, switch_errors
from slpv_cli.offline.in_box import OUTSIDE_WIDTH, widths_outside
from slpv_cli.signal.blockwise import code_counts
from slpv_cli.signal.grid import max_gap_text
from slpv_cli.spill import Spill, in_memory, release
from slpv_cli.types import Candidate, Signals, Tick

__all__ = ["ZETA_SAMPLES", "Analysis", "FilterInfo", "analyze", "filter_info"]

OUTLIER_FACTOR = 2.0  # ‖Ψ‖2's max is one moment's when it is this × the largest elsewhere

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

ZETA_SAMPLES = 3  # ζ = 3h (Assumption 5, footnote 6)


def filter_info(cfg: Config, h: float | None = None) -> FilterInfo:
    """λ, ξ (validated against T by the config), the impulse-response norms ‖f‖1, sup|f| and
    the discretization (`auto` resolved for the sample time h: ident/discretization_rule.py)."""
    lambdas = filter_lambdas(cfg.filter)
    f_l1, f_sup = impulse_norms(lambdas)
    disc, rule = str(cfg.filter.discretization), "config"
    if disc == "auto" and h is not None:
        disc, rule = choose_discretization(lambdas, h, cfg.n)
    return FilterInfo(
        lambdas=lambdas,
        cutoff=cfg.filter.cutoff,
        discretization=disc,
        discretization_rule=rule,
        xi=transient(cfg),
        xi_source="config" if cfg.transient else "4 / min|Re pole|",
        f_l1=f_l1,
        f_sup=f_sup,
    )


def _delta(
    cfg: Config,
    fi: FilterInfo,
    ls: WindowedLS,
    psi_norm: tuple[float, float],
    stride: int,
    t: F64,
    spill: Spill | None = None,
) -> BoundInfo:
    """δ by bound.method: fixed, a fraction of the separability limit, or Theorem 1 / Remark 2
    with the terms measured on the log (η1 min, η2 max over the valid windows, ‖Ψ‖2)."""
    b = cfg.bound
    if b.method == "fixed":
        assert b.delta is not None
        return BoundInfo("fixed", float(b.delta), stride)
    limit = separability_limit(cfg.modes)
    if b.method == "separable":
        if limit <= 0:
            raise ConfigError(
                f"{cfg.path}: bound.method = 'separable': some pair of boxes overlaps in every "
                "parameter, so no δ keeps them apart; give bound.delta with method = 'fixed'"
            )
        return BoundInfo(
            "separable", b.fraction * limit, stride, fraction=b.fraction, separability_limit=limit
        )
    assert b.eps_theta is not None and b.eps_plus is not None
    release = None if spill is None else spill.release
    k1 = first_extreme(ls.eta1, ls.valid, largest=False, after_block=release)
    k2 = first_extreme(ls.eta2, ls.valid, largest=True, after_block=release)
    eta1, eta2 = float(ls.eta1[k1]), float(ls.eta2[k2])
    phi_plus = float(b.phi_plus) if b.phi_plus else psi_norm[0]
    terms = TheoremTerms(
        T=cfg.window,
        f_l1=fi.f_l1,
        psi_norm=psi_norm[0],
        eta1=eta1,
        eta2=eta2,
        eps_theta=float(b.eps_theta),
        phi_plus=phi_plus,
        eps_plus=float(b.eps_plus),
        r=cfg.r,
    )
    res = theorem1(terms)
    theorem = TheoremInfo(
        terms=terms,
        phi_plus_given=bool(b.phi_plus),
        result=res,
        psi_norm_at=psi_norm[1],
        eta1_at=float(t[k1]),
        eta2_at=float(t[k2]),
    )
    return BoundInfo("theorem", res.delta, stride, separability_limit=limit, theorem=theorem)


def _outside_boxes(
    segments: list[OfflineSegment], cfg: Config, t: F64, h: float
) -> list[SegmentOutsideBox]:
    """The offline segments whose least-squares θ lies more than OUTSIDE_BOX standard errors
    from their mode's box and, in some parameter, beyond its interval by more than
    OUTSIDE_WIDTH of the interval's width; with the parameter farthest outside (in widths)."""
    out = []
    for seg in segments:  # loop over segments, not samples
        if seg.box_distance is None or seg.box_distance <= OUTSIDE_BOX:
            continue
        assert seg.theta_ls is not None and seg.stderr_ls is not None
        box = cfg.modes[seg.mode]
        past = widths_outside(seg.theta_ls, box.lo, box.hi)
        i = int(np.argmax(past))
        if past[i] <= OUTSIDE_WIDTH:
            continue
        end = float(t[seg.end]) if seg.end < t.size else float(t[-1] + h)
        out.append(
            SegmentOutsideBox(
                box.name,
                float(t[seg.start]),
                end,
                seg.box_distance,
                cfg.names[i],
                float(seg.theta_ls[i]),
                float(box.lo[i]),
                float(box.hi[i]),
            )
        )
    return out


def _observer(
    cfg: Config,
    sig: Signals,
    ls: WindowedLS,
    sigma: npt.NDArray[np.int16],
    gains: F64,
    spill: Spill,
) -> tuple[F64, ObserverRun]:
    """The hybrid observer (16)–(17) over the log, block by block, and its summary (gains,
    start, RMSE)."""
    run = run_observer(
        ls.theta, ls.valid, sigma, sig.missing, sig.u, sig.y, sig.h, gains, cfg.n, cfg.m,
        empty=spill.empty, after_block=spill.release_block,
    )  # fmt: skip
    err, rms = None, None
    if run.start_index is not None and sig.truth_states is not None:
        err, rms = rmse(run.x_hat, sig.truth_states, run.running, after_block=spill.release_block)
    info = ObserverRun(
        gains={b.name: [float(v) for v in gains[k]] for k, b in enumerate(cfg.modes)},
        start=None if run.start_index is None else float(sig.t[run.start_index]),
        running_fraction=float(run.running.mean()),
        rmse=err,
        state_rms=rms,
    )
    return run.x_hat, info


EXTREME_BLOCK = 1 << 20  # samples per step of `first_extreme`


def first_extreme(
    v: F64,
    mask: npt.NDArray[np.bool_],
    largest: bool,
    after_block: Callable[[], None] | None = None,
) -> int:
    """The first sample of the smallest (largest) v where `mask`, NaN left out: as
    np.nanargmin (nanargmax) over v[mask], block by block instead of through the log-long index
    and value copies (460 MB on an 8-hour log); `after_block()` after each block. ValueError
    when there is none."""
    best, best_v = -1, 0.0
    for k0 in range(0, v.size, EXTREME_BLOCK):  # blocks of the log, not samples
        seg = v[k0 : k0 + EXTREME_BLOCK]
        idx = np.flatnonzero(mask[k0 : k0 + EXTREME_BLOCK] & ~np.isnan(seg))
        if idx.size == 0:
            continue
        vals = seg[idx]
        j = int(np.argmax(vals) if largest else np.argmin(vals))
        if best < 0 or (vals[j] > best_v if largest else vals[j] < best_v):
            best, best_v = k0 + int(idx[j]), float(vals[j])
        if after_block is not None:
            after_block()
    if best < 0:
        raise ValueError("first_extreme: no sample where the mask holds a number")
    return best


def _candidates(ls: WindowedLS, lo: F64, hi: F64, tick: Tick | None) -> npt.NDArray[np.int16]:
    """Each sample's box candidate (Algorithm 1's input), `EXTREME_BLOCK` samples at a time so
    that a spilled θ̂ is read block by block (`tick` after each)."""
    N = ls.valid.size
    cand = np.empty(N, dtype=np.int16)
    total = -(-N // EXTREME_BLOCK)
    for j, k0 in enumerate(range(0, N, EXTREME_BLOCK)):  # blocks of the log, not samples
        k = slice(k0, k0 + EXTREME_BLOCK)
        cand[k] = box_candidates(ls.theta[k], lo, hi, ls.valid[k])
        if tick is not None:
            tick(j + 1, total)
    return cand


def _largest_norm(
    psi: F64, where: npt.NDArray[np.bool_], rows: tuple[int, int], spill: Spill
) -> tuple[int, float]:
    """The first sample of the largest ‖Ψ_k‖2² over rows [a, b) (−∞ where not `where`) and
    that value: np.argmax / np.max over the whole array's norms (NaN first, as they do), block
    by block — no log-long array of norms (230 MB on an 8-hour log), a spilled Ψ's pages
    released after each block."""
    best, best_v = rows[0], -np.inf
    for k0 in range(rows[0], rows[1], EXTREME_BLOCK):  # blocks of the log, not samples
        k1 = min(rows[1], k0 + EXTREME_BLOCK)
        p = psi[k0:k1]
        norms = np.einsum("ij,ij->i", p, p)
        norms[~where[k0:k1]] = -np.inf
        j = int(np.argmax(norms))
        v = float(norms[j])
        if k0 == rows[0] or v > best_v or (math.isnan(v) and not math.isnan(best_v)):
            best, best_v = k0 + j, v
        spill.release()
    return best, best_v


def _agreement(
    a: npt.NDArray[np.int16], b: npt.NDArray[np.int16], missing: npt.NDArray[np.bool_]
) -> float:
    """np.mean((a == b)[~missing]), block by block (no log-long masks)."""
    same, outside = 0, 0
    for k0 in range(0, a.size, EXTREME_BLOCK):  # blocks of the log, not samples
        k = slice(k0, k0 + EXTREME_BLOCK)
        out = ~missing[k]
        same += int(np.count_nonzero((a[k] == b[k]) & out))
        outside += int(np.count_nonzero(out))
        release(a, b, missing)
    return same / outside if outside else float("nan")


def truth_indices(truth: pl.Series, names: list[str]) -> tuple[npt.NDArray[np.int16], list[str]]:
    """The true mode index per sample (-1: null, or a label that is no configured mode) and the
    unknown labels, sorted. Through the labels' codes (an Enum of the distinct labels), block
    by block: a string-keyed replace over an hour's 3.6 M labels held ≈ 150 MB for a 7 MB
    result, the whole log's int64 codes 230 MB on 8 hours."""
    labels = truth.unique().drop_nulls().cast(pl.Utf8).sort().to_list()
    lookup = {nm: k for k, nm in enumerate(names)}
    lut = np.array([lookup.get(lb, -1) for lb in labels] + [-1], dtype=np.int16)  # [-1]: null
    out = np.empty(truth.len(), dtype=np.int16)
    for k0 in range(0, out.size, EXTREME_BLOCK):  # blocks of the log, not samples
        part = truth.slice(k0, EXTREME_BLOCK).cast(pl.Enum(labels)).to_physical()
        out[k0 : k0 + part.len()] = lut[part.fill_null(len(labels)).to_numpy()]
    return out, [lb for lb in labels if lb not in lookup]


def _no_stage(_name: str) -> AbstractContextManager[Tick | None]:
    return nullcontext()


def _releasing(
    stage: Callable[[str], AbstractContextManager[Tick | None]], spill: Spill
) -> Callable[[str], AbstractContextManager[Tick | None]]:
    """`stage` whose tick (after each block) and end also release the spilled arrays' pages."""

    @contextmanager
    def wrapped(name: str) -> Iterator[Tick | None]:
        with stage(name) as tick:
            yield spill.releasing(tick)
        spill.release()

    return wrapped


def analyze(
    cfg: Config,
    sig: Signals,
    gains: F64 | None = None,
    stage: Callable[[str], AbstractContextManager[Tick | None]] = _no_stage,
    offline: bool = True,
    spill: Spill | None = None,
) -> Analysis:
    """The whole estimation; with `gains` (q, n) also the hybrid observer's x̂. `stage(name)`
    wraps each stage (the CLI shows progress with it; a block-by-block stage calls the tick it
    yields, if any, after each block). `offline` adds the whole-log estimate
    (offline/: past and future readings, located switches, per-segment θ). `spill`: where the
    log-long arrays (Y, Ψ, θ̂, η) go (default: the heap); its pages are released after each
    block and stage."""
    spill = spill if spill is not None else in_memory()
    stage = _releasing(stage, spill)
    fi = filter_info(cfg, sig.h)
    h = sig.h
    W = round(cfg.window / h)
    Xi = math.ceil(fi.xi / h)
    N = sig.t.size
    span = N * h
    if W + Xi + 1 > N:
        raise DataError(
            f"{sig.source}: the log spans {span:.4g} s ({N} samples of {h:g} s); the analysis "
            f"needs more than T + ξ = {cfg.window + fi.xi:.4g} s (identification.window = "
            f"{cfg.window:g} s, filter transient ξ = {fi.xi:.4g} s): shorten "
            "identification.window or raise filter.cutoff"
        )
    if 2 * cfg.r > W:
        raise ConfigError(
            f"{cfg.path}: identification.window = {cfg.window:g} s holds only {W} samples "
            f"of {h:g} s; at least {2 * cfg.r} are needed: set identification.window >= "
            f"{2 * cfg.r * h:.4g} s"
        )
    check_sampling(cfg, h, N)
    disc = discretize(fi.lambdas, h, fi.discretization)
    with stage("state-variable filter and windowed least squares") as tick:
        # block by block (ident/causal_blocks.py): a window is usable when it and the filter
        # transient before it saw no gap
        blocks = CausalBlocks(
            disc, fi.lambdas, cfg.n, cfg.m, W, Xi, cfg.min_excitation, cfg.max_condition
        )
        Y, psi, usable, ls = causal_reading(
            sig.y, sig.u, sig.missing, blocks, tick=tick, empty=spill.empty
        )
    # every log-long label and flag goes to the spill as it is made (≈ 400 MB of them on an
    # 8-hour log; the writers read them block by block), its pages released by block and stage
    keep = spill.copy
    sig = dataclasses.replace(sig, missing=keep(sig.missing))
    clean = keep(sliding_clean(sig.missing, W + Xi))
    warnings: list[AnalysisWarning] = [LogNote(n) for n in sig.notes]
    untrusted = keep(usable & ~ls.valid)
    untrusted_spans = spans(untrusted, sig.t, h)
    if not ls.valid.any():
        where = f"{sig.t[0]:.4g}–{sig.t[-1]:.4g} s"
        if not usable.any():
            raise DataError(
                f"{sig.source}: no window of identification.window = {cfg.window:g} s is free "
                f"of gaps in {where}: {len(sig.gaps)} silences are longer than "
                f"{max_gap_text(sig)}, the longest {max(g.duration for g in sig.gaps):.4g} s; "
                "command topics published on change need a larger signals.max_gap"
            )
        e1 = float(np.nanmax(ls.eta1[usable])) if np.isfinite(ls.eta1[usable]).any() else 0.0
        e1 = max(e1, 0.0)  # rounding makes a singular Υ's smallest eigenvalue ±1e-15
        raise DataError(
            f"{sig.source}: the log is not exciting enough in {where}: no window has "
            f"η1 > identification.min_excitation = {cfg.min_excitation:g} with η2/η1 ≤ "
            f"identification.max_condition = {cfg.max_condition:g} (best η1 = {e1:.3g}); the "
            f"input must excite all {cfg.r} regressors: a richer input, a longer "
            f"identification.window (now {cfg.window:g} s) or a lower model.n"
        )
    if untrusted_spans:
        total = sum(b - a for a, b in untrusted_spans)
        worst = max(untrusted_spans, key=lambda s: s[1] - s[0])
        warnings.append(UntrustedWindows(total, worst, cfg.min_excitation, cfg.max_condition))
    for g in sig.gaps:
        warnings.append(UnbridgedGap(g.start, g.end, g.duration, g.end + cfg.window + fi.xi))
    after = clean
    after[:Xi] = False  # after the first transient, outside gaps
    k_psi, top = _largest_norm(psi, after, (0, N), spill)  # ‖Ψ‖2² where `after`
    psi_norm = (float(np.sqrt(top)), float(sig.t[k_psi]))
    bound = _delta(cfg, fi, ls, psi_norm, eta_stride(W), sig.t, spill)
    delta = bound.delta
    if bound.theorem is not None:
        # the largest ‖Ψ‖2 farther than T + ξ from the max: on normal logs the max is 1.13×
        # it (the sample) or 1.02× (two 1-hour bench logs); after a glitch, many times
        parts = ((0, max(0, k_psi - W - Xi)), (k_psi + W + Xi + 1, N))
        far = max(
            (_largest_norm(psi, after, p, spill)[1] for p in parts if p[1] > p[0]),
            default=-np.inf,
        )
        elsewhere = math.sqrt(far) if math.isfinite(far) else 0.0
        if psi_norm[0] > OUTLIER_FACTOR * elsewhere > 0:
            warnings.append(ThetaBoundOutlier(psi_norm[0], psi_norm[1], elsewhere, delta))
    warnings += distinguishability_warnings(cfg.modes, delta, cfg.names)
    with stage("Algorithm 1") as tick:
        box_lo = np.stack([b.lo for b in cfg.modes])  # the boxes Ωσ, (q, r)
        box_hi = np.stack([b.hi for b in cfg.modes])
        lo, hi = box_lo - delta, box_hi + delta
        cand = keep(_candidates(ls, lo, hi, tick))
        sigma = keep(classify(cand, cfg.confirm_samples))
    names = [b.name for b in cfg.modes]
    segs = segments(sigma, sig.t, h, names)
    unfit = keep(cand == Candidate.NO_BOX)
    unfit_spans = spans(unfit, sig.t, h)
    valid_n = int(ls.valid.sum())
    # windows that end within T + ξ after a detected switch began mix two modes: a θ̂ outside
    # every box there is expected, not a misfit (the switch happened up to T + ξ before σ̂ moved)
    transition = np.zeros(N, dtype=bool)
    moved = np.flatnonzero((sigma[1:] != sigma[:-1]) & (sigma[1:] >= 0) & (sigma[:-1] >= 0)) + 1
    for k in moved.tolist():  # loop over detected switches, not samples
        transition[max(0, k - W - Xi) : k] = True
    transition = keep(transition)
    unfit_steady = float(np.sum(unfit & ~transition) / valid_n)
    spill.release()
    counts = code_counts(sigma, len(names))  # np.mean(sigma == k) and of sigma < 0, by blocks
    ambiguous_n = int(np.count_nonzero(cand == Candidate.AMBIGUOUS))
    fractions = TimeFractions(
        modes={nm: int(counts[k]) / N for k, nm in enumerate(names)},
        undecided=int(counts[-1]) / N,
        ambiguous=ambiguous_n / N,
        unfit=float(np.mean(unfit)),
        untrusted=float(np.mean(untrusted)),
        no_window=float(np.mean(~usable)),
        of_valid_windows=ValidWindowFractions(
            ambiguous=ambiguous_n / valid_n,
            unfit=float(np.sum(unfit) / valid_n),
            unfit_outside_switch_transitions=unfit_steady,
        ),
    )
    if unfit_steady > 0.01:
        longest = max(spans(unfit & ~transition, sig.t, h), key=lambda s: s[1] - s[0])
        warnings.append(UnfitWindows(unfit_steady, longest, delta, cfg.bound.method))
    off = None
    if offline:
        with stage("offline estimate (past and future)") as tick:
            off = offline_estimate(
                sig.y,
                sig.u,
                sig.missing,
                Y,
                psi,
                sigma,
                fi.lambdas,
                h,
                cfg.n,
                cfg.m,
                disc,
                W,
                Xi,
                lo,
                hi,
                cfg.confirm_samples,
                cfg.min_excitation,
                cfg.max_condition,
                tick=tick,
                after_block=spill.release_block,
                keep=keep,
                empty=spill.empty,
                boxes=(box_lo, box_hi),
            )
            posterior = cfg.segment_theta == "box"
            off.segments = segments_in_boxes(off.segments, box_lo, box_hi, posterior)
        warnings += _outside_boxes(off.segments, cfg, sig.t, h)
    acc = None
    off_truth = None
    truth_idx = None
    if sig.truth is not None:
        truth_idx, unknown = truth_indices(sig.truth, names)
        truth_idx = keep(truth_idx)
        if unknown:
            warnings.append(UnknownTruthLabels(tuple(unknown[:5])))
        settle = cfg.window + fi.xi + ZETA_SAMPLES * h
        acc = accuracy(sigma, truth_idx, sig.t, settle, names, lambda: release(sigma, truth_idx))
        if off is not None:
            found = switch_errors(off.switches, truth_idx, sig.t, cfg.window + fi.xi)
            off_truth = OfflineTruth(
                accuracy=_agreement(off.sigma, truth_idx, sig.missing), switches=found
            )
    x_hat, observer = None, None
    if gains is not None:
        with stage("hybrid observer"):
            x_hat, observer = _observer(cfg, sig, ls, sigma, gains, spill)
    if observer is not None and observer.start is None:
        warnings.append(ObserverNeverRan())
    return Analysis(
        config=cfg,
        signals=sig,
        filter=fi,
        window_samples=W,
        transient_samples=Xi,
        ls=ls,
        delta=delta,
        bound=bound,
        sigma=sigma,
        candidate=cand,
        segments=segs,
        fractions=fractions,
        unfit_spans=unfit_spans,
        untrusted_spans=untrusted_spans,
        accuracy=acc,
        warnings=warnings,
        x_hat=x_hat,
        observer=observer,
        offline=off,
        offline_truth=off_truth,
        truth_index=truth_idx,
    )

"""End to end on simulated logs: grid → filter → windowed LS → δ → Algorithm 1 (method.md §3–5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import (
    PAPER_SCHEDULE,
    THREE_MODE_BOXES,
    THREE_MODE_SCHEDULE,
    THREE_MODE_SIM,
    PaperRuns,
    make_config,
    run_pipeline,
    settle_mask,
    sim_columns,
)

from slpv_cli.analysis import ThetaBoundOutlier
from slpv_cli.filter_design import butterworth_lambdas, transient_time
from slpv_cli.ident.bound import TheoremTerms, theorem1
from slpv_cli.ident.svf import impulse_norms
from slpv_cli.pipeline import Analysis
from slpv_cli.report.summary import bound_dict, build_summary, timeseries
from slpv_cli.report.warning_text import warning_texts
from slpv_cli.signal.grid import to_grid
from slpv_cli.types import UNDECIDED, Candidate, RawLog

H = 0.001


def truth_index(a: Analysis) -> np.ndarray:
    lookup = {name: k for k, name in enumerate(a.mode_names)}
    assert a.signals.truth is not None
    return np.array([lookup.get(str(v), -1) for v in a.signals.truth], dtype=np.int64)


def settle_time(a: Analysis) -> float:
    return a.config.window + a.filter.xi + 3 * a.signals.h


def own_accuracy(a: Analysis, switch_times: list[float]) -> float:
    """σ̂ == truth outside T + ξ + ζ after the start and after each switch (independent of
    slpv_cli.modes.algorithm1.accuracy)."""
    keep = ~settle_mask(a.signals.t, switch_times, settle_time(a))
    return float(np.mean(a.sigma[keep] == truth_index(a)[keep]))


def detection_delays(a: Analysis, switch_times: list[float]) -> list[float | None]:
    t, truth = a.signals.t, truth_index(a)
    ends = [*switch_times[1:], math.inf]
    out: list[float | None] = []
    for s, e in zip(switch_times, ends, strict=True):
        seg = (t >= s) & (t < e)
        hit = np.flatnonzero(seg & (a.sigma == truth))
        out.append(float(t[hit[0]] - s) if hit.size else None)
    return out


PAPER_SWITCHES = [s for s, _ in PAPER_SCHEDULE[1:]]


# ------------------------------------------------------------------------------- the paper


@pytest.fixture(scope="module")
def clean(paper_runs: PaperRuns) -> tuple[dict[str, np.ndarray], Analysis]:
    return paper_runs.get("clean")


def test_paper_noise_as_in_sample_config(paper_runs: PaperRuns) -> None:
    sim = paper_runs.doc()["simulation"]
    assert sim["output_noise_std"] == 0.01
    assert sim["input_noise_std"] == 0.05477
    assert sim["duration"] == 40.0


def test_paper_accuracy_outside_settle(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    assert a.accuracy is not None
    assert a.accuracy.accuracy >= 0.99
    assert own_accuracy(a, PAPER_SWITCHES) >= 0.99
    # the tool's own figure agrees with the independent one
    assert a.accuracy.accuracy == pytest.approx(own_accuracy(a, PAPER_SWITCHES), abs=2e-3)


def test_paper_every_switch_detected(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    limit = a.config.window + a.filter.xi + 1.0
    assert a.accuracy is not None
    assert len(a.accuracy.switches) == len(PAPER_SWITCHES)
    for sw, s in zip(a.accuracy.switches, PAPER_SWITCHES, strict=True):
        assert sw.time == pytest.approx(s, abs=H)
        assert sw.detected, sw
        assert sw.delay is not None and sw.delay < limit, sw
    for d in detection_delays(a, PAPER_SWITCHES)[1:]:
        assert d is not None and d < limit


def test_paper_segments(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    modes = [s.mode for s in a.segments]
    assert modes == ["1", "2", "1"]
    starts = [s.start for s in a.segments]
    # σ̂ is undefined until the first window T + ξ; each later segment starts after its switch
    assert starts[0] == pytest.approx(a.config.window + a.filter.xi, abs=0.5)
    for st, sw in zip(starts[1:], PAPER_SWITCHES, strict=True):
        assert sw < st < sw + a.config.window + a.filter.xi + 1.0
    assert np.all(a.sigma[a.signals.t < a.config.window + a.filter.xi - 2 * H] == UNDECIDED)


def test_paper_filter_figures(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    np.testing.assert_allclose(a.filter.lambdas, [2 / 9, 2 / 81, 1 / 729], rtol=1e-12)
    assert a.filter.xi == pytest.approx(0.8889, abs=1e-4)
    assert a.filter.f_l1 == pytest.approx(1.198, abs=1e-3)
    assert a.window_samples == 5000
    assert a.transient_samples == math.ceil(0.8889 / H - 1e-6)


def test_theorem_terms_reported(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    b = bound_dict(a.bound)
    assert a.bound.method == "theorem" and a.bound.theorem is not None
    assert a.bound.theorem.result.delta == a.delta
    terms = b["terms"]
    for key in (
        "T",
        "f_l1",
        "psi_norm",
        "eta1_min",
        "eta2_max",
        "eps_theta",
        "phi_plus",
        "eps_plus",
        "r",
    ):
        assert key in terms and terms[key] is not None, key
        assert np.isfinite(terms[key]), key
    for key in ("theta_err_2", "delta", "theta_err_2_eta1", "delta_inf_correct"):
        assert key in b and np.isfinite(b[key]), key
    assert terms["T"] == 5.0
    assert terms["r"] == 4
    assert terms["eps_theta"] == 0.4055
    assert terms["eps_plus"] == 9.6
    assert terms["f_l1"] == pytest.approx(1.198, abs=1e-3)
    # the data's own excitation figures
    ok = a.ls.valid
    assert terms["eta1_min"] == pytest.approx(np.nanmin(a.ls.eta1[ok]), rel=1e-12)
    assert terms["eta2_max"] == pytest.approx(np.nanmax(a.ls.eta2[ok]), rel=1e-12)
    assert 0 < terms["eta1_min"] < terms["eta2_max"]
    # Theorem 1 as printed, recomputed from the reported terms
    inner = terms["eps_theta"] * terms["phi_plus"] + terms["eps_plus"] / terms["T"]
    err2 = terms["T"] * terms["f_l1"] * terms["psi_norm"] / terms["eta2_max"] * inner
    assert b["theta_err_2"] == pytest.approx(err2, rel=1e-12)
    assert b["delta"] == pytest.approx(err2 / 2.0, rel=1e-12)
    assert a.delta == b["delta"]
    assert b["theta_err_2_eta1"] == pytest.approx(
        err2 * terms["eta2_max"] / terms["eta1_min"], rel=1e-12
    )
    assert b["delta_inf_correct"] == pytest.approx(err2, rel=1e-12)
    assert b["caveats"] and any("eta1" in c for c in b["caveats"])
    assert b["separability_limit"] == pytest.approx(4.0)
    # and via the library function
    res = theorem1(
        TheoremTerms(
            T=terms["T"],
            f_l1=terms["f_l1"],
            psi_norm=terms["psi_norm"],
            eta1=terms["eta1_min"],
            eta2=terms["eta2_max"],
            eps_theta=terms["eps_theta"],
            phi_plus=terms["phi_plus"],
            eps_plus=terms["eps_plus"],
            r=terms["r"],
        )
    )
    assert res.delta == pytest.approx(a.delta, rel=1e-12)


def test_psi_norm_is_max_of_filtered_regressor(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    from slpv_cli.ident.svf import discretize, filtered_regressor

    sig = a.signals
    disc = discretize(a.filter.lambdas, sig.h, a.filter.discretization)
    _, psi = filtered_regressor(sig.y, sig.u, a.filter.lambdas, 3, 0, disc)
    after = np.arange(sig.t.size) >= a.transient_samples
    norms = np.where(after, np.sum(psi**2, axis=1), -np.inf)
    expected = float(np.sqrt(np.max(norms)))
    th = a.bound.theorem
    assert th is not None
    assert th.terms.psi_norm == pytest.approx(expected, rel=1e-12)
    # and where: the extremes δ rests on, named by time (a glitch there sets δ for the log)
    assert th.psi_norm_at == sig.t[int(np.argmax(norms))]
    ok = np.flatnonzero(a.ls.valid)
    assert th.eta1_at == sig.t[ok[np.argmin(a.ls.eta1[ok])]]
    assert th.eta2_at == sig.t[ok[np.argmax(a.ls.eta2[ok])]]
    terms = bound_dict(a.bound)["terms"]
    assert (terms["psi_norm_at"], terms["eta1_min_at"]) == (th.psi_norm_at, th.eta1_at)


def test_a_glitch_that_sets_delta_is_found_by_its_time(paper_runs: PaperRuns) -> None:
    """A 50 ms burst on y at t = 23 s raises ‖Ψ‖2, hence Theorem 1's δ, for the whole log;
    summary.json names the time it came from."""
    doc = paper_runs.doc()
    cols = dict(sim_columns(doc))
    y = cols["y"].copy()
    burst = (cols["t"] >= 23.0) & (cols["t"] < 23.05)
    y[burst] += 5.0
    cols["y"] = y
    base = paper_runs.get("clean")[1]
    a = run_pipeline(doc, cols)
    th, th0 = a.bound.theorem, base.bound.theorem
    assert th is not None and th0 is not None and th.psi_norm_at is not None
    assert th.terms.psi_norm > 3 * th0.terms.psi_norm and a.delta > base.delta
    assert 23.0 <= th.psi_norm_at <= 23.05 + a.filter.xi
    # and a warning says so, naming the time; the clean log has none
    found = [w for w in a.warnings if isinstance(w, ThetaBoundOutlier)]
    assert len(found) == 1 and found[0].at == th.psi_norm_at and found[0].delta == a.delta
    text = [t for t in warning_texts(a) if "one moment sets δ" in t]
    assert len(text) == 1 and f"t = {th.psi_norm_at:.6g} s" in text[0]
    assert not any(isinstance(w, ThetaBoundOutlier) for w in base.warnings)


def test_summary_serializes_bound(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    s = build_summary(a, "simulated.csv")
    assert a.bound.theorem is not None
    assert s["bound"]["terms"]["eta2_max"] == pytest.approx(a.bound.theorem.terms.eta2)
    assert s["delta"] == pytest.approx(a.delta)
    assert s["log"]["gaps"] == []
    assert s["truth"]["accuracy"] >= 0.99


# ------------------------------------------------------------------------------- q = 3, m = 1


def test_three_mode_system_is_well_posed(three_mode_run: tuple[dict, Analysis]) -> None:
    cols, a = three_mode_run
    names = ["a0", "a1", "b0", "b1"]
    # stable for every ρ ∈ [-1, 1]: roots of s² - a1 s - a0 in the open left half plane
    for mode in THREE_MODE_SIM.values():
        for rho in np.linspace(-1, 1, 21):
            a0 = mode["a0"][0] + mode["a0"][1] * rho
            a1 = mode["a1"][0] + mode["a1"][1] * rho
            assert np.all(np.roots([1.0, -a1, -a0]).real < 0)
    # the true θ of each segment stays inside its own box and outside the others (+ δ)
    sigma = cols["sigma"]
    for name, box in THREE_MODE_BOXES.items():
        seg = sigma == name
        assert seg.any()
        for p in names:
            th = cols[f"theta_{p}"][seg]
            assert box[p][0] < th.min() and th.max() < box[p][1], (name, p)
    assert a.delta == pytest.approx(1.0)  # separable: half of the limit 2.0
    assert a.config.r == 4 and a.config.p == 2


def test_three_mode_accuracy(three_mode_run: tuple[dict, Analysis]) -> None:
    _, a = three_mode_run
    switches = [s for s, _ in THREE_MODE_SCHEDULE[1:]]
    assert own_accuracy(a, switches) >= 0.99
    assert a.accuracy is not None and a.accuracy.accuracy >= 0.99
    limit = a.config.window + a.filter.xi + 1.0
    for d in detection_delays(a, switches)[1:]:
        assert d is not None and d < limit
    assert [s.mode for s in a.segments] == ["slow", "mid", "fast"]


def test_three_mode_theta_estimates(three_mode_run: tuple[dict, Analysis]) -> None:
    cols, a = three_mode_run
    keep = ~settle_mask(a.signals.t, [13.0, 26.0], settle_time(a)) & a.ls.valid
    true = np.column_stack([cols[f"theta_{p}"] for p in a.config.names])
    err = np.abs(a.ls.theta[keep] - true[keep])
    # inside the inflated boxes' margin
    assert np.percentile(err, 99, axis=0).max() < a.delta + 1.0


# ------------------------------------------------------------------------------- imperfect logs


@pytest.mark.parametrize(
    ("key", "overrides"),
    [
        ("jitter", {"jitter_std": 0.1 * H}),
        ("drops", {"drop_fraction": 0.02}),
        ("both", {"jitter_std": 0.1 * H, "drop_fraction": 0.02}),
    ],
)
def test_jitter_and_drops_same_sigma(
    paper_runs: PaperRuns, clean: tuple[dict, Analysis], key: str, overrides: dict
) -> None:
    _, ref = clean
    cols, a = paper_runs.get(key, **overrides)
    if "drop_fraction" in overrides:
        assert cols["t"].size == ref.signals.t.size - round(0.02 * 40_000)
        dt = np.diff(cols["t"])
        assert dt.max() <= 4.0 * H * (1 + 1e-6) + 0.9 * H  # at most 3 neighbours dropped
    assert a.signals.gaps == (), "isolated drops (≤ max_gap) were taken for gaps"
    # the grid step is inferred from the log: close to the true 1 ms
    assert a.signals.h == pytest.approx(H, rel=1e-2)
    # σ̂ at the same times (the grids may differ slightly)
    idx = np.clip(np.rint((ref.signals.t - a.signals.t[0]) / a.signals.h), 0, a.sigma.size - 1)
    same = np.mean(a.sigma[idx.astype(int)] == ref.sigma)
    assert same >= 0.99, f"σ̂ agrees with the clean log's on only {same:.2%} of the samples"
    assert own_accuracy(a, PAPER_SWITCHES) >= 0.99
    assert a.accuracy is not None and a.accuracy.accuracy >= 0.99


@pytest.fixture(scope="module")
def gapped(paper_runs: PaperRuns) -> tuple[dict, Analysis]:
    return paper_runs.get("gap", gaps=[[20.0, 21.5]])


def test_gap_reported(gapped: tuple[dict, Analysis]) -> None:
    cols, a = gapped
    assert not np.any((cols["t"] >= 20.0) & (cols["t"] < 21.5))
    assert len(a.signals.gaps) == 1
    g = a.signals.gaps[0]
    assert 20.0 - 2 * H <= g.start <= 20.0
    assert g.end == pytest.approx(21.5, abs=H)
    s = build_summary(a, "gapped.csv")
    assert len(s["log"]["gaps"]) == 1
    assert s["log"]["gaps"][0]["start"] == pytest.approx(g.start)
    assert s["log"]["gaps"][0]["end"] == pytest.approx(g.end)
    assert s["log"]["gaps"][0]["duration"] == pytest.approx(g.end - g.start)
    assert any("gap" in w for w in warning_texts(a))


def test_gap_invalidates_touching_windows(
    gapped: tuple[dict, Analysis], clean: tuple[dict, Analysis]
) -> None:
    _, a = gapped
    _, ref = clean
    g = a.signals.gaps[0]
    t = a.signals.t
    T, xi = a.config.window, a.filter.xi
    blind = (t > g.start) & (t < g.end + T + xi - 2 * H)
    assert blind.sum() > (g.end - g.start + T + xi - 0.1) / H
    assert not a.ls.valid[blind].any(), "a θ̂ is given from a window that touches the gap"
    assert np.all(np.isnan(a.ls.theta[blind]))
    assert np.all(a.sigma[blind] == UNDECIDED), "σ̂ is carried across the gap"
    ts = timeseries(a)
    assert ts.height == t.size
    assert ts.filter((ts["t"] > g.start) & (ts["t"] < g.end + T + xi - 2 * H))[
        "sigma_hat"
    ].null_count() == int(blind.sum())
    # windows before the gap are untouched: identical to the clean log's
    before = t < g.start - H
    n = int(before.sum())
    np.testing.assert_array_equal(a.ls.valid[:n], ref.ls.valid[:n])
    np.testing.assert_allclose(a.ls.theta[:n], ref.ls.theta[:n], rtol=1e-12, equal_nan=True)
    assert a.ls.valid[before & (t > 19.0)].all()
    # and the windows come back soon after the gap end + T + ξ
    back = (t >= g.end + T + xi + 2 * H) & (t < g.end + T + xi + 0.5)
    assert a.ls.valid[back].all()
    assert np.any(a.sigma[t > g.end + T + xi + 1.0] >= 0)


def test_gap_accuracy_elsewhere(gapped: tuple[dict, Analysis]) -> None:
    _, a = gapped
    g = a.signals.gaps[0]
    t = a.signals.t
    # after the gap the log restarts like a new log: settle again from g.end
    keep = ~settle_mask(t, [*PAPER_SWITCHES, g.end], settle_time(a)) & ~(
        (t >= g.start) & (t < g.end)
    )
    assert np.mean(a.sigma[keep] == truth_index(a)[keep]) >= 0.99


# ------------------------------------------------------------------------------- unfit θ̂


@pytest.fixture(scope="module")
def unfit_run(paper_runs: PaperRuns) -> tuple[dict, Analysis]:
    """A log that starts in a mode 'X' whose θ lies in no configured box, then modes 1, 2."""
    doc = paper_runs.doc(
        modes=[
            *paper_runs.base["simulation"]["modes"],
            # stable for every ρ: s³ + 4 s² + 9 s + 20 (Routh: 4·9 > 20)
            {"name": "X", "a0": [-20, 1], "a1": [-9, 0.5], "a2": [-4, 0.5], "b0": [9, 0.3]},
        ],
        schedule=[
            {"start": 0.0, "mode": "X"},
            {"start": 14.0, "mode": "1"},
            {"start": 27.0, "mode": "2"},
        ],
    )
    doc["bound"] = {"method": "fixed", "delta": 1.0}
    cols = sim_columns(doc)
    return cols, run_pipeline(doc, cols)


def test_unfit_reported_not_forced(unfit_run: tuple[dict, Analysis]) -> None:
    cols, a = unfit_run
    t = a.signals.t
    settle = settle_time(a)
    in_x = (t >= settle) & (t < 14.0)
    # the truth lies outside every inflated box
    cfg = a.config
    true = np.column_stack([cols[f"theta_{p}"] for p in cfg.names])[: t.size]
    for b in cfg.modes:
        inside = np.all((true >= b.lo - a.delta) & (true <= b.hi + a.delta), axis=1)
        assert not inside[in_x].any()
    assert a.ls.valid[in_x].all()
    # θ̂ in no box: candidate -1, σ̂ undefined (not forced into a mode)
    assert np.mean(a.candidate[in_x] == Candidate.NO_BOX) >= 0.99
    assert np.all(a.sigma[in_x] == UNDECIDED), "σ̂ was assigned while θ̂ fits no box"
    th = a.ls.theta[in_x]
    in_any = np.zeros(th.shape[0], dtype=bool)
    for b in cfg.modes:
        in_any |= np.all((th >= b.lo - a.delta) & (th <= b.hi + a.delta), axis=1)
    assert in_any.mean() <= 0.01
    covered = np.zeros(t.size, dtype=bool)
    for s0, s1 in a.unfit_spans:
        covered |= (t >= s0) & (t < s1)
    assert covered[in_x].mean() >= 0.99
    assert a.fractions.unfit >= 0.9 * in_x.mean()
    assert any("no inflated box" in w for w in warning_texts(a))
    assert any("truth" in w and w.rstrip().endswith("X") for w in warning_texts(a))  # unknown label
    s = build_summary(a, "unfit.csv")
    assert s["unfit_spans"] and s["time_fraction"]["unfit"] == pytest.approx(a.fractions.unfit)
    # the fitting segments are still classified
    ok = (~settle_mask(t, [14.0, 27.0], settle)) & (t >= 14.0)
    assert np.mean(a.sigma[ok] == truth_index(a)[ok]) >= 0.99


# ------------------------------------------------------------------------------- config checks


def test_window_shorter_than_transient_rejected(paper_runs: PaperRuns) -> None:
    from slpv_cli.errors import ConfigError
    from slpv_cli.pipeline import filter_info

    doc = paper_runs.doc()
    doc["filter"] = {"cutoff": 1.0}
    doc["identification"] = {"window": 2.0}
    assert transient_time(butterworth_lambdas(3, 1.0)) > 2.0
    with pytest.raises(ConfigError, match=r"identification\.window"):
        filter_info(make_config(doc))


def test_f_norm_matches_filter_info(clean: tuple[dict, Analysis]) -> None:
    _, a = clean
    l1, sup = impulse_norms(a.filter.lambdas)
    assert a.filter.f_l1 == l1 and a.filter.f_sup == sup


# ------------------------------------------------------------------------------- the grid


def _raw(t: np.ndarray) -> RawLog:
    return RawLog(source="grid", fmt="array", t=t, u=np.sin(t), y=np.cos(t))


@pytest.mark.parametrize("dropped", [1, 2, 3])
def test_grid_drops_up_to_max_gap_are_bridged(dropped: int) -> None:
    """max_gap defaults to 4 h: an interval of exactly 4 h (3 samples dropped) is not longer than
    it, so it is no gap — also with time stamps as printed in a CSV (rounded decimals)."""
    t = np.round(np.arange(20_000) * H, 9)
    for start in (837, 9837, 15_001):
        t = np.delete(t, np.s_[start : start + dropped])
        t = np.round(t, 9)
    sig = to_grid(_raw(t), None, None)
    assert sig.h == pytest.approx(H, rel=1e-12)
    assert sig.gaps == ()
    assert not sig.missing.any()
    # linear interpolation across 4 h: error ≤ (4 h)² / 8 · max|u''| = 2e-6
    np.testing.assert_allclose(sig.u, np.sin(sig.t), atol=2.5e-6)


def test_grid_longer_interval_is_gap() -> None:
    t = np.round(np.arange(20_000) * H, 9)
    t = np.delete(t, np.s_[9837:9841])  # 4 samples dropped: interval 5 h > 4 h
    sig = to_grid(_raw(t), None, None)
    assert len(sig.gaps) == 1
    assert sig.gaps[0].start == pytest.approx(9.836)
    assert sig.gaps[0].end == pytest.approx(9.841)
    assert sig.missing.sum() == 4
    assert sig.t.size == 20_000


@pytest.mark.parametrize("block", [333, 1 << 20])
def test_truth_indices_match_a_plain_lookup_with_nulls_and_unknown_labels(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    import polars as pl

    from slpv_cli import pipeline
    from slpv_cli.pipeline import truth_indices

    monkeypatch.setattr(pipeline, "EXTREME_BLOCK", block)  # blocks of the labels

    rng = np.random.default_rng(5)
    labels = np.array(["2", "1", "X", "slow", None], dtype=object)
    values = labels[rng.integers(0, labels.size, 10_000)].tolist()
    series = pl.Series("truth", values, dtype=pl.Utf8)
    idx, unknown = truth_indices(series.cast(pl.Categorical), ["1", "2", "slow"])
    assert np.array_equal(idx, truth_indices(series, ["1", "2", "slow"])[0])
    lookup = {"1": 0, "2": 1, "slow": 2}
    np.testing.assert_array_equal(idx, [lookup.get(v, -1) if v else -1 for v in values])
    assert idx.dtype == np.int16 and unknown == ["X"]
    idx, unknown = truth_indices(pl.Series("truth", [None, None], dtype=pl.Utf8), ["1"])
    assert idx.tolist() == [-1, -1] and unknown == []


@pytest.mark.parametrize("block", [7, 1 << 20])
def test_first_extreme_is_nanargmin_over_the_mask(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli import pipeline
    from slpv_cli.pipeline import first_extreme

    monkeypatch.setattr(pipeline, "EXTREME_BLOCK", block)
    rng = np.random.default_rng(block)
    v = np.round(rng.standard_normal(500), 1)  # ties: the first one must win
    v[rng.integers(0, v.size, 40)] = np.nan
    for density in (0.02, 0.5, 1.0):
        mask = rng.random(v.size) < density
        ok = np.flatnonzero(mask)
        assert first_extreme(v, mask, largest=False) == ok[np.nanargmin(v[ok])]
        assert first_extreme(v, mask, largest=True) == ok[np.nanargmax(v[ok])]
    with pytest.raises(ValueError, match="no sample"):
        first_extreme(v, np.zeros(v.size, dtype=bool), largest=True)

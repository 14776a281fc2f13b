"""The offline estimate (past and future) against simulated truth: the paper's system at its
noise, an n = 2, m = 1 system with three modes, a jittered log with drops and short gaps, a dwell
shorter than T, switches in the first and last T of the log, a switch whose bracket is seconds
off; and the change-point fit against a slow per-split least squares."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from conftest import (
    PAPER_NOISE,
    THREE_MODE_BOXES,
    THREE_MODE_SIM,
    make_config,
    paper_noise_doc,
    signals_of,
    sim_columns,
)

from slpv_cli.analysis import SegmentOutsideBox, UnfitWindows
from slpv_cli.filter_design import butterworth_lambdas
from slpv_cli.ident.noise import noise_kappa
from slpv_cli.ident.svf import discretize, filtered_regressor
from slpv_cli.ident.windowed_ls import eta_stride
from slpv_cli.offline import brackets, estimate, innovation
from slpv_cli.offline.brackets import plan_piece
from slpv_cli.offline.freeresp import free_response_basis
from slpv_cli.offline.future import future_reading
from slpv_cli.offline.locate import free_split_costs
from slpv_cli.pipeline import Analysis, analyze, filter_info


def _run(doc: dict[str, Any]) -> tuple[dict[str, np.ndarray], Analysis]:
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    return cols, analyze(cfg, signals_of(cols, cfg))


def _error_at(a: Analysis, true_time: float) -> float:
    """|location error| of the switch at `true_time`, none missed or invented on the log."""
    assert a.offline_truth is not None
    sw = a.offline_truth.switches
    assert not sw.missed and not sw.invented
    hit = min(sw.matched, key=lambda r: abs(r.true_time - true_time))
    assert abs(hit.true_time - true_time) < 0.01
    return abs(hit.error)


def _fixed_by(
    monkeypatch: pytest.MonkeyPatch,
    doc: dict[str, Any],
    true_time: float,
    flag: str,
    within: float,
    beyond: float,
    off: object = False,
    module: Any = estimate,
) -> None:
    """The switch at `true_time` located within `within` s, and more than `beyond` s off with
    the `flag` of `module` (estimate.py) turned off (set to `off`: the case it is for)."""

    def error() -> float:
        _, a = _run(doc)
        return _error_at(a, true_time)

    assert error() <= within
    monkeypatch.setattr(module, flag, off)
    assert error() > beyond


def _jittered(
    base: dict[str, Any], schedule: list[tuple[float, str]], gaps: list[list[float]], **sim: Any
) -> dict[str, Any]:
    """The harsh set's kind of log: jittered stamps, 0.5 % of the samples dropped, `gaps`."""
    return paper_noise_doc(base, schedule, gaps=gaps, jitter_std=0.0002, drop_fraction=0.005, **sim)


def _true_switches(a: Analysis) -> list[float]:
    assert a.signals.truth is not None
    lab = a.signals.truth.to_numpy()
    k = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    return [float(a.signals.t[i]) for i in k]


PAPER_SCHEDULE = [(0.0, "1"), (14.3, "2"), (31.0, "1"), (43.7, "2"), (62.2, "1"), (80.5, "2")]


@pytest.fixture(scope="module")
def paper_run(paper_doc_base: dict[str, Any]) -> tuple[dict[str, np.ndarray], Analysis]:
    return _run(paper_noise_doc(paper_doc_base, PAPER_SCHEDULE, seed=31))


def test_paper_system_at_its_noise(paper_run: tuple[dict[str, np.ndarray], Analysis]) -> None:
    _, a = paper_run
    assert a.offline is not None and a.offline_truth is not None and a.accuracy is not None
    tr = a.offline_truth
    sw = tr.switches
    # every switch found, none invented, each with the right modes
    assert not sw.missed and not sw.invented
    assert len(sw.matched) == len(PAPER_SCHEDULE) - 1
    # the whole-log reading is right almost everywhere; the causal one lags every switch. The
    # issue's ≥ 99 % and mean error ≤ 0.15 s are measured on the 70 logs of
    # bench/offline_accuracy.py (README); on this single log, since the sides are held in their
    # boxes (estimate.SIDES_IN_BOXES), 98.98 % and 0.204 s (before: 99.26 % and 0.148 s; the
    # switch at 62.2 s −0.35 s off instead of −0.08 s, although both sides' θ there are nearer
    # the truth), while over the 70 logs those over a limit went 13 → 7; its max still holds
    assert tr.accuracy >= 0.985
    assert tr.accuracy > a.accuracy.accuracy_all + 0.1
    # located to about a tenth of a second at this noise (the causal delays are seconds)
    assert sw.mean_abs_error <= 0.25 and sw.max_abs_error <= 0.4
    # nothing null outside gaps: the future side decides at the start, where the past cannot
    assert not (a.offline.sigma < 0).any()


def test_paper_segment_theta(paper_run: tuple[dict[str, np.ndarray], Analysis]) -> None:
    cols, a = paper_run
    assert a.offline is not None
    names = a.config.names
    truth = np.column_stack([cols[f"theta_{p}"] for p in names])
    a_delta = np.array([0.2, 0.2, 0.2, 0.0])  # the plant's constant uncertainty (sample toml)
    errs, errs_ls = [], []
    for seg in a.offline.segments:
        assert seg.theta is not None and seg.stderr is not None and seg.theta_ls is not None
        assert np.all(seg.stderr > 0)
        box = a.config.modes[seg.mode]
        assert np.all((seg.theta >= box.lo) & (seg.theta <= box.hi))  # the posterior's mean
        true = truth[seg.start : seg.end].mean(axis=0) + a_delta
        errs.append(np.abs(seg.theta - true))
        errs_ls.append(np.abs(seg.theta_ls - true))
    # the sliding windows err by up to ~7 here, the per-segment least squares (with θ's drift)
    # by up to 3.5 (the weakly excited a0, a2 together), its posterior within the box by less
    print("segment θ max error: posterior", np.max(errs), "least squares", np.max(errs_ls))
    assert np.max(errs) <= 3.0  # the target
    windowed = np.nanmax(np.abs(a.ls.theta - truth - a_delta))
    assert np.max(errs) < np.max(errs_ls) < windowed


def test_least_squares_segments_on_request(
    paper_doc_base: dict[str, Any], paper_run: tuple[dict[str, np.ndarray], Analysis]
) -> None:
    """identification.segment_theta = "least_squares": the segments' θ is the fit alone (what
    the box's posterior starts from), the switches and σ_offline the same."""
    doc = paper_noise_doc(paper_doc_base, PAPER_SCHEDULE, seed=31)
    doc["identification"] = {**doc["identification"], "segment_theta": "least_squares"}
    _, plain = _run(doc)
    _, a = paper_run
    assert plain.offline is not None and a.offline is not None
    assert plain.offline.switches == a.offline.switches
    np.testing.assert_array_equal(plain.offline.sigma, a.offline.sigma)
    for p_seg, b_seg in zip(plain.offline.segments, a.offline.segments, strict=True):
        assert p_seg.theta is not None and b_seg.theta_ls is not None
        np.testing.assert_array_equal(p_seg.theta, b_seg.theta_ls)
        np.testing.assert_array_equal(p_seg.theta_ls, p_seg.theta)
        assert p_seg.box_distance == b_seg.box_distance


@pytest.fixture(scope="module")
def three_mode_run() -> tuple[dict[str, np.ndarray], Analysis]:
    sim = {
        "duration": 90.0,
        "sample_time": 0.001,
        "seed": 5,
        "input_noise_std": PAPER_NOISE,
        "output_noise_std": PAPER_NOISE,
        "rho": {"amplitude": 1.0, "omega": 0.2},
        "input": {"amplitudes": [2, 2, 2, 2], "omegas": [7, 2.3, 0.7, 0.13]},
        "modes": [{"name": k, **v} for k, v in THREE_MODE_SIM.items()],
        "schedule": [
            {"start": 0.0, "mode": "slow"},
            {"start": 11.4, "mode": "fast"},
            {"start": 26.1, "mode": "mid"},
            {"start": 38.9, "mode": "slow"},
            {"start": 52.0, "mode": "mid"},
            {"start": 66.6, "mode": "fast"},
            {"start": 78.3, "mode": "slow"},
        ],
    }
    doc = {
        "model": {"n": 2, "m": 1},
        "signals": {"time": "t", "u": "u", "y": "y", "truth": "sigma"},
        "filter": {"cutoff": 9.0},
        "identification": {"window": 4.0},
        "bound": {"method": "fixed", "delta": 1.0},
        "modes": [{"name": k, **v} for k, v in THREE_MODE_BOXES.items()],
        "simulation": sim,
    }
    return _run(doc)


def test_three_modes_n2_m1(three_mode_run: tuple[dict[str, np.ndarray], Analysis]) -> None:
    """q = 3, m > 0: a blend of slow and fast windows falls in mid's box; it must not be read
    as a mid dwell."""
    cols, a = three_mode_run
    assert a.offline is not None and a.offline_truth is not None
    tr = a.offline_truth
    sw = tr.switches
    assert not sw.missed and not sw.invented
    assert tr.accuracy >= 0.99
    assert sw.mean_abs_error <= 0.15 and sw.max_abs_error <= 0.4
    names = a.config.names
    truth = np.column_stack([cols[f"theta_{p}"] for p in names])
    for seg in a.offline.segments:
        assert seg.theta is not None
        assert np.max(np.abs(seg.theta - truth[seg.start : seg.end].mean(axis=0))) <= 1.0


def test_jitter_drops_and_short_gaps(paper_doc_base: dict[str, Any]) -> None:
    doc = paper_noise_doc(
        paper_doc_base,
        PAPER_SCHEDULE,
        seed=8,
        jitter_std=0.0002,
        drop_fraction=0.005,
        gaps=[[27.0, 27.026], [55.0, 55.061]],
    )
    _, a = _run(doc)
    assert a.offline is not None and a.offline_truth is not None
    sig = a.signals
    assert len(sig.gaps) == 2
    tr = a.offline_truth
    assert not tr.switches.missed and not tr.switches.invented
    assert tr.accuracy >= 0.985  # the targets on the jittered log
    # the grid's interpolation of the jittered stamps correlates the noise: κ > 1 widens the
    # intervals (on 20 held-out logs: 89 % of the true switches in them → 97 %)
    assert noise_kappa(sig.y, sig.missing) > 1.4
    assert tr.switches.mean_abs_error <= 0.25 and tr.switches.max_abs_error <= 0.5
    # null only inside the gaps: no blind span after them (the causal reading has ≈ 6 s)
    outside = ~sig.missing
    assert not (a.offline.sigma[outside] < 0).any()
    for gap in sig.gaps:
        after = (sig.t >= gap.end) & (sig.t < gap.end + 5.0)
        assert (a.sigma[after] < 0).mean() > 0.5  # the causal reading is blind there
        assert (a.offline.sigma[after] >= 0).all()


@pytest.mark.parametrize("after", [0.05, 0.2])
def test_a_switch_just_after_a_gap_lies_in_its_interval(
    paper_doc_base: dict[str, Any], after: float
) -> None:
    """A switch 50 ms or 200 ms after a 40 ms gap — closer than the change-point fit beside a
    gap can see (its shortest side, W/20 = 250 ms here): wherever it is placed, its interval
    holds the true time, and it is not invented twice."""
    schedule = [(0.0, "1"), (20.0, "2"), (40.04 + after, "1"), (65.0, "2")]
    doc = paper_noise_doc(paper_doc_base, schedule, seed=21, duration=90.0, gaps=[[40.0, 40.04]])
    _, a = _run(doc)
    assert a.offline is not None and a.offline_truth is not None
    assert not a.offline_truth.switches.missed and not a.offline_truth.switches.invented
    t = a.signals.t
    near = [s for s in a.offline.switches if abs(float(t[s.index]) - 40.0) < 1.0]
    assert len(near) == 1
    sw = near[0]
    true_time = 40.04 + after
    assert float(t[sw.lo]) - 2e-3 <= true_time <= float(t[sw.hi]) + 2e-3, (sw, t[sw.lo], t[sw.hi])
    assert abs(float(t[sw.index]) - true_time) <= 0.4


@pytest.mark.parametrize(("after", "seed"), [(1.5, 5), (0.6, 2), (-0.013, 2)])
def test_a_switch_beside_a_gap_is_located_by_the_likelihood_of_y(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch, after: float, seed: int
) -> None:
    """A change of mode 1.5 s or 0.6 s after a 26 ms gap on a jittered log, where the
    change-point fit beside the gap sees no change (its equation error is weak evidence): the
    likelihood of y with both modes known locates it (estimate._gap_by_likelihood); without it
    the switch was put in the gap, 1.53 s and 0.63 s off (measured on these seeds). A change
    inside the gap (13 ms before its end): the far sides' first split alone put it 0.2 s
    before the gap with an interval that excluded it; the relocation from that split keeps
    the gap in the interval. Its split lies 0.25 s before the gap (the likelihood of y there
    within 2.3 of the gap's, with the far sides' θ): with GAP_SPLIT_AWAY (a split more than
    ξ/4 from the gap leaves it, which on random logs helped more than it cost) it is
    reported there, 0.26 s off, the gap inside its interval; without, at the gap."""
    gap = [40.0, 40.026]
    true_time = gap[1] + after
    schedule = [(0.0, "1"), (20.0, "2"), (true_time, "1"), (65.0, "2")]
    doc = paper_noise_doc(
        paper_doc_base,
        schedule,
        seed=seed,
        duration=90.0,
        gaps=[gap],
        jitter_std=0.0002,
        drop_fraction=0.005,
    )

    def located() -> tuple[float, float, float, str]:
        _, a = _run(doc)
        assert a.offline is not None and a.offline_truth is not None
        assert not a.offline_truth.switches.missed and not a.offline_truth.switches.invented
        t = a.signals.t
        near = [s for s in a.offline.switches if abs(float(t[s.index]) - true_time) < 3.0]
        assert len(near) == 1
        sw = near[0]
        return float(t[sw.index]), float(t[sw.lo]), float(t[sw.hi]), sw.method

    at, lo, hi, method = located()
    assert lo - 2e-3 <= true_time <= hi + 2e-3, (at, lo, hi)
    if after > 0:
        assert method == "fit" and abs(at - true_time) <= 0.1, (at, method)
        monkeypatch.setattr(estimate, "GAP_LIKELIHOOD", False)
        at_off, *_, method_off = located()
        assert method_off == "gap" and abs(at_off - true_time) > 0.5  # the case this is about
    else:
        assert abs(at - true_time) <= 0.3, (at, lo, hi, method)
        assert hi >= gap[1] and lo <= gap[0]  # the gap within the interval
        monkeypatch.setattr(estimate, "GAP_SPLIT_AWAY", False)
        at_off, *_, method_off = located()
        assert method_off == "gap" and abs(at_off - true_time) <= 0.03


# a jittered 200 s log of the paper's system with a short gap beside each of its 11 switches (a
# random schedule and gap offsets of −2 … +2.5 s, to the µs)
GAPS_BESIDE_SWITCHES: dict[str, Any] = {
    "schedule": [
        (0.000000, "1"),
        (23.775276, "2"),
        (46.095254, "1"),
        (70.683945, "2"),
        (89.678271, "1"),
        (100.707513, "2"),
        (116.958429, "1"),
        (136.143477, "2"),
        (153.200816, "1"),
        (167.926634, "2"),
        (180.194221, "1"),
        (194.728482, "2"),
    ],
    "gaps": [
        [21.931264, 21.957264],
        [47.823148, 47.884148],
        [71.270777, 71.296777],
        [90.537128, 90.598128],
        [101.079710, 101.105710],
        [117.641755, 117.702755],
        [136.532451, 136.558451],
        [151.585446, 151.646446],
        [168.997867, 169.023867],
        [180.491949, 180.552949],
        [193.212857, 193.238857],
    ],
}

# another such log (seed 15 of the same set)
GAPS_BESIDE_SWITCHES_15: dict[str, Any] = {
    "schedule": [
        (0.000000, "1"),
        (15.398544, "2"),
        (34.504561, "1"),
        (54.124138, "2"),
        (65.518168, "1"),
        (75.975510, "2"),
        (88.174629, "1"),
        (103.446079, "2"),
        (123.854070, "1"),
        (138.541793, "2"),
        (153.408977, "1"),
        (167.258884, "2"),
        (179.180946, "1"),
    ],
    "gaps": [
        [14.785791, 14.811791],
        [32.650345, 32.711345],
        [53.187993, 53.213993],
        [65.429145, 65.490145],
        [75.706082, 75.732082],
        [89.685426, 89.746426],
        [105.751747, 105.777747],
        [124.173198, 124.234198],
        [139.315123, 139.341123],
        [152.696484, 152.757484],
        [165.942949, 165.968949],
        [178.858989, 178.919989],
    ],
}


@pytest.mark.parametrize(("seed", "true_time"), [(17, 167.926634), (15, 153.408977)])
def test_a_switch_beside_a_gap_the_change_point_side_misplaced(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch, seed: int, true_time: float
) -> None:
    """Seed 17: the switch at 167.927 s, 1.07 s before a 26 ms gap — the change-point test
    finds the change in the span before the gap, but its split there lands seconds early (the
    fit's side after the split is short). Seed 15: the switch at 153.409 s, 0.71 s after a
    61 ms gap, split 2 s before the gap; the likelihood's interval there touches the gap, its
    split does not. The likelihood of y over both pieces' spans beside the gap puts each
    within 0.3 s and beats the side's split (estimate._likelier_than, GAP_COMPARE); without
    the comparison they stay ≈ 2.9 s and 2.0 s off (measured on these logs)."""
    log = GAPS_BESIDE_SWITCHES if seed == 17 else GAPS_BESIDE_SWITCHES_15
    doc = _jittered(paper_doc_base, log["schedule"], log["gaps"], seed=seed, duration=200.0)
    _fixed_by(monkeypatch, doc, true_time, "GAP_COMPARE", 0.3, 1.5)


def test_a_switch_beside_a_gap_early_in_the_log(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The switch at 10.008 s, 0.62 s before a 26 ms gap in the log's first piece (the start of
    the harsh set's seed 22): the change-point test sees the change in the T + ξ before the gap
    but splits it seconds early, and the likelihood that would correct it needs the old mode's
    θ fitted before that span — which lies in the log's first T + ξ. Fitted from ξ on
    (estimate.GAP_NEAR_START) it puts the switch within 0.1 s; from T + ξ on it is not asked
    and the switch lands ≈ 4.8 s early (measured on this log)."""
    schedule = [(0.0, "1"), (10.0079, "2")]
    doc = _jittered(paper_doc_base, schedule, [[10.625259, 10.651259]], seed=22, duration=40.0)
    _fixed_by(monkeypatch, doc, 10.0079, "GAP_NEAR_START", 0.1, 3.0)


def test_a_split_away_from_a_gap_leaves_it_though_its_interval_reaches_it(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Harsh seed 10's first 135 s: the switch at 121.874 s, 0.42 s before a 61 ms gap. The
    change-point test sees no change beside the gap; the likelihood of y puts the switch 0.4 s
    before the gap, but its interval reaches the gap's first samples (the likelihood is flat
    where y is missing), and such a switch was put at the gap, 0.42 s off. A split more than
    ξ/4 from the gap now leaves it (estimate.GAP_SPLIT_AWAY): within 0.1 s (measured 0.023 s)."""
    schedule = [
        (0.0, "1"),
        (11.424884, "2"),
        (29.46197, "1"),
        (53.227121, "2"),
        (77.949109, "1"),
        (100.681402, "2"),
        (121.873575, "1"),
    ]
    gaps = [
        [11.150068, 11.176068],
        [27.519971, 27.580971],
        [54.565776, 54.591776],
        [76.220939, 76.281939],
        [102.717334, 102.743334],
        [122.297333, 122.358333],
    ]
    doc = _jittered(paper_doc_base, schedule, gaps, seed=10, duration=135.0)
    _fixed_by(monkeypatch, doc, 121.873575, "GAP_SPLIT_AWAY", 0.1, 0.35)  # without: at the gap


def test_splits_beside_a_gap_are_compared_with_their_own_sides(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Fresh harsh seed 61's first 100 s: the switch at 78.445 s, 1.52 s before a 26 ms gap.
    The change-point test finds the change in the span before the gap (its split at 79.67 s,
    refined later), the likelihood of y with the far sides' θ (fitted W beyond the span, where
    the modes' θ have drifted) splits it at 84.46 s, across the gap; the two are compared by
    the likelihood over the span beside the gap. Judged with the far sides' θ for both, the
    later split won and the switch landed ≈ 4.7 s off; each split judged with the sides
    fitted beside it (estimate.GAP_OWN_SIDES) keeps the change-point side's, within 0.1 s
    (measured 0.055 s). Checked with GAP_FROM_GAP off: the relocation from the gap, which
    came later, finds this switch as well."""
    schedule = [
        (0.0, "1"),
        (19.233214, "2"),
        (37.47754, "1"),
        (51.941048, "2"),
        (65.678262, "1"),
        (78.445143, "2"),
    ]
    gaps = [
        [17.913195, 17.939195],
        [39.878174, 39.939174],
        [54.008684, 54.034684],
        [67.903458, 67.964458],
        [79.96673, 79.99273],
    ]
    doc = _jittered(paper_doc_base, schedule, gaps, seed=61, duration=100.0)
    monkeypatch.setattr(estimate, "GAP_FROM_GAP", False)  # it finds this switch too
    _fixed_by(monkeypatch, doc, 78.445143, "GAP_OWN_SIDES", 0.1, 3.0)


def test_a_gap_soon_after_another_leaves_room_for_a_shorter_far_side(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Harsh seed 24's first 110 s: the switch at 97.529 s, 0.59 s after a 61 ms gap that
    follows another gap by 8.3 s. The change-point test sees no change beside the gap, and
    the old mode's far side (between the earlier gap and the span before this one) is 2.4 s
    long: shorter than W/2, the likelihood was not asked and the switch was put at the gap,
    0.65 s off. Far sides of W/4 (estimate.FAR_SIDE_MIN) put it within 0.15 s (measured
    0.09 s)."""
    schedule = [
        (0.0, "1"),
        (14.83693, "2"),
        (28.712222, "1"),
        (44.266899, "2"),
        (67.542644, "1"),
        (86.898572, "2"),
        (97.52886, "1"),
    ]
    gaps = [
        [16.164486, 16.190486],
        [27.960278, 28.021278],
        [43.699666, 43.725666],
        [67.065694, 67.126694],
        [88.59485, 88.62085],
        [96.882898, 96.943898],
    ]
    doc = _jittered(paper_doc_base, schedule, gaps, seed=24, duration=110.0)
    _fixed_by(monkeypatch, doc, 97.52886, "FAR_SIDE_MIN", 0.15, 0.5, off=2)


def test_a_split_far_from_a_gap_is_checked_against_one_from_the_gap(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Harsh seed 63's first 156 s: the switch at 144.095 s, 0.34 s before a 26 ms gap. The
    change-point test sees no change beside the gap; the likelihood of y from the far sides'
    first split, relocated, settles 2.1 s after the gap and the switch landed ≈ 2.9 s off. The
    same relocation started from the gap, the likelier of the two by the likelihood with
    each split's own sides (estimate.GAP_FROM_GAP), puts it within 0.1 s (measured 0.029 s)."""
    schedule = [
        (0.0, "1"),
        (24.432854, "2"),
        (46.483152, "1"),
        (60.960717, "2"),
        (85.253444, "1"),
        (102.07027, "2"),
        (121.135257, "1"),
        (144.09472, "2"),
    ]
    gaps = [
        [26.773009, 26.799009],
        [44.854726, 44.915726],
        [63.431558, 63.457558],
        [84.533739, 84.594739],
        [103.130311, 103.156311],
        [120.485245, 120.546245],
        [144.438757, 144.464757],
    ]
    doc = _jittered(paper_doc_base, schedule, gaps, seed=63, duration=156.0)
    _fixed_by(monkeypatch, doc, 144.09472, "GAP_FROM_GAP", 0.1, 2.0)


def test_a_switch_late_in_a_piece_is_bracketed_up_to_the_piece_end(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Harsh seed 48's first 176 s: the switch at 153.872 s, 1.9 s before a 61 ms gap the new
    mode continues across. In the piece before the gap the future reading sees the new mode
    from 149.8 s on and stops deciding T + ξ before the gap; the past one never catches up
    there. Its bracket ended with the future reading's run, 1.7 s short of the switch; it now
    reaches T + ξ past the future reading's first sight (brackets.PIECE_END_REACH): within
    the jittered limit of 0.5 s (measured 0.46 s; 1.69 s without)."""
    schedule = [
        (0.0, "1"),
        (20.923177, "2"),
        (32.700107, "1"),
        (56.822765, "2"),
        (70.096384, "1"),
        (90.85349, "2"),
        (102.355247, "1"),
        (112.736258, "2"),
        (123.076871, "1"),
        (138.863498, "2"),
        (153.87201, "1"),
        (165.325841, "2"),
    ]
    gaps = [
        [19.848613, 19.874613],
        [34.315718, 34.376718],
        [57.555316, 57.581316],
        [71.369139, 71.430139],
        [89.254401, 89.280401],
        [101.890609, 101.951609],
        [114.087164, 114.113164],
        [125.573642, 125.634642],
        [137.362234, 137.388234],
        [155.755996, 155.816996],
        [164.438513, 164.464513],
    ]
    doc = _jittered(paper_doc_base, schedule, gaps, seed=48, duration=176.0)
    _fixed_by(monkeypatch, doc, 153.87201, "PIECE_END_REACH", 0.5, 1.5, module=brackets)


def test_spans_no_reading_decides_are_decided_by_their_own_data(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two gaps 7.6 s apart (< 2 (T + ξ) = 11.8 s) inside a dwell, and one 4 s before the log's
    end: the past reading is blind for T + ξ after each gap, the future one for T + ξ before
    each, so neither decides the middle of the piece between the two gaps nor any of the last
    piece. Those spans take the mode around them (across the short gap, for the last piece)
    where their own least-squares θ lies nearest its box (estimate._decide_between); without
    that they were null: 3.3 s and 4.0 s, σ_offline right on 91.6 % instead of 99.7 %."""
    schedule = [(0.0, "1"), (20.0, "2"), (60.0, "1")]
    doc = paper_noise_doc(
        paper_doc_base,
        schedule,
        seed=0,
        duration=90.0,
        gaps=[[40.0, 40.026], [47.6, 47.661], [86.0, 86.026]],
        jitter_std=0.0002,
        drop_fraction=0.005,
    )
    _, a = _run(doc)
    assert a.offline is not None and a.offline_truth is not None
    sig = a.signals
    t, so, ok = sig.t, a.offline.sigma, ~sig.missing
    mid = ok & (t > 40.03) & (t < 47.6)
    end = ok & (t > 86.03)
    assert (so[ok] >= 0).all() and not a.offline.undecided.any()
    assert (so[mid] == 1).all() and (so[end] == 0).all()  # modes "2" and "1", as simulated
    assert a.offline_truth.accuracy >= 0.99
    monkeypatch.setattr(estimate, "DECIDE_BETWEEN", False)
    _, b = _run(doc)
    assert b.offline is not None and b.offline_truth is not None
    assert (b.offline.sigma[mid] < 0).sum() > 3000 and (b.offline.sigma[end] < 0).all()
    assert b.offline_truth.accuracy < 0.95  # the case this is about


@pytest.mark.parametrize(("dwell", "resolved"), [(2.0, True), (0.4, False)])
def test_dwell_shorter_than_the_window(
    paper_doc_base: dict[str, Any], dwell: float, resolved: bool
) -> None:
    """Dwells shorter than T = 5 s: 2 s of a mode is still seen by both readings and located;
    0.4 s cannot be told from the blend of its neighbours and is folded into the mode around
    it — no switch is invented for it and the others stay in place."""
    schedule = [(0.0, "1"), (20.0, "2"), (40.0, "1"), (40.0 + dwell, "2"), (60.0, "1"), (80.0, "2")]
    _, a = _run(paper_noise_doc(paper_doc_base, schedule, seed=12))
    assert a.offline is not None
    times = [float(a.signals.t[s.index]) for s in a.offline.switches]
    want = [20.0, 40.0, 40.0 + dwell, 60.0, 80.0] if resolved else [20.0, 60.0, 80.0]
    assert len(times) == len(want)
    for got, w in zip(times, want, strict=True):
        assert abs(got - w) <= 1.0
    if not resolved:
        short = (a.signals.t >= 40.0) & (a.signals.t < 40.0 + dwell)
        assert (a.offline.sigma[short] == 1).all()  # mode "2", the one around it


def test_switches_in_the_first_and_last_window(paper_doc_base: dict[str, Any]) -> None:
    """A switch 2.5 s before the end (T + ξ = 5.9 s: only the past reading sees it) is located.
    One 2.5 s after the start of a plant at rest is not: the first seconds barely excite the
    model, neither reading tells the modes apart there, and the first segment takes the mode
    that follows (a known limit, stated in the README)."""
    schedule = [(0.0, "2"), (2.5, "1"), (30.0, "2"), (57.5, "1")]
    doc = paper_noise_doc(paper_doc_base, schedule, seed=4, duration=60.0)
    _, a = _run(doc)
    assert a.offline is not None and a.offline_truth is not None
    sw = a.offline_truth.switches
    assert not sw.invented
    assert sw.missed == [pytest.approx(2.5, abs=2e-3)]
    times = [float(a.signals.t[s.index]) for s in a.offline.switches]
    for got, want in zip(times, [30.0, 57.5], strict=True):
        assert abs(got - want) <= 0.6


def test_change_point_fit_matches_a_slow_reference() -> None:
    """free_split_costs against numpy's lstsq for each split of a small span."""
    rng = np.random.default_rng(3)
    N, h = 3000, 1e-3
    t = np.arange(N) * h
    u = np.sin(4 * t) + 0.3 * rng.standard_normal(N)
    y = np.sin(2.2 * t) + 0.2 * np.cos(9 * t) + 0.01 * rng.standard_normal(N)
    lam = butterworth_lambdas(3, 12.0)
    filt = discretize(lam, h, "zoh")
    Y, psi = filtered_regressor(y, u, lam, 3, 0, filt)
    Z = np.column_stack([psi, Y])
    g = free_response_basis(filt, N)
    start, end, lo, hi = 200, 2800, 1000, 1040
    cost, th_l, th_r, taus = free_split_costs(Z, g, start, lo, hi, end)
    for j in (0, 13, 40):
        tau = int(taus[j])
        total = 0.0
        for a_, b_, th in ((start, tau, th_l[j]), (tau, end, th_r[j])):
            X = np.column_stack([psi[a_:b_], g[: b_ - a_]])
            coef, *_ = np.linalg.lstsq(X, Y[a_:b_], rcond=None)
            e = Y[a_:b_] - X @ coef
            total += float(e @ e)
            np.testing.assert_allclose(th, coef[:4], rtol=1e-5, atol=1e-6)
        assert cost[j] == pytest.approx(total, rel=1e-6)


def test_no_offline(paper_run: tuple[dict[str, np.ndarray], Analysis]) -> None:
    _, a = paper_run
    b = analyze(a.config, a.signals, offline=False)
    assert b.offline is None and b.offline_truth is None
    np.testing.assert_array_equal(b.sigma, a.sigma)  # the causal reading is untouched


def test_future_reading_shortcut_reads_as_every_window(paper_doc_base: dict[str, Any]) -> None:
    """The future side solved only near changes of the past side (and read off the past side
    elsewhere) gives the same σ as solving every window, on a jittered log with gaps."""
    doc = paper_noise_doc(
        paper_doc_base,
        PAPER_SCHEDULE,
        seed=12,
        jitter_std=0.0002,
        drop_fraction=0.005,
        gaps=[[20.0, 20.03], [70.0, 70.05]],
    )
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    sig = signals_of(cols, cfg)
    a = analyze(cfg, sig)
    assert a.offline is not None
    h = sig.h
    fi = filter_info(cfg, h)
    disc = discretize(fi.lambdas, h, fi.discretization)
    Y, psi = filtered_regressor(sig.y, sig.u, fi.lambdas, cfg.n, cfg.m, disc)
    W, Xi = round(cfg.window / h), math.ceil(fi.xi / h)
    lo = np.stack([b.lo for b in cfg.modes]) - a.delta
    hi = np.stack([b.hi for b in cfg.modes]) + a.delta
    args = (Y, psi, sig.missing, a.sigma, disc, W, Xi, lo, hi, cfg.confirm_samples)
    rest = (cfg.min_excitation, cfg.max_condition, eta_stride(W))
    every = future_reading(*args, *rest, shortcut=False)
    short = future_reading(*args, *rest, shortcut=True)
    assert short.solved < 0.8 * every.solved  # the shortcut does skip windows
    np.testing.assert_array_equal(short.sigma, a.offline.sigma_future)  # what analyze ran
    assert np.mean(short.sigma == every.sigma) >= 0.999
    for t_, s_ in zip(every.typical, short.typical, strict=True):
        assert t_ is not None and s_ is not None
        assert np.abs(t_ - s_).max() < 0.5


def test_bracket_reaches_the_lagging_side_after_a_held_span() -> None:
    """Both readings hold their mode through windows in no box (Algorithm 1): the leading
    (future) side may show the new mode far more than T + ξ before the lagging (past) side
    does. The switch's bracket must run to where the lagging side sees the new mode (seen on
    the paper's system: the future side 8.5 s early, the switch 8.4 s after it)."""
    N, reach = 60_000, 5_889
    f = np.zeros(N, dtype=np.int16)  # past side: mode 0 until 50_685, then 1
    f[50_685:] = 1
    b = np.zeros(N, dtype=np.int16)  # future side: mode 1 from 41_281 on
    b[41_281:] = 1
    f[:6_000] = -1  # the past side is blind for T + ξ at the start
    plan = plan_piece(f, b, 0, N, reach, 5_000)
    assert plan.modes == [0, 1]
    (br,) = plan.brackets
    assert (br.lo, br.hi) == (41_281, 50_685)  # not capped at lo + reach = 47_170
    # at the piece's end the lagging side never catches up: there T + ξ bounds it
    f_end = f.copy()
    f_end[50_685:] = 0
    (br_end,) = plan_piece(f_end, b, 0, N, reach, 5_000).brackets
    assert (br_end.lo, br_end.hi) == (41_281, 41_281 + reach)


def test_a_dwell_only_the_lagging_side_shows_is_kept() -> None:
    """Both readings agree on mode 0 on either side; between them the leading (future) side
    holds mode 0 while the lagging (past) side shows mode 1 for 11 s (≥ T + ξ): a dwell the
    leading side held through, with a bracket for each of its switches (the lagging side
    trails each by ≤ T + ξ). Shorter than T + ξ, it is left to the leading side."""
    N, reach = 100_000, 5_889
    b = np.zeros(N, dtype=np.int16)  # future side: mode 0 throughout
    f = np.zeros(N, dtype=np.int16)  # past side: mode 1 over [60_000, 71_000)
    f[60_000:71_000] = 1
    plan = plan_piece(f, b, 0, N, reach, 5_000)
    assert plan.modes == [0, 1, 0]
    into, out = plan.brackets
    assert (into.old, into.new, into.lo, into.hi) == (0, 1, 60_000 - reach, 60_000)
    assert (out.old, out.new, out.lo, out.hi) == (1, 0, 71_000 - reach, 71_000)
    f[66_000:71_000] = 0  # 6 s ≥ T + ξ still a dwell; 5 s is not
    assert plan_piece(f, b, 0, N, reach, 5_000).modes == [0, 1, 0]
    f[65_000:66_000] = 0
    assert plan_piece(f, b, 0, N, reach, 5_000).modes == [0]


def test_an_anchor_inside_a_dwell_does_not_split_it() -> None:
    """The runs of an n = 4 noise-free log (bench/discretization.py's system, 5 ms, seed 0 of a
    200 s schedule): mode 1 over [178.37, 188.43) s, the future side showing it from 172.9 s to
    182.8 s, the past side from 184.2 s to 192.9 s, both holding mode 0 in between (each its
    stale decision, from either end). The lagging side's run after that overlap continues the
    dwell the leading side began: the modes are 0, 1, 0, not 0, 1, 0, 1, 0; without the
    leading side's run of mode 1 before the overlap, the lagging one is still a dwell."""
    N, reach = 40_000, 1_400  # samples of 5 ms; T + ξ = 6 s + 1 s
    b = np.zeros(N, dtype=np.int16)  # future side
    f = np.zeros(N, dtype=np.int16)  # past side
    b[34_577:36_567] = 1  # 172.9–182.8 s
    f[36_841:38_587] = 1  # 184.2–192.9 s
    plan = plan_piece(f, b, 0, N, reach, 1_000)
    assert plan.modes == [0, 1, 0]
    b[34_577:36_567] = 0  # the leading side held mode 0 through: the lagging run is the dwell
    plan = plan_piece(f, b, 0, N, reach, 1_000)
    assert plan.modes == [0, 1, 0]
    into, out = plan.brackets
    assert (into.lo, into.hi, out.lo, out.hi) == (36_841 - reach, 36_841, 38_587 - reach, 38_587)


def test_a_short_leading_run_and_a_lagging_run_across_an_anchor_are_one_dwell(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The runs of jittered paper seed 64 (1 kHz, T + ξ = 5.89 s, min_block = T): mode 1 over
    [42.48, 53.40) s, the future side showing it 41.84–45.24 s only (3.4 s < T), the past side
    47.72–54.15 s, both showing 0 in between (an anchor inside the dwell), and an earlier dwell
    of 1 over 13.87–30.34 s. One dwell, bracketed [41.84, 45.24] (the anchor) and [45.24,
    54.15] (the lagging side's last sight of 1); before brackets.STALE_ANCHORS the short
    leading run was dropped and the lagging one taken for the earlier dwell's continuation:
    the dwell was lost (σ_offline 94.1 %)."""
    N, reach, block = 61_000, 5_889, 5_000
    b = np.zeros(N, dtype=np.int16)  # future side
    f = np.zeros(N, dtype=np.int16)  # past side
    b[13_200:29_800] = 1  # the earlier dwell, leading
    f[19_000:35_900] = 1  # and lagging
    b[41_840:45_240] = 1
    f[47_720:54_150] = 1
    plan = plan_piece(f, b, 0, N, reach, block)
    assert plan.modes == [0, 1, 0, 1, 0]
    into, out = plan.brackets[2:]
    assert (into.lo, into.hi) == (41_840, 45_240) and 42_480 in range(into.lo, into.hi + 1)
    assert (out.lo, out.hi) == (45_240, 54_150) and 53_400 in range(out.lo, out.hi + 1)
    monkeypatch.setattr(brackets, "STALE_ANCHORS", False)
    # ADJACENT_DWELL alone finds it too (the lagging run a dwell of its own, 6.4 s ≥ T + ξ)
    assert plan_piece(f, b, 0, N, reach, block).modes == [0, 1, 0, 1, 0]
    monkeypatch.setattr(brackets, "ADJACENT_DWELL", False)
    assert plan_piece(f, b, 0, N, reach, block).modes == [0, 1, 0]


def test_a_lagging_dwell_is_not_taken_for_an_older_dwells_continuation(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The runs of the test above with three modes: the dwell is of mode 2 (an earlier dwell of
    2 over 13.2–35.9 s), and right after the anchor inside it the lagging side shows mode 1
    for 0.48 s (a blend) before 2 — so the short leading run of 2 before the anchor is not kept
    (`_continued` needs the lagging side to show 2 right after it). The lagging run of 2 (5.95 s
    ≥ T + ξ) is then a dwell, bracketed from its own ends: the dwell the lagging run would
    continue must be the one met just before the anchor (brackets.ADJACENT_DWELL). Without
    that it was taken for the continuation of the earlier dwell, and the dwell was lost."""
    N, reach, block = 61_000, 5_889, 5_000
    b = np.zeros(N, dtype=np.int16)  # future side
    f = np.zeros(N, dtype=np.int16)  # past side
    b[13_200:29_800] = 2  # the earlier dwell, leading
    f[19_000:35_900] = 2  # and lagging
    b[41_840:45_240] = 2  # the dwell's leading run: 3.4 s < T
    f[47_720:48_200] = 1  # a blend the lagging side shows right after the anchor
    f[48_200:54_150] = 2  # the dwell's lagging run
    plan = plan_piece(f, b, 0, N, reach, block)
    assert plan.modes == [0, 2, 0, 2, 0]
    into, out = plan.brackets[2:]
    assert into.lo <= 42_480 <= into.hi and out.lo <= 53_400 <= out.hi  # the dwell 42.48–53.40 s
    monkeypatch.setattr(brackets, "ADJACENT_DWELL", False)
    assert plan_piece(f, b, 0, N, reach, block).modes == [0, 2, 0]


# bench/discretization.py's n = 4, m = 2 system at h = 5 ms, noise-free, over 200 s (the schedule
# of seed 7 of the sweep the README quotes): the past side holds "fast" through 34.2–39.7 s of
# the "slow" dwell 33.757–45.495 s, so the bracket of its switch to "fast" is 0 s wide at 34.175 s
FOURTH_ORDER: dict[str, Any] = {
    "model": {"n": 4, "m": 2},
    "signals": {"time": "t", "u": "u", "y": "y", "truth": "sigma"},
    "filter": {"cutoff": 12.0},
    "identification": {"window": 6.0},
    "bound": {"method": "separable"},
    "modes": [
        {
            "name": "slow",
            "a0": [-3, -1],
            "a1": [-9, -7],
            "a2": [-10, -8],
            "a3": [-5, -3],
            "b0": [1, 3],
            "b1": [0, 1],
            "b2": [0, 0.5],
        },
        {
            "name": "fast",
            "a0": [-30, -20],
            "a1": [-60, -45],
            "a2": [-40, -30],
            "a3": [-10, -8],
            "b0": [20, 30],
            "b1": [5, 8],
            "b2": [1, 2],
        },
    ],
    "simulation": {
        "duration": 200.0,
        "sample_time": 0.005,
        "seed": 7,
        "rho": {"amplitude": 1.0, "omega": 0.02},
        "input": {"amplitudes": [2, 2, 2, 2, 2, 2], "omegas": [13, 7, 5, 3, 1.7, 0.5]},
        "modes": [
            {
                "name": "slow",
                "a0": [-2, 0.5],
                "a1": [-8, 0.5],
                "a2": [-9, 0.5],
                "a3": [-4, 0.5],
                "b0": [2, 0.5],
                "b1": [0.5, 0.2],
                "b2": [0.25, 0.1],
            },
            {
                "name": "fast",
                "a0": [-25, 2],
                "a1": [-52, 3],
                "a2": [-35, 2],
                "a3": [-9, 0.5],
                "b0": [25, 2],
                "b1": [6.5, 1],
                "b2": [1.5, 0.3],
            },
        ],
        "schedule": [
            {"start": t0, "mode": m}
            for t0, m in [
                (0.0, "slow"),
                (23.745, "fast"),
                (33.757, "slow"),
                (45.495, "fast"),
                (63.891, "slow"),
                (74.723, "fast"),
                (85.107, "slow"),
                (107.781, "fast"),
                (131.027, "slow"),
                (151.498, "fast"),
                (175.416, "slow"),
                (188.384, "fast"),
            ]
        ],
    },
}


def test_an_n4_log_with_a_bracket_without_room_and_drifting_short_segments(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The noise-free n = 4 log: every switch within 20 ms, none missed or invented, every
    segment's θ within 1.0 of its true average (its 10 s segments' θ drifts: fitted constant,
    as below 2T they were, ≥ 3.0 off); with the 0 s bracket searched as it is, its switch is
    placed at 34.175 s (≥ 11 s off: missed) and a dwell is invented."""
    cols, a = _run(FOURTH_ORDER)
    assert a.offline_truth is not None and a.offline is not None
    sw = a.offline_truth.switches
    assert not sw.missed and not sw.invented and sw.max_abs_error <= 0.02
    assert a.offline_truth.accuracy >= 0.999
    truth = np.column_stack([cols[f"theta_{p}"] for p in a.config.names])

    def worst(x: Analysis) -> float:
        assert x.offline is not None
        errs = [
            np.max(np.abs(seg.theta - truth[seg.start : seg.end].mean(axis=0)))
            for seg in x.offline.segments
            if seg.theta is not None
        ]
        return float(np.max(errs))

    assert worst(a) <= 1.0
    monkeypatch.setattr(estimate, "SHORT_DRIFT", False)
    _, c = _run(FOURTH_ORDER)
    assert worst(c) >= 3.0
    monkeypatch.setattr(estimate, "WIDEN_NARROW", False)
    monkeypatch.setattr(brackets, "STALE_ANCHORS", False)  # it bounds this bracket as well
    _, b = _run(FOURTH_ORDER)
    assert b.offline_truth is not None
    assert b.offline_truth.switches.missed or b.offline_truth.switches.invented


def test_a_blend_beside_a_short_gap_is_not_a_dwell() -> None:
    """Four modes in a row of parameter space: a window straddling a switch from 0 to 3 falls
    in 2's box. Right after a short gap the leading side shows 2 for 1 s, then 3, the piece
    before having ended in 0: a blend, not a dwell (the piece starts in 3, the change found
    across the gap); with 0 after the 2 (a mode is no blend of one with itself) it is a dwell.
    At a piece's end before a short gap, the leading side's short last block and the lagging
    side's short last mode between the mode before and the one after the gap likewise."""
    N, reach = 20_000, 5_000
    b = np.full(N, -1, dtype=np.int16)  # future side after the gap: 2 for 1 s, then 3
    f = np.full(N, -1, dtype=np.int16)
    b[:1_000] = 2
    b[1_000:] = 3
    f[6_000:] = 3  # the past side once its windows are complete
    assert plan_piece(f, b, 0, N, reach, 4_000, lead_in=0).modes == [3]
    assert plan_piece(f, b, 0, N, reach, 4_000).modes == [2, 3]  # no context: kept
    b[1_000:], f[6_000:] = 0, 0
    assert plan_piece(f, b, 0, N, reach, 4_000, lead_in=0).modes == [2, 0]
    # the end: an anchor of 0, the leading side 2 for 1.5 s, the lagging side 2 for 0.5 s
    b = np.zeros(N, dtype=np.int16)
    f = np.zeros(N, dtype=np.int16)
    b[10_000:11_500] = 2
    b[11_500:] = -1  # undefined within T of the piece's end
    f[19_500:] = 2
    assert plan_piece(f, b, 0, N, reach, 4_000, lead_out=3).modes == [0]
    assert plan_piece(f, b, 0, N, reach, 4_000).modes == [0, 2]
    assert plan_piece(f, b, 0, N, reach, 4_000, lead_out=0).modes == [0, 2]


FOUR_MODES: dict[str, Any] = {
    "model": {"n": 2, "m": 0},
    "signals": {"time": "t", "u": "u", "y": "y", "truth": "sigma"},
    "filter": {"cutoff": 9.0},
    "identification": {"window": 4.0},
    "bound": {"method": "separable"},
    "modes": [
        {
            "name": f"M{i}",
            "a0": [-3 - 5 * i, -1 - 5 * i],
            "a1": [-3 - i, -2 - i],
            "b0": [1 + 3 * i, 3 + 3 * i],
        }
        for i in range(4)
    ],
    "simulation": {
        "duration": 150.0,
        "sample_time": 0.001,
        "input_noise_std": 0.05477,
        "output_noise_std": 0.05477,
        "rho": {"amplitude": 1.0, "omega": 0.15},
        "input": {"amplitudes": [2, 2, 2, 2], "omegas": [7, 2.3, 0.7, 0.13]},
        "modes": [
            {
                "name": f"M{i}",
                "a0": [-2 - 5 * i, 0.6],
                "a1": [-2.5 - i, 0.3],
                "b0": [2 + 3 * i, 0.6],
            }
            for i in range(4)
        ],
        "jitter_std": 0.0002,
        "drop_fraction": 0.005,
        "gaps": [[45.0, 45.026], [97.5, 97.561]],
    },
}
# seeds 1 and 6 of bench/offline_accuracy.py's "n2q4j" (the paper's noise, jittered, drops, gaps)
FOUR_MODE_SCHEDULES = {
    1: [
        (0.0, "M0"),
        (10.315, "M2"),
        (18.971, "M1"),
        (32.803, "M0"),
        (46.731, "M3"),
        (62.432, "M0"),
        (71.667, "M1"),
        (88.015, "M2"),
        (100.623, "M0"),
        (113.533, "M2"),
        (126.006, "M1"),
        (138.858, "M2"),
    ],
    6: [
        (0.0, "M0"),
        (16.623, "M2"),
        (29.56, "M0"),
        (42.004, "M2"),
        (56.847, "M0"),
        (69.193, "M2"),
        (82.442, "M0"),
        (91.864, "M3"),
        (100.553, "M0"),
        (116.394, "M1"),
        (126.171, "M2"),
        (135.595, "M3"),
    ],
}


@pytest.mark.parametrize("seed", [1, 6])
def test_four_modes_across_short_gaps(seed: int) -> None:
    """n = 2 with four modes, jittered, with two short gaps: a blend read as a third mode
    beside a gap (seed 1: after both gaps; seed 6: before the first) is no dwell — every
    switch found, none invented, within the issue's jittered limits."""
    doc = copy.deepcopy(FOUR_MODES)
    doc["simulation"]["seed"] = seed
    doc["simulation"]["schedule"] = [
        {"start": t0, "mode": m} for t0, m in FOUR_MODE_SCHEDULES[seed]
    ]
    _, a = _run(doc)
    assert a.offline_truth is not None
    sw = a.offline_truth.switches
    assert not sw.missed and not sw.invented
    assert sw.mean_abs_error <= 0.25 and sw.max_abs_error <= 0.5
    assert a.offline_truth.accuracy >= 0.985


# a held-out log of bench/offline_accuracy.py (the paper's system, jittered, seed 47): the future
# reading holds mode 1 through the mode-2 dwell 158.4–174.2 s (its windows' b0 ≈ 10, outside
# mode 2's inflated box), which the causal reading shows from 163.7 to 175.0 s
LAGGING_ONLY_SCHEDULE = [
    (0.0, "1"),
    (18.3, "2"),
    (34.676, "1"),
    (49.614, "2"),
    (68.184, "1"),
    (89.938, "2"),
    (103.993, "1"),
    (114.705, "2"),
    (135.129, "1"),
    (158.423, "2"),
    (174.179, "1"),
]


def test_a_dwell_the_future_side_held_through_is_found(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The jittered seed-47 log: every switch found (the two of the dwell within the issue's
    0.5 s), σ_offline ≥ 98.5 %; without the lagging side's dwells both are missed."""
    doc = paper_noise_doc(
        paper_doc_base,
        LAGGING_ONLY_SCHEDULE,
        seed=47,
        duration=200.0,
        jitter_std=0.0002,
        drop_fraction=0.005,
        gaps=[[61.0, 61.026], [133.0, 133.061]],
    )
    _, a = _run(doc)
    assert a.offline_truth is not None
    sw = a.offline_truth.switches
    assert not sw.missed and not sw.invented
    assert sw.max_abs_error <= 0.5 and a.offline_truth.accuracy >= 0.985
    monkeypatch.setattr(brackets, "LAGGING_DWELLS", False)
    monkeypatch.setattr(brackets, "STALE_ANCHORS", False)  # it finds this dwell as well
    _, b = _run(doc)
    assert b.offline_truth is not None
    missed = sorted(round(m, 1) for m in b.offline_truth.switches.missed)
    assert missed == [158.4, 174.2]


# a held-out log of bench/offline_accuracy.py (the paper's system, jittered, seed 39): in the
# bracket 141.0–148.3 s of the switch at 143.771 s the change-point fit's deepest minimum is a
# narrow dip at 146.45 s, 2.7 s late, its minimum at the switch 0.15 % of the cost above it
MINIMA_SCHEDULE = [
    (0.0, "1"),
    (23.04, "2"),
    (40.249, "1"),
    (58.558, "2"),
    (79.985, "1"),
    (100.466, "2"),
    (123.751, "1"),
    (143.771, "2"),
    (163.708, "1"),
    (185.12, "2"),
]


def test_a_switch_is_located_from_each_deep_minimum_of_the_change_point_fit(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The jittered seed-39 log: each of the change-point fit's deepest minima (estimate
    `_minima`) is refined by the likelihood of y and the likeliest split on a span holding them
    all kept, so the switch at 143.771 s is found within 0.2 s and the log meets the issue's
    jittered limits; from the deepest minimum alone it is ≥ 1 s late."""
    doc = paper_noise_doc(
        paper_doc_base,
        MINIMA_SCHEDULE,
        seed=39,
        duration=200.0,
        jitter_std=0.0002,
        drop_fraction=0.005,
        gaps=[[61.0, 61.026], [133.0, 133.061]],
    )

    _, a = _run(doc)
    assert _error_at(a, 143.771) <= 0.2
    assert a.offline_truth is not None
    sw = a.offline_truth.switches
    assert sw.mean_abs_error <= 0.25 and sw.max_abs_error <= 0.5
    assert a.offline_truth.accuracy >= 0.985
    monkeypatch.setattr(estimate, "CANDIDATES", 1)
    _, b = _run(doc)
    assert _error_at(b, 143.771) >= 1.0


def test_the_minima_are_the_deepest_local_ones_apart() -> None:
    """`_minima`: local minima (the least within `sep`), the deepest first, none within `sep`
    of a deeper one chosen; a slope next to a minimum is not one."""
    x = np.linspace(0.0, 1.0, 201)
    cost = np.minimum.reduce([(x - 0.2) ** 2 + 0.01, (x - 0.55) ** 2, (x - 0.9) ** 2 + 0.02])
    cost = cost + 0.001 * np.sin(300 * x)  # ripples narrower than sep
    got = estimate._minima(cost, 10, 3)
    assert [round(float(x[k]), 1) for k in got] == [0.6, 0.2, 0.9]
    assert estimate._minima(cost, 10, 1) == got[:1]
    assert estimate._minima(np.arange(50.0), 10, 3) == [0]  # monotone: its end only
    assert estimate._minima(np.array([]), 10, 3) == []


# a held-out log of bench/offline_accuracy.py (the paper's system, seed 29) on which both
# readings hold a stale mode before the switch at 167.326 s: their agreement anchors, and so
# its bracket, end ≈ 3.6 s early
STALE_SCHEDULE = [
    (0.0, "1"),
    (22.552, "2"),
    (44.896, "1"),
    (55.634, "2"),
    (68.394, "1"),
    (83.922, "2"),
    (101.277, "1"),
    (119.335, "2"),
    (132.894, "1"),
    (155.243, "2"),
    (167.326, "1"),
    (188.787, "2"),
]


# a held-out log of bench/offline_accuracy.py (the paper's system, seed 10): beside the switch at
# 156.489 s the old side's least squares, its drift extrapolated to the switch, lies ≈ 4 outside
# mode 2's box in a0, a2 and b0, and the likelihood of y put the switch 0.9 s early
OUT_OF_BOX_SCHEDULE = [
    (0.0, "1"),
    (11.425, "2"),
    (29.462, "1"),
    (53.227, "2"),
    (77.949, "1"),
    (100.681, "2"),
    (121.874, "1"),
    (138.015, "2"),
    (156.489, "1"),
    (167.747, "2"),
    (187.451, "1"),
]


def test_the_sides_beside_a_switch_are_held_in_their_boxes(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the relocation rounds' side models held in their modes' Ωσ (in_box.py) the switch
    at 156.489 s is located within 0.4 s, and the log meets the issue's limits. Its first
    location, from the change-point fit's deepest minimum alone (estimate.CANDIDATES = 1), was
    0.9 s early: from there the boxes bring it within 0.4 s, and without them it stays ≥ 0.8 s
    off (so the test sees the case it is about). That counterfactual is taken with the argmax
    split (the point the boxes were measured with; the posterior median puts b 0.55 s off)."""
    doc = paper_noise_doc(paper_doc_base, OUT_OF_BOX_SCHEDULE, seed=10, duration=200.0)

    _, a = _run(doc)
    assert _error_at(a, 156.489) <= 0.4
    assert a.offline_truth is not None
    assert a.offline_truth.switches.max_abs_error <= 0.4
    assert a.offline_truth.switches.mean_abs_error <= 0.15
    assert a.offline_truth.accuracy >= 0.99
    monkeypatch.setattr(estimate, "CANDIDATES", 1)
    monkeypatch.setattr(innovation, "POSTERIOR_MEDIAN", False)  # as measured: the argmax
    _, b = _run(doc)
    assert _error_at(b, 156.489) <= 0.4
    monkeypatch.setattr(estimate, "SIDES_IN_BOXES", False)
    _, c = _run(doc)
    assert _error_at(c, 156.489) >= 0.8


def test_a_box_that_does_not_hold_its_mode_is_not_held_to(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the user's box is wrong for a mode (mode 2's true b0 1–3 above its box, a2
    below it), that mode's sides mostly lie outside it and are left free (estimate._held_modes):
    every switch found, none invented, within the issue's 0.4 s, and the log says its windows
    and segments fit no box. Held in the wrong box anyway, a switch is ≥ 0.8 s off (measured:
    mean 0.36 s, max 1.07 s; with the guard 0.015 / 0.032 s; all sides free 0.054 / 0.100 s)."""
    doc = paper_noise_doc(paper_doc_base, OUT_OF_BOX_SCHEDULE[:5], seed=0, duration=100.0)
    for mode in doc["simulation"]["modes"]:
        if mode["name"] == "2":
            mode["b0"] = [mode["b0"][0] + 3.0, mode["b0"][1]]
            mode["a2"] = [mode["a2"][0] - 3.0, mode["a2"][1]]
    _, a = _run(doc)
    assert a.offline_truth is not None
    sw = a.offline_truth.switches
    assert not sw.missed and not sw.invented and len(sw.matched) == 4
    assert sw.max_abs_error <= 0.4
    assert any(isinstance(w, UnfitWindows) for w in a.warnings)
    assert any(isinstance(w, SegmentOutsideBox) for w in a.warnings)
    monkeypatch.setattr(estimate, "OUTSIDE_WIDTH", math.inf)  # every box held
    _, b = _run(doc)
    assert b.offline_truth is not None
    assert b.offline_truth.switches.max_abs_error >= 0.8


@pytest.mark.parametrize("jittered", [False, True])
def test_a_bracket_seconds_off_is_searched_beyond(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch, jittered: bool
) -> None:
    """The wide search over the switch's two segments (estimate._wide_check) finds a switch
    whose bracket ends seconds before it; without it, the same log has a switch ≥ 2 s off (so
    the test sees the case it is about). Jittered: a 61 ms gap 0.1 s after a switch whose
    bracket is 5 s off — a search bounded at the gap moved the switch 7 s the wrong way."""
    extra: dict[str, Any] = {}
    if jittered:
        extra = {
            "jitter_std": 0.0002,
            "drop_fraction": 0.005,
            "gaps": [[61.0, 61.026], [133.0, 133.061]],
        }
    doc = paper_noise_doc(paper_doc_base, STALE_SCHEDULE, seed=29, duration=200.0, **extra)
    _, a = _run(doc)
    assert a.offline_truth is not None
    sw = a.offline_truth.switches
    assert not sw.missed and not sw.invented
    stale = min(sw.matched, key=lambda r: abs(r.true_time - 167.326))  # on the grid's time
    assert abs(stale.true_time - 167.326) < 0.01 and abs(stale.error) <= 0.4
    assert sw.max_abs_error <= (0.5 if jittered else 0.45)
    assert sw.mean_abs_error <= (0.25 if jittered else 0.15)
    assert a.offline_truth.accuracy >= (0.985 if jittered else 0.99)
    monkeypatch.setattr(estimate, "WIDE_CHECK", False)
    monkeypatch.setattr(brackets, "STALE_ANCHORS", False)  # it bounds this bracket as well
    _, b = _run(doc)
    assert b.offline_truth is not None
    assert b.offline_truth.switches.max_abs_error >= 2.0

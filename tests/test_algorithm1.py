"""Algorithm 1's kernels (modes/kernels.py) against the table-based reference, and its
candidate states as the `Candidate` enum."""

from __future__ import annotations

import numpy as np
import pytest

from slpv_cli.modes.algorithm1 import candidates, classify
from slpv_cli.modes.boxes import membership
from slpv_cli.modes.kernels import box_candidates
from slpv_cli.types import UNDECIDED, Candidate, ModeBox


def test_box_candidates_match_the_membership_reference() -> None:
    rng = np.random.default_rng(3)
    boxes = (
        ModeBox("a", np.array([0.0, 0.0]), np.array([1.0, 1.0])),
        ModeBox("b", np.array([0.8, 0.8]), np.array([2.0, 2.0])),  # overlaps a
        ModeBox("c", np.array([-3.0, 2.5]), np.array([-2.0, 3.0])),
    )
    theta = rng.uniform(-3.5, 3.5, size=(4000, 2))
    theta[::97] = np.nan
    valid = np.all(np.isfinite(theta), axis=1) & (rng.uniform(size=4000) > 0.05)
    delta = 0.1
    lo = np.stack([b.lo for b in boxes]) - delta
    hi = np.stack([b.hi for b in boxes]) + delta
    got = box_candidates(theta, lo, hi, valid)
    want = candidates(membership(theta, boxes, delta), valid)
    np.testing.assert_array_equal(got, want)
    # every state occurs, and each is what its name says
    states = set(np.unique(got[got < 0]).tolist())
    assert states == {int(s) for s in Candidate}
    assert np.all(got[~valid] == Candidate.INVALID)
    k = int(np.flatnonzero(got == Candidate.AMBIGUOUS)[0])
    assert np.all((theta[k] >= 0.7) & (theta[k] <= 1.1))


def test_classify_confirms_holds_and_drops() -> None:
    A, N, X = Candidate.AMBIGUOUS, Candidate.NO_BOX, Candidate.INVALID
    cand = np.array([X, 0, 0, A, N, 1, 0, 1, 1, 1, X, 1, 1], dtype=np.int16)
    sigma = classify(cand, confirm=2)
    u = UNDECIDED
    want = [u, u, 0, 0, 0, 0, 0, 0, 1, 1, u, u, 1]
    np.testing.assert_array_equal(sigma, want)
    # with confirm = 1 a single sample decides
    assert classify(cand, confirm=1).tolist()[:3] == [u, 0, 0]


def _accuracy_whole(sigma, truth, t, settle):  # type: ignore[no-untyped-def]
    """The whole-log masks, as `accuracy` was computed before it went by blocks."""
    n = sigma.size
    change = np.flatnonzero(truth[1:] != truth[:-1]) + 1
    excluded = np.zeros(n, dtype=bool)
    width = int(np.ceil(settle / (t[1] - t[0])))
    for s in np.concatenate([[0], change]):
        excluded[s : s + width] = True
    ok = sigma == truth
    delays = []
    for k, s in enumerate(change):
        e = np.concatenate([change, [n]])[k + 1]
        hit = np.flatnonzero(ok[s:e])
        delays.append(float(t[s + hit[0]] - t[s]) if hit.size else None)
    return float(ok[~excluded].mean()), float(ok.mean()), float(excluded.mean()), delays


@pytest.mark.parametrize("block", [5, 64, 1 << 20])
def test_accuracy_by_blocks_is_the_whole_log_count(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli.modes import algorithm1

    monkeypatch.setattr(algorithm1, "ACCURACY_BLOCK", block)
    rng = np.random.default_rng(block)
    for _ in range(20):
        n = int(rng.integers(50, 3000))
        truth = np.repeat(rng.integers(-1, 3, 40), rng.integers(1, 200, 40))[:n]
        truth = np.pad(truth, (0, n - truth.size), mode="edge").astype(np.int16)
        sigma = np.where(rng.random(n) < 0.8, truth, rng.integers(-1, 3, n)).astype(np.int16)
        sigma[rng.integers(0, n, 5)] = -1
        t = 0.5 + 0.01 * np.arange(n)
        settle = float(rng.uniform(0.0, 0.9))
        got = algorithm1.accuracy(sigma, truth, t, settle, ["a", "b", "c"])
        acc, acc_all, excl, delays = _accuracy_whole(sigma, truth, t, settle)
        assert (got.accuracy, got.accuracy_all, got.excluded_fraction) == (acc, acc_all, excl)
        assert [s.delay for s in got.switches] == delays
        assert [s.detected for s in got.switches] == [d is not None for d in delays]

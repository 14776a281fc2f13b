"""Algorithm 1's kernels (modes/kernels.py) against the table-based reference, and its
candidate states as the `Candidate` enum."""

from __future__ import annotations

import numpy as np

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

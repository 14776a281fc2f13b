"""The offline estimate's speed-ups that must not change a bit: the pool's threads (offline/
threads.py) against one thread, with switches both far apart (located ahead, their left end
bounded) and closer than the bound (located in turn); numpy's LAPACK gufuncs called directly
(offline/lapack.py) against np.linalg; the FFT length against scipy's; the future windows'
kernel, which stops at a block's last solved start, against solving every window."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from conftest import excited_uy, make_config, paper_noise_doc, signals_of, sim_columns

from slpv_cli.filter_design import butterworth_lambdas
from slpv_cli.ident.svf import discretize, filtered_regressor
from slpv_cli.offline import lapack
from slpv_cli.offline.estimate import Offline
from slpv_cli.offline.future import future_windows
from slpv_cli.offline.locate import fast_len
from slpv_cli.offline.threads import ENV, ordered_map, thread_count
from slpv_cli.pipeline import analyze


def _offline(doc: dict[str, Any]) -> Offline:
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    a = analyze(cfg, signals_of(cols, cfg))
    assert a.offline is not None
    return a.offline


def _bits(off: Offline) -> list[Any]:
    out: list[Any] = [off.sigma.tobytes(), off.sigma_future.tobytes(), off.undecided.tobytes()]
    out += [(s.index, s.lo, s.hi, s.old, s.new, s.method) for s in off.switches]
    for seg in off.segments:
        out.append((seg.mode, seg.start, seg.end, seg.samples))
        out += [None if x is None else x.tobytes() for x in (seg.theta, seg.stderr, seg.slope)]
    return out


def test_two_threads_give_the_bits_of_one(
    paper_doc_base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    # 2 s between two switches: closer than a window plus 2ξ, so the second waits for the first
    schedule = [(0.0, "1"), (18.0, "2"), (36.0, "1"), (38.0, "2"), (56.0, "1"), (74.0, "2")]
    doc = paper_noise_doc(paper_doc_base, schedule, seed=12)
    monkeypatch.setenv(ENV, "1")
    one = _offline(doc)
    monkeypatch.setenv(ENV, "2")
    assert thread_count() == 2
    two = _offline(doc)
    assert len(one.switches) >= 4
    assert _bits(one) == _bits(two)


def test_ordered_map_keeps_the_order(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ENV, "2")
    assert list(ordered_map(lambda x: x * x, range(50))) == [x * x for x in range(50)]
    monkeypatch.setenv(ENV, "1")
    assert list(ordered_map(lambda x: -x, [3, 1, 2])) == [-3, -1, -2]


def test_lapack_gufuncs_give_np_linalg_bits() -> None:
    rng = np.random.default_rng(3)
    for k in (2, 3, 4, 7):
        a = rng.standard_normal((40, k, k))
        spd = a @ np.swapaxes(a, 1, 2) + k * np.eye(k)
        b1 = rng.standard_normal(k)
        b2 = rng.standard_normal((k, 5))
        b3 = rng.standard_normal((40, k, 1))
        ev = np.abs(lapack.eigvals(a))
        assert ev.tobytes() == np.abs(np.linalg.eigvals(a)).astype(np.float64).tobytes()
        assert lapack.cholesky(spd).tobytes() == np.linalg.cholesky(spd).tobytes()
        assert lapack.solve(spd[0], b1).tobytes() == np.linalg.solve(spd[0], b1).tobytes()
        assert lapack.solve(spd[0], b2).tobytes() == np.linalg.solve(spd[0], b2).tobytes()
        assert lapack.solve(spd, b3).tobytes() == np.linalg.solve(spd, b3).tobytes()
    # real eigenvalues (np.linalg returns them as reals): the same absolute values
    tri = np.triu(rng.standard_normal((10, 3, 3)))
    assert np.abs(lapack.eigvals(tri)).tobytes() == np.abs(np.linalg.eigvals(tri)).tobytes()
    with pytest.raises(np.linalg.LinAlgError):
        lapack.solve(np.zeros((3, 3)), np.ones(3))
    with pytest.raises(np.linalg.LinAlgError):
        lapack.cholesky(-np.eye(3)[None])


def test_fast_len_is_scipys() -> None:
    import scipy.fft

    rng = np.random.default_rng(0)
    for n in list(range(0, 3000)) + rng.integers(3000, 10**9, 3000).tolist():
        assert fast_len(int(n)) == scipy.fft.next_fast_len(int(n), real=True), n


@pytest.mark.parametrize("every", [1, 7])
def test_future_windows_solved_sparsely_equal_every_window(every: int) -> None:
    """Solving only some starts (the offline shortcut) gives those starts the bits of solving
    them all: the kernel's sums are anchored at each block's start either way."""
    N, W = 40_000, 900
    h = 1e-3
    u, y = excited_uy(N, 5, h)
    lam = butterworth_lambdas(3, 20.0)
    filt = discretize(lam, h, "zoh")
    Y, psi = filtered_regressor(y, u, lam, 3, 0, filt)
    missing = np.zeros(N, dtype=bool)
    missing[21_000:21_010] = True
    solve = np.zeros(N, dtype=bool)
    for a, b in ((500, 2500), (17_000, 17_400), (30_000, 36_000), (39_000, 39_050)):
        solve[a:b] = True
    full = future_windows(Y, psi, missing, filt, W, 0.0, 1e12, every)
    part = future_windows(Y, psi, missing, filt, W, 0.0, 1e12, every, solve)
    rows = np.flatnonzero(part.valid)
    assert rows.size > 100
    assert (rows * every < N).all() and solve[rows * every].all()
    assert part.theta[rows].tobytes() == full.theta[rows].tobytes()

"""Putting a log on its grid block by block (`signal.blockwise`) gives what one pass gives:
the primitives against numpy itself, and `to_grid` on hostile logs (jitter, gaps, a jump the
grid skips, repeated and non-finite stamps, a held u, labels and states from other topics)
with blocks of a few samples against one block, also with every column in the spill file."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import polars as pl
import pytest

from slpv_cli.errors import LogError
from slpv_cli.signal import blockwise as bw
from slpv_cli.signal import grid
from slpv_cli.spill import Spill
from slpv_cli.types import RawLog, Signals

COLLECTS = [0, 3, 1 << 20]  # radix passes only; gathered late; gathered after the first


@pytest.mark.parametrize("collect", COLLECTS)
@pytest.mark.parametrize("block", [1, 2, 3, 7, 64])
@pytest.mark.parametrize("n", [2, 3, 10, 101, 1000])
def test_step_median_is_numpys(
    block: int, n: int, collect: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bw, "BLOCK", block)
    monkeypatch.setattr(bw, "COLLECT", collect)
    rng = np.random.default_rng(n * 31 + block)
    for steps in (
        rng.exponential(1e-3, n - 1) + 1e-12,  # all distinct
        rng.choice([1e-3, 1e-3 + 1e-15, 2e-3, 5.0], n - 1),  # many ties, nearly equal values
        np.full(n - 1, 0.001),
    ):
        t = np.concatenate([[1e6], 1e6 + np.cumsum(steps)])
        dt = np.diff(t)
        if not (dt > 0).all():
            continue
        assert bw.step_median(t) == float(np.median(dt))
        assert bw.step_max(t) == float(dt.max())
        assert bw.steps_over(t, 1.5e-3).tolist() == np.flatnonzero(dt > 1.5e-3).tolist()


@pytest.mark.parametrize("collect", COLLECTS)
@pytest.mark.parametrize("n", [1, 2, 3, 10, 101, 1000])
def test_median_of_signed_values_by_blocks_is_numpys(
    n: int, collect: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The radix selection on order-keeping keys: negative, zero (±0), tied, nearly equal,
    tiny and huge values, even and odd counts, blocks of uneven size; its last passes made
    or replaced by gathering a prefix's values (COLLECT)."""
    monkeypatch.setattr(bw, "COLLECT", collect)
    rng = np.random.default_rng(n)
    for v in (
        rng.normal(size=n),
        rng.choice([-1e300, -2.0, -2.0 + 4e-16, -0.0, 0.0, 5e-324, 3.0, 1e300], n),
        np.full(n, -7.5),
        -rng.exponential(size=n),
    ):
        cuts = np.sort(rng.integers(0, n + 1, 3))

        def blocks(v: np.ndarray = v, cuts: np.ndarray = cuts) -> Iterator[np.ndarray]:
            return iter(np.split(v, cuts))

        want = float(np.median(v))
        assert bw.median(blocks, n) == want
        ranks = [0, n // 2, n - 1]
        assert bw.order_statistics(blocks, ranks) == np.sort(v)[ranks].tolist()


@pytest.mark.parametrize("block", [1, 5, 64])
def test_interp_hold_lattice_and_steps_are_numpys(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bw, "BLOCK", block)
    rng = np.random.default_rng(block)
    xp = np.cumsum(rng.exponential(0.01, 300))
    fp = rng.standard_normal(300)
    x = np.linspace(xp[0] - 0.5, xp[-1] + 0.5, 997)  # beyond both ends too
    x[100:110] = xp[40:50]  # exactly on stamps
    x.sort()
    sp = Spill(min_bytes=1)  # into the spill file
    np.testing.assert_array_equal(bw.interp(x, xp, fp, sp), np.interp(x, xp, fp))
    idx = np.clip(np.searchsorted(xp, x + 1e-6 * 0.01, side="right") - 1, 0, xp.size - 1)
    np.testing.assert_array_equal(bw.held(fp, xp, x, 0.01, sp), fp[idx])
    ranges = [(0.5, 0, 17), (1e4, 0, 301), (2e4 + 0.25, 0, 3)]
    want = np.concatenate([o + np.arange(a, b, dtype=np.int64) * 0.01 for o, a, b in ranges])
    np.testing.assert_array_equal(bw.lattice(0.01, ranges, sp), want)
    t = np.cumsum(rng.choice([0.0, 0.01, -0.02, 0.01], 400))
    dt = np.diff(t)
    st = bw.stamp_steps(t)
    back = np.flatnonzero(dt < 0)
    assert (st.first_back, st.backs, st.repeats) == (int(back[0]), back.size, int((dt == 0).sum()))
    assert bw.max_abs_diff(x, x[::-1]) == float(np.max(np.abs(x - x[::-1])))


def _hostile(seed: int, messages: bool) -> RawLog:
    """1 kHz-ish stamps with jitter, two short gaps, one gap too long to bridge, repeated and
    non-finite rows; as a message log, u on its own slower stamps and labels on a third topic."""
    rng = np.random.default_rng(seed)
    n = 6000
    t = np.arange(n) * 1e-3 + rng.uniform(-2e-4, 2e-4, n)
    t[3000:] += 0.05  # a short gap
    t[4500:] += 5e3  # longer than the bridge budget: the grid jumps over it
    t = np.sort(t)
    t[1000] = t[999]  # a repeated stamp
    y = np.sin(3 * t) + 0.01 * rng.standard_normal(n)
    y[200] = np.nan
    y[201] = 1e200  # corrupted
    labels = np.where((t // 1.3) % 2 == 0, "1", "2")
    if not messages:
        truth = pl.Series("truth", labels, dtype=pl.Utf8)
        states = np.column_stack([np.sin(t), np.cos(t)])
        return RawLog("h.csv", "csv", t, np.cos(2 * t), y, truth=truth, truth_states=states)
    u_t = np.sort(rng.uniform(t[0], t[-1], 2500))
    truth_t = np.arange(0.0, t[-1], 0.01)
    truth_lab = np.where((truth_t // 1.3) % 2 == 0, "1", "2")
    return RawLog(
        "h.mcap", "mcap", t, np.cos(2 * u_t), y, u_t=u_t,
        truth=pl.Series("truth", truth_lab), truth_t=truth_t,
        truth_states=np.column_stack([np.sin(t)]), states_t=t,
    )  # fmt: skip


def _same(a: Signals, b: Signals) -> None:
    for f in dataclasses.fields(Signals):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f.name)
        elif isinstance(x, pl.Series):
            assert x.dtype == y.dtype and isinstance(x.dtype, pl.Enum)
            assert x.cast(pl.Utf8).to_list() == y.cast(pl.Utf8).to_list(), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("messages", [False, True])
@pytest.mark.parametrize("policy", ["linear", "hold"])
@pytest.mark.parametrize("block", [3, 7, 500])
def test_to_grid_by_blocks_is_one_pass(
    messages: bool, policy: str, block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    raw = _hostile(block, messages)
    whole = grid.to_grid(raw, None, None, policy)
    assert whole.gaps and any("separate segments" in n for n in whole.notes)
    ok = np.isfinite(raw.y) & (np.abs(raw.y) <= grid.HUGE)
    assert whole.raw_median_dt == float(np.median(np.diff(np.unique(raw.t[ok]))))
    monkeypatch.setattr(bw, "BLOCK", block)
    monkeypatch.setattr(grid, "Spill", lambda: Spill(min_bytes=1))
    blocks = grid.to_grid(raw, None, None, policy)
    assert isinstance(blocks.t, np.memmap)
    _same(whole, blocks)


@pytest.mark.parametrize("block", [1, 3, 1000])
def test_backward_time_is_named_the_same_by_blocks(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    t = np.arange(2000) * 1e-3
    t[1500:] -= 0.0105  # a step back at sample 1500
    raw = RawLog("b.csv", "csv", t, np.cos(t), np.sin(t))
    with pytest.raises(LogError) as whole:
        grid.to_grid(raw, None, None)
    monkeypatch.setattr(bw, "BLOCK", block)
    with pytest.raises(LogError) as blocks:
        grid.to_grid(raw, None, None)
    assert "time goes backwards at y sample 1500" in str(whole.value)
    assert str(blocks.value) == str(whole.value)


@pytest.mark.parametrize("block", [3, 64, 1 << 20])
def test_code_counts_by_blocks_are_the_masks_counts(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli.signal import blockwise

    monkeypatch.setattr(blockwise, "BLOCK", block)
    rng = np.random.default_rng(block)
    for n in (0, 1, 5, 1000):
        codes = rng.integers(-3, 5, n).astype(np.int16)  # 4 is no mode of q = 4
        got = blockwise.code_counts(codes, 4)
        want = [int(np.count_nonzero(codes == k)) for k in range(4)]
        assert got.tolist() == [*want, int(np.count_nonzero(codes < 0))]
        if n:  # as np.mean(codes == k), the summary's fractions
            assert [int(c) / n for c in got[:4]] == [float(np.mean(codes == k)) for k in range(4)]


@pytest.mark.parametrize("bad_u", [False, True])
@pytest.mark.parametrize("repeat", [False, True])
def test_u_beside_y_takes_its_checks_only_where_both_kept_every_row(
    bad_u: bool, repeat: bool
) -> None:
    """A CSV's u shares y's stamps: `_clean(..., same=)` stands for u's own checks exactly,
    and where u or the stamps lose a row, u is checked on its own."""
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 500))
    if repeat:
        t[200] = t[199]  # a repeated stamp: y's clean keeps the last row of it
    y, u = rng.normal(size=500), rng.normal(size=500)
    if bad_u:
        u[50] = np.nan
    yc, _ = grid._clean("log", "y", t, y)
    own, own_notes = grid._clean("log", "u", t, u)
    shared, shared_notes = grid._clean("log", "u", t, u, yc)
    assert shared_notes == own_notes
    assert (shared.median_dt, shared.max_dt) == (own.median_dt, own.max_dt)
    assert np.array_equal(shared.t, own.t)
    assert (shared.keep is None) == (own.keep is None)
    if own.keep is not None:
        assert np.array_equal(shared.keep, own.keep)
    assert (own.keep is None) == (not bad_u and not repeat)

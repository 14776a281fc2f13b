"""Log-long arrays in a temporary file (slpv_cli/spill.py) and the stages that read them by
blocks: the analysis with every array spilled (and its pages released after each block) equals
the analysis on the heap to the last bit — θ̂, η, σ̂, the candidates, the observer's x̂, the
offline estimate — on the paper's system at its noise with a gap and two switches; the table
of timeseries.parquet written block by block (block edges at the gap and at a switch) is the
whole table; the box candidates and ‖Ψ‖² by blocks are the whole-log ones."""

from __future__ import annotations

import copy
import dataclasses
import mmap
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from conftest import make_config, signals_of, sim_columns

import slpv_cli.pipeline as pipeline
import slpv_cli.spill as spill_module
from slpv_cli.analysis import Analysis
from slpv_cli.modes.kernels import box_candidates
from slpv_cli.pipeline import analyze
from slpv_cli.report.summary import timeseries, write_timeseries
from slpv_cli.spill import Spill, in_memory, release_all

GAINS = np.array([[30.0, 300.0, 1000.0], [40.0, 500.0, 2000.0]])


@pytest.fixture(scope="module")
def log(paper_doc_base: dict[str, Any]) -> dict[str, Any]:
    doc = copy.deepcopy(paper_doc_base)
    doc.pop("observer", None)
    doc["simulation"] |= {
        "duration": 60.0,
        "output_noise_std": 0.05477,
        "gaps": [[27.0, 27.05]],
        "schedule": [{"start": 0.0, "mode": "1"}, {"start": 19.3, "mode": "2"},
                     {"start": 41.6, "mode": "1"}],
        "seed": 5,
    }  # fmt: skip
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    return {"cfg": cfg, "sig": signals_of(cols, cfg)}


@pytest.fixture(scope="module")
def heap(log: dict[str, Any]) -> Analysis:
    return analyze(log["cfg"], log["sig"], GAINS, spill=in_memory())


@pytest.fixture(scope="module")
def spilled(log: dict[str, Any]) -> tuple[Analysis, Spill]:
    sp = Spill(min_bytes=1)  # every array of the log in the file
    sig = log["sig"]
    sig = dataclasses.replace(sig, t=sp.copy(sig.t), u=sp.copy(sig.u), y=sp.copy(sig.y))
    return analyze(log["cfg"], sig, GAINS, spill=sp), sp


def test_small_arrays_stay_on_the_heap_and_large_ones_go_to_a_nameless_file() -> None:
    sp = Spill(min_bytes=1 << 20)
    small, large = sp.empty(1000), sp.empty((1 << 17, 2), np.float64)
    assert not isinstance(small, np.memmap)
    assert isinstance(large, np.memmap) and large.filename is None  # unlinked at creation
    assert sp.copy(small) is small and sp.copy(large) is large  # spilled already


def test_released_pages_keep_their_values() -> None:
    sp = Spill(min_bytes=1)
    a = sp.empty((300_000, 3), np.int64)
    a[...] = np.arange(a.size).reshape(a.shape)
    view = a[1000:2000, 1]
    release_all()
    assert isinstance(a._mmap, mmap.mmap)
    np.testing.assert_array_equal(a.ravel(), np.arange(a.size))
    np.testing.assert_array_equal(view, np.arange(a.size).reshape(a.shape)[1000:2000, 1])
    a[7, 2] = -1  # written after a release, kept after the next
    release_all()
    assert a[7, 2] == -1


def test_a_block_loop_trims_the_heap_at_most_every_trim_every(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    trims: list[int] = []
    clock = [100.0]
    monkeypatch.setattr(spill_module, "_TRIM", lambda pad: trims.append(pad) or 1)
    monkeypatch.setattr(spill_module, "_clock", lambda: clock[0])
    monkeypatch.setattr(spill_module, "_LAST_TRIM", [-np.inf])
    sp = Spill(min_bytes=1)
    a = sp.empty(1000)
    for _ in range(5):  # blocks within TRIM_EVERY_S of the first: one trim
        sp.release_block()
        clock[0] += spill_module.TRIM_EVERY_S / 10
    assert len(trims) == 1
    clock[0] += spill_module.TRIM_EVERY_S
    sp.release_block()
    assert len(trims) == 2
    sp.release()  # a stage's end: always
    release_all()
    assert len(trims) == 4
    a[:] = 1.0  # the pages still released and kept every time
    sp.release_block()
    assert float(a.sum()) == 1000.0


def test_the_spilled_analysis_is_the_heap_one(
    heap: Analysis, spilled: tuple[Analysis, Spill]
) -> None:
    s, sp = spilled
    assert sp.spilled_bytes > 0 and isinstance(s.ls.theta, np.memmap)
    assert s.offline is not None
    kept = (s.sigma, s.candidate, s.ls.valid, s.signals.missing, s.offline.sigma)
    assert all(isinstance(v, np.memmap) for v in kept)  # the labels and flags too
    assert not isinstance(heap.sigma, np.memmap)
    np.testing.assert_array_equal(s.signals.missing, heap.signals.missing)
    np.testing.assert_array_equal(s.offline.sigma_future, heap.offline.sigma_future)
    np.testing.assert_array_equal(s.offline.undecided, heap.offline.undecided)
    for name in ("theta", "eta1", "eta2", "valid", "complete"):
        np.testing.assert_array_equal(getattr(s.ls, name), getattr(heap.ls, name), err_msg=name)
    np.testing.assert_array_equal(s.sigma, heap.sigma)
    np.testing.assert_array_equal(s.candidate, heap.candidate)
    assert s.x_hat is not None and heap.x_hat is not None
    np.testing.assert_array_equal(s.x_hat, heap.x_hat)
    assert s.delta == heap.delta and s.segments == heap.segments
    assert s.offline is not None and heap.offline is not None
    np.testing.assert_array_equal(s.offline.sigma, heap.offline.sigma)
    assert s.offline.switches == heap.offline.switches
    for a, b in zip(s.offline.segments, heap.offline.segments, strict=True):
        assert (a.mode, a.start, a.end) == (b.mode, b.start, b.end)
        np.testing.assert_array_equal(a.theta, b.theta)
        np.testing.assert_array_equal(a.stderr, b.stderr)


def test_the_offline_labels_made_by_blocks_are_the_whole_log_ones(
    log: dict[str, Any], heap: Analysis, monkeypatch: pytest.MonkeyPatch
) -> None:
    """f, b, σ_offline and the undecided mask made block by block (block edges at the gap and
    around the switches) equal the whole-log ones, spilled or not."""
    from slpv_cli.offline import estimate

    monkeypatch.setattr(estimate, "LABEL_BLOCK", 997)
    for sp in (in_memory(), Spill(min_bytes=1)):
        a = analyze(log["cfg"], log["sig"], None, spill=sp)
        assert a.offline is not None and heap.offline is not None
        np.testing.assert_array_equal(a.offline.sigma, heap.offline.sigma)
        np.testing.assert_array_equal(a.offline.undecided, heap.offline.undecided)
        np.testing.assert_array_equal(a.offline.sigma_future, heap.offline.sigma_future)
        assert a.offline.switches == heap.offline.switches


@pytest.mark.parametrize("block", [7919, 27_000, 19_300, 1 << 18])
def test_timeseries_by_blocks_is_the_whole_table(
    heap: Analysis,
    spilled: tuple[Analysis, Spill],
    tmp_path: Path,
    block: int,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Block edges: a prime size, at the gap (27.0 s) and at the switch (19.3 s), one block."""
    from slpv_cli.report import summary

    monkeypatch.setattr(summary, "RELEASE_ROWS", 3 * block)  # a release every third block
    whole = timeseries(heap)
    path = tmp_path / "ts.parquet"
    calls: list[int] = []
    write_timeseries(str(path), spilled[0], block, after_block=lambda: calls.append(1))
    got = pl.read_parquet(path)
    assert got.schema == whole.schema
    assert got.equals(whole, null_equal=True)
    assert len(calls) == -(-whole.height // block) // 3
    assert timeseries(heap, slice(100, 200)).equals(whole.slice(100, 100), null_equal=True)


def test_candidates_and_largest_norm_by_blocks(
    heap: Analysis, monkeypatch: pytest.MonkeyPatch
) -> None:
    lo = np.stack([b.lo for b in heap.config.modes]) - heap.delta
    hi = np.stack([b.hi for b in heap.config.modes]) + heap.delta
    whole = box_candidates(heap.ls.theta, lo, hi, heap.ls.valid)
    monkeypatch.setattr(pipeline, "EXTREME_BLOCK", 4999)
    ticks: list[tuple[int, int]] = []
    got = pipeline._candidates(heap.ls, lo, hi, lambda d, t: ticks.append((d, t)))
    np.testing.assert_array_equal(got, whole)
    total = -(-whole.size // 4999)
    assert ticks == [(k, total) for k in range(1, total + 1)]
    rng = np.random.default_rng(0)
    psi = rng.normal(size=(12_345, 4))
    where = rng.random(12_345) < 0.8
    for case in range(4):  # plain; a NaN; nothing where; a tie between blocks
        p, w = psi.copy(), where.copy()
        if case == 1:
            p[7000, 2] = np.nan
        if case == 2:
            w[:] = False
        if case == 3:
            p[[100, 9000]] = 10.0
        norms = np.einsum("ij,ij->i", p, p)
        norms[~w] = -np.inf
        for a, b in ((0, p.shape[0]), (0, 4000), (5001, p.shape[0]), (6000, 6001)):
            k, v = pipeline._largest_norm(p, w, (a, b), in_memory())
            assert k == a + int(np.argmax(norms[a:b]))
            np.testing.assert_array_equal(v, np.max(norms[a:b]))


@pytest.mark.parametrize("block", [97, 1000, 1 << 18])
def test_summary_eta_statistics_by_blocks(block: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from slpv_cli.report import summary

    rng = np.random.default_rng(block)
    eta1, eta2 = rng.lognormal(size=(2, 10_001))
    valid = rng.random(10_001) < 0.7
    eta1[[5, 600, 9000]] = np.nan
    eta2[[7, 601]] = np.nan
    monkeypatch.setattr(summary, "TIMESERIES_BLOCK", block)
    monkeypatch.setattr(summary.blockwise, "BLOCK", block)  # the median's selection by blocks
    before = eta1.copy()
    got = summary._eta_stats(eta1, eta2, valid)
    assert got == {
        "eta1_min": float(np.nanmin(eta1[valid])),
        "eta1_median": float(np.nanmedian(eta1[valid])),
        "eta2_max": float(np.nanmax(eta2[valid])),
    }
    np.testing.assert_array_equal(eta1, before)  # the median partitions a copy, not eta1


@pytest.mark.parametrize("shape", [(100_003,), (30_001, 3), (0, 4)])
def test_copy_by_blocks_is_the_array(
    shape: tuple[int, ...], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(spill_module, "COPY_BYTES", 4096)  # many blocks, a ragged last one
    a = np.random.default_rng(1).normal(size=shape)
    out = Spill(min_bytes=1).copy(a)
    assert out.shape == a.shape and out.dtype == a.dtype
    np.testing.assert_array_equal(out, a)
    if a.size:
        assert isinstance(out, np.memmap)

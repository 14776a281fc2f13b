"""The causal reading block by block (ident/causal_blocks.py) against the whole-log
computation: Y, Ψ, the usable windows, θ̂, η1, η2 and σ̂ identical (the same floating-point
operations), whatever the block sizes — blocks of one sample, a prime size, sizes that put
block edges inside a window, at a gap and at a switch — on the paper's system at its noise with
a gap, for a window shorter and one longer than the sums' anchor spacing, and for the zero- and
first-order holds."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from conftest import make_config, signals_of, sim_columns

from slpv_cli.ident.causal_blocks import Algorithm1Blocks, CausalBlocks
from slpv_cli.ident.svf import discretize, filtered_regressor
from slpv_cli.ident.windowed_ls import sliding_count, solve_windows
from slpv_cli.modes.algorithm1 import classify
from slpv_cli.modes.kernels import box_candidates
from slpv_cli.pipeline import filter_info


@pytest.fixture(scope="module")
def log(paper_doc_base: dict[str, Any]) -> dict[str, Any]:
    doc = copy.deepcopy(paper_doc_base)
    doc.pop("observer", None)
    doc["simulation"] |= {
        "duration": 70.0,
        "output_noise_std": 0.05477,
        "gaps": [[31.0, 31.04]],
        "schedule": [{"start": 0.0, "mode": "1"}, {"start": 24.2, "mode": "2"},
                     {"start": 48.7, "mode": "1"}],
        "seed": 11,
    }  # fmt: skip
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    return {"cfg": cfg, "sig": signals_of(cols, cfg)}


def _whole(log: dict[str, Any], window: float, disc: str) -> dict[str, Any]:
    cfg, sig = log["cfg"], log["sig"]
    fi = filter_info(cfg, sig.h)
    filt = discretize(fi.lambdas, sig.h, disc)
    W, Xi = round(window / sig.h), math.ceil(fi.xi / sig.h)
    Y, psi = filtered_regressor(sig.y, sig.u, fi.lambdas, cfg.n, cfg.m, filt)
    N = sig.t.size
    usable = (sliding_count(sig.missing, W + Xi) == 0) & (np.arange(N) >= W + Xi - 1)
    ls = solve_windows(Y, psi, W, usable, cfg.min_excitation, cfg.max_condition)
    lo = np.stack([b.lo for b in cfg.modes]) - 2.0
    hi = np.stack([b.hi for b in cfg.modes]) + 2.0
    cand = box_candidates(ls.theta, lo, hi, ls.valid)
    return {
        "fi": fi, "filt": filt, "W": W, "Xi": Xi, "Y": Y, "psi": psi, "usable": usable, "ls": ls,
        "lo": lo, "hi": hi, "sigma": classify(cand, cfg.confirm_samples),
    }  # fmt: skip


def _blocks(log: dict[str, Any], whole: dict[str, Any], sizes: list[int]) -> dict[str, Any]:
    cfg, sig = log["cfg"], log["sig"]
    cb = CausalBlocks(
        whole["filt"], whole["fi"].lambdas, cfg.n, cfg.m, whole["W"], whole["Xi"],
        cfg.min_excitation, cfg.max_condition,
    )  # fmt: skip
    a1 = Algorithm1Blocks(cfg.confirm_samples)
    parts: dict[str, list[Any]] = {k: [] for k in ("Y", "psi", "usable", "theta", "eta1",
                                                   "eta2", "valid", "sigma")}  # fmt: skip
    N, k, i = sig.t.size, 0, 0
    while k < N:  # loop over blocks, not samples
        L = sizes[i % len(sizes)]
        i += 1
        b = cb.feed(sig.y[k : k + L], sig.u[k : k + L], sig.missing[k : k + L])
        assert b.start == k
        cand = box_candidates(b.ls.theta, whole["lo"], whole["hi"], b.ls.valid)
        for key, val in (("Y", b.Y), ("psi", b.psi), ("usable", b.usable),
                         ("theta", b.ls.theta), ("eta1", b.ls.eta1), ("eta2", b.ls.eta2),
                         ("valid", b.ls.valid), ("sigma", a1.feed(cand))):  # fmt: skip
            parts[key].append(val)
        k += L
    return {key: np.concatenate(v) for key, v in parts.items()}


SIZES = [
    [997],  # prime: edges everywhere, inside windows
    [1, 1, 2, 3, 5000, 1],  # one-sample blocks among others
    [16384],  # the anchor spacing
    [24200, 6800, 40, 100000],  # edges at the switch (24.2 s) and at the gap (31.0 s)
    [10**9],  # the whole log in one block
]


@pytest.mark.parametrize("disc", ["zoh", "foh"])
@pytest.mark.parametrize("window", [5.0, 20.0])  # W below and above the anchor spacing
@pytest.mark.parametrize("sizes", SIZES, ids=["prime", "ones", "anchor", "edges", "whole"])
def test_blocks_equal_the_whole_log(
    log: dict[str, Any], window: float, disc: str, sizes: list[int]
) -> None:
    whole = _whole(log, window, disc)
    got = _blocks(log, whole, sizes)
    np.testing.assert_array_equal(got["Y"], whole["Y"])
    np.testing.assert_array_equal(got["psi"], whole["psi"])
    np.testing.assert_array_equal(got["usable"], whole["usable"])
    ls = whole["ls"]
    np.testing.assert_array_equal(got["valid"], ls.valid)
    np.testing.assert_array_equal(got["theta"], ls.theta)  # NaN where not valid, both
    np.testing.assert_array_equal(got["eta1"], ls.eta1)
    np.testing.assert_array_equal(got["eta2"], ls.eta2)
    np.testing.assert_array_equal(got["sigma"], whole["sigma"])
    # the log exercises what must carry across edges: a gap, decisions (both modes with T = 5 s;
    # 20 s windows mix the modes' drifting θ more, and mode 2 stays unfit at δ = 2)
    decided = set(np.unique(whole["sigma"]).tolist()) - {-1}
    assert not whole["usable"].all() and decided >= ({0, 1} if window == 5.0 else {0})


def test_the_pipeline_is_the_same_whatever_its_block(
    log: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """`analyze` reads the log block by block (causal_blocks.BLOCK_SAMPLES): a prime block of
    7,919 samples gives the same θ̂, σ̂ and offline estimate as the one-block default here."""
    from slpv_cli.ident import causal_blocks
    from slpv_cli.pipeline import analyze

    cfg, sig = log["cfg"], log["sig"]
    one = analyze(cfg, sig)
    monkeypatch.setattr(causal_blocks, "BLOCK_SAMPLES", 7919)
    many = analyze(cfg, sig)
    assert sig.t.size > 8 * 7919
    np.testing.assert_array_equal(many.ls.theta, one.ls.theta)
    np.testing.assert_array_equal(many.sigma, one.sigma)
    assert many.delta == one.delta
    assert one.offline is not None and many.offline is not None
    np.testing.assert_array_equal(many.offline.sigma, one.offline.sigma)
    assert many.offline.switches == one.offline.switches

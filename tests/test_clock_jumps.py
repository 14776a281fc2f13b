"""Clock jumps and long gaps: the grid never allocates across a gap (issue 12). A long gap
splits the log into segments, each analyzed; a clock jumping by more than the log's span is
said so; a clock jumping back by more than the log's span is one clear error."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from test_cli import assert_user_error, invoke

from slpv_cli.errors import LogError
from slpv_cli.signal.grid import BRIDGE_BUDGET, to_grid
from slpv_cli.types import RawLog

JUMP_ROW = 8000  # 8 s into the 20 s log (mode 1 until 10 s, then mode 2)


def _shifted_csv(cli_files: dict[str, Path], tmp_path: Path, shift: float) -> Path:
    df = pl.read_csv(cli_files["csv"])
    t = df["t"].to_numpy().copy()
    t[JUMP_ROW:] += shift
    path = tmp_path / f"jump_{shift:g}.csv"
    df.with_columns(pl.Series("t", t)).write_csv(path, float_precision=9)
    return path


@pytest.fixture(scope="module")
def unjumped(cli_files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("unjumped") / "r"
    res = invoke("analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out)
    assert res.exit_code == 0, res.output
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("shift", [1e6, 1e9])
def test_forward_jump_splits_the_log(
    cli_files: dict[str, Path], tmp_path: Path, unjumped: dict, shift: float
) -> None:
    log = _shifted_csv(cli_files, tmp_path, shift)
    out = tmp_path / "out"
    res = invoke("analyze", log, "--config", cli_files["config"], "--out", out)
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    rows = pl.read_parquet(out / "timeseries.parquet").height
    assert rows <= 20_001, "the grid must not grow across the jump"
    jump = [w for w in summary["warnings"] if "clock jumps forward" in w]
    assert len(jump) == 1 and f"{shift:.6g} s" in jump[0], summary["warnings"]
    gap = summary["log"]["gaps"]
    assert len(gap) == 1 and gap[0]["start"] == pytest.approx(7.999)
    assert gap[0]["end"] == pytest.approx(8.0 + shift)
    # both parts analyzed: a decided segment on each side of the jump, mode 2 after the switch
    segs = summary["segments"]
    assert any(s["end"] <= 8.0 + 1e-6 and s["mode"] == "1" for s in segs), segs
    assert any(s["start"] >= shift and s["mode"] == "2" for s in segs), segs
    # against the truth, row by row: σ̂ right wherever it is decided, but in the T + ξ after
    # the true switch (10 s), as in the same log without the jump
    ts = pl.read_parquet(out / "timeseries.parquet")
    csv = pl.read_csv(log)
    t_ts = ts["t"].to_numpy()
    inside = (t_ts > 7.9995) & (t_ts < 8.0 + shift - 5e-4)
    assert inside.sum() == 1  # one missing point inside the jump; every other is a log row
    on_log = ts.filter(pl.Series(~inside)).with_columns(csv["sigma"])
    np.testing.assert_allclose(on_log["t"].to_numpy(), csv["t"].to_numpy(), rtol=0, atol=1e-6)
    t_orig = np.arange(20_000) * 1e-3
    decided = on_log["sigma_hat"].is_not_null().to_numpy()
    settling = (t_orig >= 10.0) & (t_orig < 10.0 + 5.0 + 0.9)
    right = (on_log["sigma_hat"].cast(pl.Utf8) == on_log["sigma"].cast(pl.Utf8)).to_numpy()
    assert decided[t_orig > 16.0].all() and decided[(t_orig > 6.0) & (t_orig < 7.99)].all()
    assert right[decided & ~settling].mean() >= unjumped["truth"]["accuracy"] - 0.005


def test_backward_jump_beyond_the_span_is_named(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = _shifted_csv(cli_files, tmp_path, -1e6)
    res = invoke("analyze", log, "--config", cli_files["config"], "--out", tmp_path / "out")
    assert_user_error(res, "clock jumps back by", "more than the log's own span", str(log))


def test_small_backward_step_is_the_ordinary_error(
    cli_files: dict[str, Path], tmp_path: Path
) -> None:
    log = _shifted_csv(cli_files, tmp_path, -0.5)
    res = invoke("analyze", log, "--config", cli_files["config"], "--out", tmp_path / "out")
    line = assert_user_error(res, "time goes backwards")
    assert "clock jumps" not in line


def _raw(t: np.ndarray) -> RawLog:
    y = np.sin(t)
    return RawLog(source="mem.csv", fmt="csv", t=t, u=np.cos(t), y=y)


def test_grid_keeps_segment_values_and_marks_the_junction() -> None:
    h = 0.01
    t = np.concatenate([np.arange(500) * h, 1e7 + np.arange(700) * h])
    sig = to_grid(_raw(t), None, None)
    assert sig.t.size == 1201  # 500 + one missing point inside the gap + 700
    assert np.flatnonzero(sig.missing).tolist() == [500]
    assert 4.99 < sig.t[500] < 1e7
    np.testing.assert_allclose(sig.t[:500], t[:500], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sig.t[501:], t[500:], rtol=0, atol=1e-6)
    np.testing.assert_allclose(sig.y[:500], np.sin(t[:500]), atol=1e-12)
    np.testing.assert_allclose(sig.y[501:], np.sin(t[500:]), atol=1e-6)
    assert [(g.start, g.end) for g in sig.gaps] == [(t[499], t[500])]
    assert any("jumps forward" in n for n in sig.notes)


def test_short_gaps_are_bridged_point_by_point() -> None:
    h = 0.01
    t = np.concatenate([np.arange(500) * h, 10.0 + np.arange(700) * h])  # a 5 s gap
    sig = to_grid(_raw(t), None, None)
    np.testing.assert_allclose(np.diff(sig.t), h, rtol=1e-9)
    assert sig.t.size == 1700 and sig.missing.sum() == 500
    assert not any("segments" in n for n in sig.notes)


def test_many_long_gaps_stay_within_the_budget() -> None:
    h = 0.001
    pieces = [k * 1000.0 + np.arange(100) * h for k in range(200)]  # 200 gaps of ~1e6 points
    sig = to_grid(_raw(np.concatenate(pieces)), None, None)
    assert sig.t.size <= 200 * 100 + BRIDGE_BUDGET + 200
    assert len(sig.gaps) == 199
    np.testing.assert_allclose(sig.y[~sig.missing], np.sin(sig.t[~sig.missing]), atol=1e-9)


def test_sample_time_longer_than_the_log() -> None:
    with pytest.raises(LogError, match=r"signals.sample_time = 50 s is longer than"):
        to_grid(_raw(np.arange(1000) * 0.01), 50.0, None)

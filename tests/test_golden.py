"""Golden files: `slpv analyze` on the bundled sample, end to end through the CLI.

Regenerate on purpose only: `make golden` (SLPV_REGEN_GOLDEN=1), then read `git diff tests/golden`.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from slpv_cli.cli import app

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_logs"
GOLDEN = Path(__file__).resolve().parent / "golden"
REGEN = os.environ.get("SLPV_REGEN_GOLDEN") == "1"
VOLATILE = {("log", "path"), ("config",), ("slpv_version",)}
EVERY = 250  # rows of the time series kept in the golden file


def _strip(summary: dict[str, Any]) -> dict[str, Any]:
    out = json.loads(json.dumps(summary))
    for key in VOLATILE:
        node = out
        for k in key[:-1]:
            node = node[k]
        node.pop(key[-1], None)
    return out


def _close(a: Any, b: Any, path: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert sorted(a) == sorted(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: {a!r} != {b!r}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a is not None and b is not None, f"{path}: {a!r} != {b!r}"
        assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.fixture(scope="module")
def sample_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("golden") / "run"
    res = CliRunner().invoke(
        app,
        [
            "analyze",
            str(SAMPLE / "paper_example.csv"),
            "--config",
            str(SAMPLE / "paper_example.toml"),
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    return out


def test_summary_matches_golden(sample_run: Path) -> None:
    summary = _strip(json.loads((sample_run / "summary.json").read_text()))
    golden = GOLDEN / "paper_example_summary.json"
    if REGEN:
        golden.write_text(json.dumps(summary, indent=2) + "\n")
    _close(summary, json.loads(golden.read_text()))


def test_segments_match_golden(sample_run: Path) -> None:
    got = pl.read_csv(sample_run / "segments.csv")
    golden = GOLDEN / "paper_example_segments.csv"
    if REGEN:
        golden.write_text((sample_run / "segments.csv").read_text())
    want = pl.read_csv(golden)
    assert got["mode"].to_list() == want["mode"].to_list()
    np.testing.assert_allclose(got["start"].to_numpy(), want["start"].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(got["end"].to_numpy(), want["end"].to_numpy(), atol=1e-9)


def test_timeseries_matches_golden(sample_run: Path) -> None:
    ts = pl.read_parquet(sample_run / "timeseries.parquet")
    rows = ts.gather_every(EVERY)
    golden = GOLDEN / "paper_example_timeseries.csv"
    if REGEN:
        rows.write_csv(golden, float_precision=10)
    labels = ("sigma_hat", "sigma_offline")
    want = pl.read_csv(golden, schema_overrides=dict.fromkeys(labels, pl.Utf8))
    assert rows.columns == want.columns
    for col in labels:
        assert rows[col].cast(pl.Utf8).to_list() == want[col].to_list(), col
    for col in rows.columns:
        if col in labels:
            continue
        a, b = rows[col].to_numpy(), want[col].to_numpy()
        np.testing.assert_array_equal(np.isnan(a.astype(float)), np.isnan(b.astype(float)))
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-8, err_msg=col)


def test_sample_log_is_made_by_simulate(tmp_path: Path) -> None:
    """The bundled CSV is what `slpv simulate` writes from the bundled config."""
    out = tmp_path / "sim.csv"
    res = CliRunner().invoke(
        app, ["simulate", str(SAMPLE / "paper_example.toml"), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    made = pl.read_csv(out, schema_overrides={"sigma": pl.Utf8})
    shipped = pl.read_csv(SAMPLE / "paper_example.csv", schema_overrides={"sigma": pl.Utf8})
    assert made.columns == shipped.columns
    assert made["sigma"].to_list() == shipped["sigma"].to_list()
    for col in made.columns:
        if col != "sigma":
            np.testing.assert_allclose(made[col], shipped[col], atol=2e-6, err_msg=col)


def test_sample_modes_right_outside_switch_transients(sample_run: Path) -> None:
    """Issue 2: on the sample, σ̂ is right ≥ 99 % of the time outside T + ξ + ζ after switches,
    and every switch is detected within T + ξ + ζ."""
    summary = json.loads((sample_run / "summary.json").read_text())
    truth = summary["truth"]
    assert truth["accuracy"] >= 0.99
    assert len(truth["switches"]) == 3
    for switch in truth["switches"]:
        assert switch["detected"]
        assert switch["delay"] <= truth["excluded_after_switch"]
    assert not any("not distinguishable" in w for w in summary["warnings"])


MESSAGE_SAMPLES = [
    ("paper_example.mcap", "paper_example_mcap.toml", "mcap"),
    ("paper_example_ros2", "paper_example_ros2.toml", "ros2bag"),
]


@pytest.mark.parametrize(("log", "config", "fmt"), MESSAGE_SAMPLES)
def test_message_samples_match_the_csv_sample(
    sample_run: Path, tmp_path: Path, log: str, config: str, fmt: str
) -> None:
    """The MCAP and ROS 2 bag samples hold the same experiment: same σ̂, θ̂ to the CSV's 6
    printed decimals, same accuracy."""
    out = tmp_path / "run"
    res = CliRunner().invoke(
        app, ["analyze", str(SAMPLE / log), "--config", str(SAMPLE / config), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    want = json.loads((sample_run / "summary.json").read_text())
    assert summary["log"]["format"] == fmt
    assert summary["truth"]["accuracy"] >= 0.99
    assert [s["mode"] for s in summary["segments"]] == [s["mode"] for s in want["segments"]]
    for a, b in zip(summary["segments"], want["segments"], strict=True):
        assert abs(a["start"] - b["start"]) <= 0.01
    got = pl.read_parquet(out / "timeseries.parquet")
    ref = pl.read_parquet(sample_run / "timeseries.parquet")
    assert got.height == ref.height
    for col in ("theta_a0", "theta_a1", "theta_a2", "theta_b0"):
        a, b = got[col].to_numpy(), ref[col].to_numpy()
        ok = ~np.isnan(a) & ~np.isnan(b)
        assert ok.mean() > 0.85
        np.testing.assert_allclose(a[ok], b[ok], rtol=0, atol=0.05, err_msg=col)


@pytest.mark.parametrize("log", ["paper_example.mcap", "x_ros2"])
def test_message_samples_are_made_by_simulate(tmp_path: Path, log: str) -> None:
    """`slpv simulate` rewrites the shipped MCAP byte for byte, and the ROS 2 bag's data file."""
    out = tmp_path / log
    res = CliRunner().invoke(
        app, ["simulate", str(SAMPLE / "paper_example.toml"), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    if log.endswith(".mcap"):
        assert out.read_bytes() == (SAMPLE / log).read_bytes()
    else:
        shipped = SAMPLE / "paper_example_ros2" / "paper_example_ros2.mcap"
        assert (out / f"{log}.mcap").read_bytes() == shipped.read_bytes()


def test_switch_transitions_are_not_called_a_misfit(sample_run: Path) -> None:
    """θ̂ leaves every box only while its window straddles a switch: counted, not warned."""
    summary = json.loads((sample_run / "summary.json").read_text())
    frac = summary["time_fraction"]["of_valid_windows"]
    assert frac["unfit"] > 0.005  # the transitions do leave the boxes
    assert frac["unfit_outside_switch_transitions"] < 0.01  # below the warning's threshold
    assert not any("no inflated box" in w for w in summary["warnings"])

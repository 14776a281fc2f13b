"""Issue 13: every error and warning about a threshold names the config key and its current value
and says what to change (one test per message)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from conftest import write_toml
from typer.testing import CliRunner

from slpv_cli.cli import app
from slpv_cli.config import parse_config
from slpv_cli.errors import ConfigError, DataError, InfeasibleError
from slpv_cli.lmi import design_decay
from slpv_cli.pipeline import analyze
from slpv_cli.report.warning_text import warning_texts
from slpv_cli.signal.grid import to_grid
from slpv_cli.types import RawLog

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "real_logs"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/real_logs not present")


def _doc(cli_files: dict[str, Path], **changes: dict[str, Any]) -> dict[str, Any]:
    with cli_files["config"].open("rb") as fh:
        doc = tomllib.load(fh)
    doc.pop("simulation", None)
    for table, values in changes.items():
        doc.setdefault(table, {}).update(values)
    return doc


def _log(cli_files: dict[str, Path]) -> pl.DataFrame:
    return pl.read_csv(cli_files["csv"])


def _run(doc: dict[str, Any], df: pl.DataFrame, max_gap: float | None = None) -> list[str]:
    """Analyze `df` with `doc`; the warnings."""
    cfg = parse_config(doc, Path("cfg.toml"))
    raw = RawLog(
        source="log.csv",
        fmt="csv",
        t=df["t"].to_numpy(),
        u=df["u"].to_numpy(),
        y=df["y"].to_numpy(),
    )
    sig = to_grid(raw, cfg.signals.sample_time, max_gap or cfg.signals.max_gap)
    return warning_texts(analyze(cfg, sig))


def _err(doc: dict[str, Any], df: pl.DataFrame, exc: type[Exception]) -> str:
    with pytest.raises(exc) as info:
        _run(doc, df)
    return str(info.value)


def test_no_gap_free_window_names_max_gap_and_its_value(cli_files: dict[str, Path]) -> None:
    df = _log(cli_files)
    holed = df.filter((pl.col("t") % 2.0) < 1.8)  # a 0.2 s silence every 2 s
    msg = _err(_doc(cli_files), holed, DataError)
    assert "signals.max_gap = 0.004 s (not set" in msg, msg
    assert "identification.window = 5 s" in msg and "published on change" in msg, msg
    msg = _err(_doc(cli_files, signals={"max_gap": 0.064}), holed, DataError)
    assert "signals.max_gap = 0.064 s" in msg and "larger signals.max_gap" in msg, msg
    assert _run(_doc(cli_files, signals={"max_gap": 0.25}), holed)  # a larger one analyzes


def test_gap_warning_names_max_gap(cli_files: dict[str, Path]) -> None:
    df = _log(cli_files)
    one_hole = df.filter((pl.col("t") < 12.0) | (pl.col("t") > 12.1))
    warnings = [w for w in _run(_doc(cli_files), one_hole) if w.startswith("gap in the log")]
    assert len(warnings) == 1
    assert "longer than signals.max_gap = 0.004 s" in warnings[0], warnings
    assert "raise signals.max_gap" in warnings[0]


def test_log_shorter_than_window_names_window_and_xi(cli_files: dict[str, Path]) -> None:
    short = _log(cli_files).filter(pl.col("t") < 4.0)
    msg = _err(_doc(cli_files), short, DataError)
    assert "identification.window = 5 s" in msg and "ξ = 0.8889 s" in msg, msg
    assert "shorten identification.window or raise filter.cutoff" in msg


def test_window_with_too_few_samples_names_window(cli_files: dict[str, Path]) -> None:
    coarse = _log(cli_files).gather_every(100)  # h = 0.1 s
    doc = _doc(cli_files, filter={"cutoff": 100.0}, identification={"window": 0.5})
    msg = _err(doc, coarse, ConfigError)
    assert "identification.window = 0.5 s holds only 5 samples" in msg, msg
    assert "identification.window >= 0.8 s" in msg, msg


def test_not_exciting_names_min_excitation_and_max_condition(cli_files: dict[str, Path]) -> None:
    flat = _log(cli_files).with_columns(pl.lit(1.5).alias("u"), pl.lit(0.7).alias("y"))
    msg = _err(_doc(cli_files), flat, DataError)
    assert "identification.min_excitation = 0" in msg, msg
    assert "identification.max_condition = 1e+08" in msg, msg
    assert "identification.window (now 5 s)" in msg and "model.n" in msg, msg
    doc = _doc(cli_files, identification={"window": 5.0, "min_excitation": 0.25})
    msg = _err(doc, flat, DataError)
    assert "identification.min_excitation = 0.25" in msg, msg


def test_poorly_excited_warning_names_the_keys(cli_files: dict[str, Path]) -> None:
    df = _log(cli_files)
    doc = _doc(cli_files, identification={"window": 5.0, "min_excitation": 0.5})
    warned = [w for w in _run(doc, df) if "too poorly excited" in w]
    assert warned, "the η1 floor should leave some windows untrusted"
    assert "identification.min_excitation = 0.5" in warned[0], warned
    assert "identification.max_condition = 1e+08" in warned[0], warned


def test_unfit_warning_names_delta_and_bound(cli_files: dict[str, Path]) -> None:
    doc = _doc(cli_files, bound={"method": "fixed", "delta": 0.1})
    doc["bound"] = {"method": "fixed", "delta": 0.1}
    for mode in doc["modes"]:  # boxes far from every θ of the log
        mode["b0"] = [mode["b0"][0] + 50, mode["b0"][1] + 50]
    warned = [w for w in _run(doc, _log(cli_files)) if "lies in no inflated box" in w]
    assert warned and "δ = 0.1, bound.method = fixed" in warned[0], warned
    assert "widen the [[modes]] boxes" in warned[0]


def test_indistinguishable_warning_names_the_bound_keys(cli_files: dict[str, Path]) -> None:
    doc = _doc(cli_files)
    doc["bound"] = {"method": "fixed", "delta": 5.0}
    warned = [w for w in _run(doc, _log(cli_files)) if "not distinguishable" in w]
    assert warned and "δ = 5" in warned[0], warned
    assert "bound.delta" in warned[0] and "bound.fraction" in warned[0]


def test_window_not_longer_than_transient_names_its_source(cli_files: dict[str, Path]) -> None:
    doc = _doc(cli_files, identification={"window": 0.5})
    with pytest.raises(ConfigError) as info:
        parse_config(doc, Path("c.toml"))
    msg = str(info.value)
    assert "identification.window = 0.5 s" in msg and "filter.cutoff = 9 rad/s" in msg, msg
    doc = _doc(cli_files, identification={"window": 1.5, "transient": 2.0})
    with pytest.raises(ConfigError, match=r"identification\.transient = 2 s"):
        parse_config(doc, Path("c.toml"))


def test_decay_design_names_kappa_and_mu() -> None:
    with pytest.raises(InfeasibleError) as info:
        design_decay("m", [-7, -3, -12], [-3, -1, -6], kappa=1.0, mu=1e-3)
    msg = str(info.value)
    assert "observer.kappa = 1" in msg and "observer.mu = 0.001" in msg, msg
    assert "increase observer.mu" in msg


@needs_real
def test_turtlesim_gap_error_through_the_cli(tmp_path: Path) -> None:
    """The issue's example: cmd_vel published on key presses, window 3 s, default max_gap."""
    cfg = write_toml(
        tmp_path / "t.toml",
        {
            "model": {"n": 1, "m": 0},
            "signals": {
                "time": "log",
                "u": "/turtle1/cmd_vel.linear.x",
                "y": "/turtle1/pose.linear_velocity",
                "max_gap": 0.064,
            },
            "filter": {"cutoff": 6.0},
            "identification": {"window": 3.0},
            "bound": {"method": "separable"},
            "modes": [
                {"name": "slow", "a0": [-2, -0.05], "b0": [0.05, 10]},
                {"name": "fast", "a0": [-50, -5], "b0": [0.05, 100]},
            ],
        },
    )
    log = REAL / "ros1_bag/cruise-automation__rosbag.js/example.bag"
    res = CliRunner().invoke(app, ["analyze", str(log), "-c", str(cfg), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert len(line.splitlines()) == 1, line
    assert "signals.max_gap = 0.064 s" in line and "published on change" in line, line
    assert np.isfinite(float(line.split("the longest ")[1].split(" s")[0]))

"""Issue 4 end to end: the same experiment from CSV, MCAP, ROS 1 and ROS 2 bags gives the same θ̂
and σ̂; `slpv inspect` opens every real log in ../shared/real_logs; analyze runs on real logs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner, Result

from slpv_cli.cli import app

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_logs"
REAL = ROOT.parent / "shared" / "real_logs"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/real_logs not present")

ANALYSIS = (SAMPLE / "paper_example.toml").read_text(encoding="utf-8").split("[simulation]")[0]
MESSAGE_SIGNALS = """[signals]
time = "log"
u = "/u.data"
y = "/y.data"
truth = "/truth/mode.data"
"""


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def _short_sim(tmp: Path) -> Path:
    """The sample config with a 24 s schedule (switch at 12 s), for quick runs."""
    text = (SAMPLE / "paper_example.toml").read_text(encoding="utf-8")
    text = text.replace("duration = 60.0", "duration = 24.0")
    cut = text.index("[[simulation.schedule]]\nstart = 30.0")
    text = text[:cut].replace("start = 15.0", "start = 12.0")
    cfg = tmp / "sim.toml"
    cfg.write_text(text, encoding="utf-8")
    return cfg


def _message_config(tmp: Path) -> Path:
    cfg = tmp / "msg.toml"
    start = ANALYSIS.index("[signals]")
    end = ANALYSIS.index("[filter]")
    cfg.write_text(ANALYSIS[:start] + MESSAGE_SIGNALS + "\n" + ANALYSIS[end:], encoding="utf-8")
    return cfg


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, pl.DataFrame]:
    """One simulated experiment written in every format and analyzed from each."""
    tmp = tmp_path_factory.mktemp("formats")
    sim = _short_sim(tmp)
    csv_cfg = tmp / "csv.toml"
    csv_cfg.write_text(ANALYSIS, encoding="utf-8")
    msg_cfg = _message_config(tmp)
    logs = {
        "csv": (tmp / "x.csv", csv_cfg, []),
        "mcap": (tmp / "x.mcap", msg_cfg, []),
        "ros1": (tmp / "x.bag", msg_cfg, []),
        "ros2_sqlite3": (tmp / "x_sqlite", msg_cfg, ["--storage", "sqlite3"]),
        "ros2_mcap": (tmp / "x_mcapbag", msg_cfg, ["--storage", "mcap"]),
    }
    out: dict[str, pl.DataFrame] = {}
    for key, (log, cfg, extra) in logs.items():
        res = invoke("simulate", sim, "--out", log, "--precision", "9", *extra)
        assert res.exit_code == 0, (key, res.output)
        res = invoke("analyze", log, "--config", cfg, "--out", tmp / f"out_{key}", "--json")
        assert res.exit_code == 0, (key, res.output)
        summary = json.loads(res.stdout)
        assert summary["truth"]["accuracy"] >= 0.99, key
        out[key] = pl.read_parquet(tmp / f"out_{key}" / "timeseries.parquet")
    return out


@pytest.mark.parametrize("key", ["mcap", "ros1", "ros2_sqlite3", "ros2_mcap"])
def test_same_theta_and_sigma_from_every_format(runs: dict[str, pl.DataFrame], key: str) -> None:
    ref, got = runs["csv"], runs[key]
    assert got.height == ref.height
    np.testing.assert_allclose(got["t"], ref["t"], atol=1e-9)
    assert got["sigma_hat"].to_list() == ref["sigma_hat"].to_list()
    for col in ("theta_a0", "theta_a1", "theta_a2", "theta_b0"):
        a, b = got[col].to_numpy(), ref[col].to_numpy()
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        ok = ~np.isnan(a)
        # the CSV holds 9 decimals, the messages the exact float64: θ̂ agrees to that rounding
        np.testing.assert_allclose(a[ok], b[ok], rtol=1e-5, atol=1e-5, err_msg=col)


# files in real_logs where one clear error is the right answer
NOT_LOGS = {
    "cstr.txt",  # the CSTR dataset's description (prose), beside cstr.dat
    "sqlite3_empty_bag",  # a ROS 2 bag recorded with no messages
}


def _real_logs() -> list[Path]:
    if not REAL.is_dir():
        return []
    found: list[Path] = []
    for p in sorted(REAL.rglob("*")):
        if p.name == "README.md" or p.name.endswith(("-shm", "-wal")):
            continue
        if p.parent.name.startswith("ros2__rosbag2") or p.parent.parent.name == "ros2_bag":
            continue  # ROS 2 bag folders are inspected whole below
        top = {"csv", "mcap", "ros1_bag", "bad_inputs"}
        if p.is_file() and (p.parent.parent.name in top or p.parent.parent.parent.name == "csv"):
            found.append(p)
    for d in sorted((REAL / "ros2_bag").glob("*/*")):
        if d.is_dir():
            found.append(d)
    for d in sorted((REAL / "bad_inputs").glob("*/*")):
        if d.is_dir():
            found.append(d)
    return found


def _copy(src: Path, tmp: Path) -> Path:
    """Read from a temporary copy: sqlite readers may write -shm/-wal files beside a bag."""
    dst = tmp / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy2(src, dst)
    return dst


@needs_real
@pytest.mark.parametrize("log", _real_logs(), ids=lambda p: str(p.relative_to(REAL)))
def test_inspect_every_real_log(log: Path, tmp_path: Path) -> None:
    res = invoke("inspect", _copy(log, tmp_path), "--json")
    assert "Traceback" not in res.output
    if "bad_inputs" in log.parts or log.name in NOT_LOGS:
        assert res.exit_code in (0, 2), res.output
        if res.exit_code == 2:
            assert len(res.output.strip().splitlines()) == 1, res.output
        return
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    schema = json.loads((ROOT / "schemas" / "inspect.schema.json").read_text(encoding="utf-8"))
    jsonschema.validate(info, schema)
    assert info["topics"], "no topics/columns found"


def _analyze_real(tmp: Path, log: Path, signals: str, extra: str = "") -> dict[str, Any]:
    cfg = tmp / "real.toml"
    cfg.write_text(
        f"""[model]
n = 1
m = 0
[signals]
{signals}
[filter]
cutoff = 6.0
[identification]
window = 3.0
{extra}
[bound]
method = "separable"
[[modes]]
name = "slow"
a0 = [-2, -0.05]
b0 = [0.05, 10]
[[modes]]
name = "fast"
a0 = [-50, -5]
b0 = [0.05, 100]
""",
        encoding="utf-8",
    )
    res = invoke("analyze", _copy(log, tmp), "--config", cfg, "--out", tmp / "out", "--json")
    assert res.exit_code == 0, res.output
    summary: dict[str, Any] = json.loads(res.stdout)
    return summary


@needs_real
def test_analyze_real_turtlesim_bag(tmp_path: Path) -> None:
    """turtlesim: cmd_vel.linear.x (≈33 Hz, irregular, held) → pose.linear_velocity (62.5 Hz)."""
    log = REAL / "ros1_bag" / "cruise-automation__rosbag.js" / "example.bag"
    s = _analyze_real(
        tmp_path,
        log,
        'u = "/turtle1/cmd_vel.linear.x"\ny = "/turtle1/pose.linear_velocity"\ntime = "log"\n'
        "max_gap = 1.5",
    )
    assert s["log"]["format"] == "ros1bag"
    assert s["log"]["samples"] > 1000
    assert 0.0 < s["window"]["valid_fraction"] <= 1.0


@needs_real
def test_analyze_real_car_mcap(tmp_path: Path) -> None:
    """A real car log: steering → speed (reductstore demo.mcap)."""
    log = REAL / "mcap" / "reductstore__reductstore_agent" / "demo.mcap"
    res = invoke("inspect", log, "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    fields = [f for t in info["topics"] for f in t["numeric_fields"]]
    steer, speed = "/nissan/vehicle_steering.data", "/nissan/vehicle_speed.data"
    assert steer in fields and speed in fields
    s = _analyze_real(tmp_path, log, f'u = "{steer}"\ny = "{speed}"\ntime = "log"')
    assert s["log"]["format"] == "mcap"
    assert s["log"]["samples"] > 100

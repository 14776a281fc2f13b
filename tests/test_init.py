"""Issue 13: `slpv init` drafts a config that validates and with which `slpv analyze` runs — on the
bundled sample (where, with the sample's boxes pasted in, the modes come out right) and on every
usable real log in ../shared/real_logs (read in place)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from conftest import dump_toml, paper_sim_table, sim_columns
from typer.testing import CliRunner, Result

from slpv_cli.cli import app
from slpv_cli.config import load_config
from slpv_cli.draft.pick import pick_signals
from slpv_cli.draft.timing import Timing, nice_up, snap, suggest_max_gap
from slpv_cli.draft.tuning import output_bandwidth, slowest_input_line
from slpv_cli.io.read_log import inspect_log

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_logs"
REAL = ROOT.parent / "shared" / "real_logs"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/real_logs not present")


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def init(log: Path, out: Path, *extra: str) -> dict[str, Any]:
    res = invoke("init", log, "--out", out, *extra)
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.output
    load_config(out)  # validates against the schema and the consistency checks
    with out.open("rb") as fh:
        doc: dict[str, Any] = tomllib.load(fh)
    return doc


def analyze(log: Path, config: Path, out: Path) -> dict[str, Any]:
    res = invoke("analyze", log, "--config", config, "--out", out, "--json", "--no-report")
    assert res.exit_code == 0, res.output
    summary: dict[str, Any] = json.loads(res.stdout)
    return summary


# ---------------------------------------------------------------------------- the sample

SAMPLES = {
    "csv": (SAMPLE / "paper_example.csv", "u", "y", "sigma"),
    "mcap": (SAMPLE / "paper_example.mcap", "/u.data", "/y.data", "/truth/mode.data"),
    "ros2": (SAMPLE / "paper_example_ros2", "/u.data", "/y.data", "/truth/mode.data"),
}


@pytest.mark.parametrize("kind", sorted(SAMPLES))
def test_init_on_the_sample_finds_the_modes(kind: str, tmp_path: Path) -> None:
    """u, y, h, ωc and T are found from the data alone; with the sample's own boxes pasted in
    σ̂ is right outside the switch transients and every switch is detected."""
    log, u, y, truth = SAMPLES[kind]
    doc = init(log, tmp_path / "draft.toml", "--n", "3", "--m", "0")
    sig, flt, ident = doc["signals"], doc["filter"], doc["identification"]
    assert (sig["u"], sig["y"]) == (u, y)
    assert sig["sample_time"] == pytest.approx(0.001)
    assert "max_gap" not in sig  # a regular log keeps the default
    # the plant's band (the paper used ωc = 9 rad/s) and a small ωc·h
    assert 6.0 <= flt["cutoff"] <= 15.0
    assert flt["cutoff"] * sig["sample_time"] <= 0.1
    # T covers the input's 1 rad/s component (period 6.3 s) and fits inside a 15 s mode
    assert 5.0 <= ident["window"] <= 8.0
    assert doc["bound"] == {"method": "separable"}
    assert [m["name"] for m in doc["modes"]] == ["placeholder_1", "placeholder_2"]
    text = (tmp_path / "draft.toml").read_text(encoding="utf-8")
    assert "PLACEHOLDER" in text and "REPLACE" in text
    assert "trial run" in text and "eta1" in text  # the excitation check is reported
    # paste the sample's boxes (and the truth) in, analyze
    with (SAMPLE / "paper_example.toml").open("rb") as fh:
        doc["modes"] = tomllib.load(fh)["modes"]
    doc["signals"]["truth"] = truth
    cfg = tmp_path / "pasted.toml"
    cfg.write_text(dump_toml(doc), encoding="utf-8")
    s = analyze(log, cfg, tmp_path / "out")
    assert s["truth"]["accuracy"] >= 0.99, s["truth"]
    assert all(sw["detected"] for sw in s["truth"]["switches"])
    assert len(s["truth"]["switches"]) == 3


def test_init_refuses_to_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "c.toml"
    out.write_text("# mine\n", encoding="utf-8")
    res = invoke("init", SAMPLE / "paper_example.csv", "--out", out)
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "--force" in lines[0], res.output
    assert out.read_text(encoding="utf-8") == "# mine\n"
    init(SAMPLE / "paper_example.csv", out, "--force")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]  # no temporary files left


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["--n", "2", "--m", "2"], "--m"), (["--u", "nope"], "nope")],
)
def test_init_user_errors(args: list[str], needle: str, tmp_path: Path) -> None:
    res = invoke("init", SAMPLE / "paper_example.csv", "--out", tmp_path / "c.toml", *args)
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], res.output
    assert not (tmp_path / "c.toml").exists()


def test_init_modes_and_order(tmp_path: Path) -> None:
    doc = init(SAMPLE / "paper_example.csv", tmp_path / "c.toml", "--n", "2", "--m", "1",
               "--modes", "3")  # fmt: skip
    assert doc["model"] == {"n": 2, "m": 1}
    assert len(doc["modes"]) == 3
    assert set(doc["modes"][0]) == {"name", "a0", "a1", "b0", "b1"}


# ---------------------------------------------------------------------- the pure pieces


def test_timing_rules() -> None:
    assert snap(0.000999) == 0.001 and snap(0.0333) == 0.033 and snap(0.016) == 0.016
    assert nice_up(0.93) == 1.0 and nice_up(1.03) == 1.2 and nice_up(0.064) == 0.08
    regular = Timing(count=1000, median_dt=0.016, mean_dt=0.016, max_dt=0.02, jitter=0.01)
    command = Timing(count=357, median_dt=0.03, mean_dt=0.06, max_dt=0.98, jitter=2.0)
    assert command.event_driven and not regular.event_driven
    gap, why = suggest_max_gap(0.016, command, regular)
    assert gap is not None and gap >= 0.98 and "published on change" in why
    assert suggest_max_gap(0.016, regular, regular)[0] is None


def test_spectrum_rules() -> None:
    """The bandwidth finds the highest line over the noise; the slowest input line in a band."""
    import numpy as np

    h = 0.001
    t = np.arange(60_000) * h
    rng = np.random.default_rng(1)
    y = np.sin(1.0 * t) + 0.01 * np.sin(10.0 * t) + 0.01 * rng.standard_normal(t.size)
    bw = output_bandwidth(y, h)
    assert bw is not None and 9.5 <= bw <= 11.5
    u = sum(np.sin(w * t) for w in (10, 1, 0.1)) + 0.05 * rng.standard_normal(t.size)
    line = slowest_input_line(u, h, 2 * np.pi * 4 / 60, 10.7)
    assert line is not None and 0.9 <= line <= 1.1


# ------------------------------------------------------------------------- the real logs

# (log, u, y): None where `slpv init` picks them itself; the others from real_logs/README.md
USABLE: list[tuple[str, str | None, str | None]] = [
    ("ros1_bag/cruise-automation__rosbag.js/example.bag", None, None),
    ("ros1_bag/cruise-automation__rosbag.js/example-bz2.bag", None, None),
    ("ros1_bag/cruise-automation__rosbag.js/example-lz4.bag", None, None),
    ("ros1_bag/facontidavide__PlotJuggler/fake_joint_state.bag",
     "/fake_joints_state.position[0]", "/fake_joints_state.position[1]"),
    ("ros1_bag/facontidavide__PlotJuggler/tilt_laser.bag",
     "/velocity.twist.linear.x", "/imu_data.angular_velocity.z"),
    ("ros1_bag/ethz-asl__trajectory_toolkit/example.bag", None, None),
    ("ros2_bag/facontidavide__PlotJuggler/rosbag2_test", "/battery.voltage",
     "/pose.pose.position.x"),
    ("mcap/reductstore__reductstore_agent/demo.mcap", None, None),
    ("mcap/robotics-laboratory__cart-pole/kinda_works.mcap", None, None),
    ("mcap/gagalo123__mcap-explorer/demo.mcap", "/odom.twist.linear.x",
     "/imu/front.angular_velocity.y"),
    ("mcap/Hohnik__LaRobot/test.mcap", None, None),
    ("csv/forgi86__sysid-neural-structures-fitting/dataBenchmark.csv", None, None),
    ("csv/forgi86__pytorch-ident/SNLS80mV.csv", None, None),
    ("csv/forgi86__sysid-neural-structures-fitting/cstr.dat", None, None),
    ("csv/zhenwendai__RGP/dryer.dat", None, None),
    ("csv/zhenwendai__RGP/ballbeam.dat", None, None),
    ("csv/zhenwendai__RGP/flutter.dat", None, None),
    ("csv/zhenwendai__RGP/gas_furnace.csv", None, None),
    ("csv/facontidavide__PlotJuggler/motor_data.csv", None, None),
    ("csv/facontidavide__PlotJuggler/fake_joints.csv", None, None),
]  # fmt: skip

# what `slpv init` picks by itself where the README names a pair
EXPECTED_PICK = {
    "ros1_bag/cruise-automation__rosbag.js/example.bag": (
        "/turtle1/cmd_vel.linear.x",
        "/turtle1/pose.linear_velocity",
    ),
    "mcap/reductstore__reductstore_agent/demo.mcap": (
        "/nissan/vehicle_steering.data",
        "/nissan/vehicle_speed.data",
    ),
    "mcap/robotics-laboratory__cart-pole/kinda_works.mcap": (
        "/cartpole/action.value",
        "/cartpole/state.pole_angle",
    ),
    "csv/forgi86__sysid-neural-structures-fitting/dataBenchmark.csv": ("uEst", "yEst"),
    "csv/forgi86__pytorch-ident/SNLS80mV.csv": ("V1", "V2"),
    "csv/zhenwendai__RGP/gas_furnace.csv": ("InputGasRate", "CO2"),
    "csv/facontidavide__PlotJuggler/motor_data.csv": ("I_req", "motor_speed"),
    "csv/facontidavide__PlotJuggler/fake_joints.csv": ("field.position0", "field.position1"),
    "csv/zhenwendai__RGP/dryer.dat": ("column_1", "column_2"),
}


def _listing(path: Path) -> list[str]:
    root = path if path.is_dir() else path.parent
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@needs_real
@pytest.mark.parametrize(("rel", "u", "y"), USABLE, ids=[c[0] for c in USABLE])
def test_init_then_analyze_every_usable_real_log(
    rel: str, u: str | None, y: str | None, tmp_path: Path
) -> None:
    log = REAL / rel
    before = _listing(log)
    extra = ["--u", u, "--y", y] if u and y else []
    doc = init(log, tmp_path / "c.toml", *extra)
    if rel in EXPECTED_PICK:
        assert (doc["signals"]["u"], doc["signals"]["y"]) == EXPECTED_PICK[rel]
    s = analyze(log, tmp_path / "c.toml", tmp_path / "out")
    assert s["window"]["valid_fraction"] > 0
    assert _listing(log) == before, "reading the log wrote beside it"


@needs_real
def test_init_turtlesim_holds_the_command_and_fits_max_gap(tmp_path: Path) -> None:
    """cmd_vel is published on key presses: init holds it and sets a max_gap that lets its
    silences (up to 0.98 s) through — the default made `analyze` refuse the bag."""
    log = REAL / "ros1_bag/cruise-automation__rosbag.js/example.bag"
    doc = init(log, tmp_path / "c.toml")
    sig = doc["signals"]
    assert sig["u_interpolation"] == "hold"
    assert 0.98 <= sig["max_gap"] <= 1.5
    assert sig["sample_time"] == pytest.approx(0.016)
    text = (tmp_path / "c.toml").read_text(encoding="utf-8")
    assert "published on change" in text
    assert "other candidates for y" in text and "/turtle2/pose.linear_velocity" in text


@needs_real
def test_init_degenerate_real_logs(tmp_path: Path) -> None:
    """Logs without a usable pair: a one-line error, or a config whose analysis says why."""
    res = invoke("init", REAL / "ros2_bag/ros2__rosbag2/mcap_cdr_test", "--out", tmp_path / "a")
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, res.output
    assert "samples" in res.output
    log = REAL / "ros1_bag/embarktrucks__embag/array_test.bag"
    res = invoke("init", log, "--out", tmp_path / "b.toml", "--u", "/array_test.index", "--y",
                 "/array_test.index_multiples_as_dynamic_uint64_array[1]")  # fmt: skip
    assert res.exit_code == 0 and "no window is exciting" in res.output, res.output
    res = invoke("analyze", log, "--config", tmp_path / "b.toml", "--out", tmp_path / "o")
    assert res.exit_code == 2 and "identification.min_excitation = 0" in res.output


def test_pick_prefers_names() -> None:
    info = inspect_log(SAMPLE / "paper_example.csv")
    p = pick_signals(info)
    assert (p.u, p.y, p.time) == ("u", "y", "t")
    # the simulator's truth columns are never candidates
    assert not {"sigma", "rho", "x0", "x1", "x2"} & set(p.u_candidates + p.y_candidates)


def test_init_writes_a_guessed_time_unit_and_analyze_reads_it(
    tmp_path: Path, paper_doc_base: dict[str, Any]
) -> None:
    """A CSV stamped in µs since boot (no unit in the name): init writes time_unit = "us", so
    the guess is in the config to be checked, and the analysis reads the log by it."""
    doc = {"model": paper_doc_base["model"], "simulation": paper_sim_table(paper_doc_base)}
    cols = sim_columns(doc)
    stamps = 5_000_000 + np.round(cols["t"] * 1e6).astype(np.int64)
    log = tmp_path / "px4.csv"
    pl.DataFrame({"timestamp": stamps, "u": cols["u"], "y": cols["y"]}).write_csv(log)
    cfg = init(log, tmp_path / "c.toml")
    assert cfg["signals"]["time"] == "timestamp" and cfg["signals"]["time_unit"] == "us"
    summary = analyze(log, tmp_path / "c.toml", tmp_path / "o")
    assert summary["log"]["sample_time"] == pytest.approx(1e-3)
    assert summary["log"]["start"] == pytest.approx(5.0)

"""The CSV / text reader: real sysid and robotics CSV files (read in place from
/work/shared/real_logs/csv, checked against independently parsed numbers) and synthetic files
for each dialect feature (trailing comma, quoted header, BOM, semicolons, comments, whitespace
with and without header, ns-integer and date-string times), plus the one-line errors."""

from __future__ import annotations

import csv
import datetime as dt
from dataclasses import replace
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from slpv_cli.config import SignalsConfig
from slpv_cli.errors import LogError
from slpv_cli.io.csv_reader import inspect_csv, read_csv
from slpv_cli.io.messages import LogInfo
from slpv_cli.io.text_format import sniff

REAL = Path("/work/shared/real_logs/csv")
real = pytest.mark.skipif(not REAL.is_dir(), reason="real_logs not available")


def sig(
    u: str,
    y: str,
    time: str | None = None,
    dt_: float | None = None,
    truth: str | None = None,
    states: tuple[str, ...] = (),
) -> SignalsConfig:
    return SignalsConfig(
        u=u, y=y, time=time, sample_time=dt_, max_gap=None, truth=truth, truth_states=states
    )


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    p = tmp_path / name
    if isinstance(content, str):
        p.write_text(content, encoding="utf-8", newline="")
    else:
        p.write_bytes(content)
    return p


def topic(info: LogInfo, name: str) -> object:
    return next(t for t in info.topics if t.name == name)


def csv_rows(path: Path, delimiter: str = ",") -> list[list[str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return [r for r in csv.reader(fh, delimiter=delimiter) if r]


def ws_rows(path: Path) -> list[list[float]]:
    return [[float(x) for x in line.split()] for line in path.read_text().splitlines() if line]


def fl(cell: str) -> float:
    return float(cell) if cell.strip() else float("nan")


# ------------------------------------------------------------------------ real files: inspect

# path → (columns as inspect lists them, rows, detected time column)
REAL_EXPECTED: dict[str, tuple[list[str] | None, int, str | None]] = {
    "facontidavide__PlotJuggler/fake_joints.csv": (None, 2725, "%time"),
    "facontidavide__PlotJuggler/motor_data.csv": (
        [
            "t",
            "velocity",
            "motor_speed",
            "I_req",
            "I",
            "V_bat",
            "torque",
            "force",
            "accel",
            "down_force_req",
            "vacuum_req",
        ],
        756,
        "t",
    ),
    "facontidavide__PlotJuggler/simple.csv": (["timestamp", "A", "B", "C", "D"], 5, "timestamp"),
    "facontidavide__PlotJuggler/simple_parse_timestamp.csv": (
        ["timestamp", "A", "B", "C", "D"],
        5,
        "timestamp",
    ),
    "facontidavide__PlotJuggler/turtle.csv": (None, 563, "__time"),
    "forgi86__pytorch-ident/SNLS80mV.csv": (["V1", "V2"], 131072, None),
    "forgi86__sysid-neural-structures-fitting/cstr.dat": (
        ["column_1", "column_2", "column_3", "column_4"],
        7500,
        "column_1",
    ),
    "forgi86__sysid-neural-structures-fitting/dataBenchmark.csv": (
        ["uEst", "uVal", "yEst", "yVal", "Ts"],
        1024,
        None,
    ),
    "jmscslgroup__bagpy/2016-06-01-14-57-13/-catvehicle-cmd_vel.csv": (
        ["Time", "linear.x", "linear.y", "linear.z", "angular.x", "angular.y", "angular.z"],
        263,
        "Time",
    ),
    "jmscslgroup__bagpy/2016-06-01-14-57-13/-catvehicle-vel.csv": (
        ["Time", "linear.x", "linear.y", "linear.z", "angular.x", "angular.y", "angular.z"],
        1120,
        "Time",
    ),
    "zhenwendai__RGP/ballbeam.dat": (["column_1", "column_2"], 1000, None),
    "zhenwendai__RGP/dryer.dat": (["column_1", "column_2"], 1000, None),
    "zhenwendai__RGP/flutter.dat": (["column_1", "column_2"], 1024, None),
    "zhenwendai__RGP/gas_furnace.csv": (["InputGasRate", "CO2"], 296, None),
}
NOT_A_TABLE = {"forgi86__sysid-neural-structures-fitting/cstr.txt"}  # the dataset's description


def real_files() -> list[str]:
    if not REAL.is_dir():
        return []
    return sorted(str(p.relative_to(REAL)) for p in REAL.rglob("*") if p.is_file())


@real
def test_real_file_list_is_known() -> None:
    """Every real file has an expectation below (a new file must be looked at)."""
    assert set(real_files()) == set(REAL_EXPECTED) | NOT_A_TABLE


@real
@pytest.mark.parametrize("rel", real_files())
def test_inspect_real_file(rel: str) -> None:
    path = REAL / rel
    if rel in NOT_A_TABLE:
        # cstr.txt is prose (who contributed the data, the column meanings): not a table
        with pytest.raises(LogError, match="does not look like a table") as err:
            inspect_csv(path)
        assert str(path) in str(err.value)
        return
    info = inspect_csv(path)
    cols, rows, time_col = REAL_EXPECTED[rel]
    names = [t.name for t in info.topics]
    assert info.format == "csv"
    assert info.details["rows"] == rows
    assert info.details.get("time_column") == time_col
    if cols is not None:
        assert names == cols
    assert all(n and n == n.strip() and '"' not in n for n in names)
    assert len(set(names)) == len(names)
    for t in info.topics:
        assert 0 <= t.count <= rows
        if t.name == time_col:
            assert t.start_ns is not None and t.end_ns is not None and t.end_ns > t.start_ns
            assert t.rate_hz is not None and t.rate_hz > 0
        else:
            assert t.start_ns is None and t.rate_hz is None
    if time_col is None:
        assert info.start_ns is None
        assert any("sample_time" in n for n in info.notes)


@real
def test_inspect_real_details() -> None:
    sil = inspect_csv(REAL / "forgi86__pytorch-ident/SNLS80mV.csv")
    assert sil.details["delimiter"] == "comma" and sil.details["header"] == "yes"
    assert any("empty last column" in n for n in sil.notes)
    dryer = inspect_csv(REAL / "zhenwendai__RGP/dryer.dat")
    assert dryer.details["delimiter"] == "whitespace" and dryer.details["header"] == "no"
    assert any("column_1" in n for n in dryer.notes)
    assert [t.numeric_fields for t in dryer.topics] == [["column_1"], ["column_2"]]
    pj = inspect_csv(REAL / "facontidavide__PlotJuggler/simple_parse_timestamp.csv")
    ts = pj.topics[0]
    assert ts.numeric_fields == [] and ts.note is not None and "date/time" in ts.note
    assert pj.details["time_unit"] == "%m/%d/%Y %H:%M:%S%.f"
    assert pj.duration_s == pytest.approx(0.61, abs=1e-9)
    joints = inspect_csv(REAL / "facontidavide__PlotJuggler/fake_joints.csv")
    assert joints.details["time_unit"] == "ns"
    assert joints.topics[0].rate_hz == pytest.approx(1000, rel=0.01)
    assert joints.start_ns == 1486559106139796569  # exact: integer ns are kept as integers
    name0 = next(t for t in joints.topics if t.name == "field.name0")
    assert name0.numeric_fields == [] and name0.note is not None and "joint_0" in name0.note
    gas = inspect_csv(REAL / "zhenwendai__RGP/gas_furnace.csv")
    assert gas.topics[0].type == "Float64" and gas.topics[0].numeric_fields == ["InputGasRate"]
    assert (
        gas.topics[0].note
        == "numbers padded with spaces (' 0.000', ' 0.178', ' 0.339'): read as numbers"
    )
    simple = inspect_csv(REAL / "facontidavide__PlotJuggler/simple.csv")
    assert simple.topics[2].note == "cells holding only spaces (missing): read as numbers"
    assert simple.topics[2].count == 4
    vel = inspect_csv(REAL / "jmscslgroup__bagpy/2016-06-01-14-57-13/-catvehicle-cmd_vel.csv")
    assert vel.topics[0].rate_hz == pytest.approx(5.0, rel=0.01)
    assert vel.topics[-1].note == "all values are NaN"
    cstr = inspect_csv(REAL / "forgi86__sysid-neural-structures-fitting/cstr.dat")
    assert cstr.topics[0].rate_hz == pytest.approx(10.0)  # 0.1 (minutes, per cstr.txt) apart


# --------------------------------------------------------------------------- real files: read


@real
def test_read_silverbox() -> None:
    path = REAL / "forgi86__pytorch-ident/SNLS80mV.csv"
    rows = csv_rows(path)
    assert rows[0] == ["V1", "V2", ""]
    h = 1 / 610.35
    raw = read_csv(path, sig("V1", "V2", dt_=h))
    want = np.array([[float(r[0]), float(r[1])] for r in rows[1:]])
    assert raw.u.size == want.shape[0] == 131072
    np.testing.assert_array_equal(raw.u, want[:, 0])
    np.testing.assert_array_equal(raw.y, want[:, 1])
    np.testing.assert_allclose(np.diff(raw.t), h, rtol=1e-9)


@real
def test_read_dryer_headerless_whitespace() -> None:
    path = REAL / "zhenwendai__RGP/dryer.dat"
    raw = read_csv(path, sig("column_1", "column_2", dt_=0.08))
    want = np.array(ws_rows(path))
    assert raw.u.size == 1000
    np.testing.assert_array_equal(raw.u, want[:, 0])
    np.testing.assert_array_equal(raw.y, want[:, 1])
    assert raw.u[:2].tolist() == [6.41, 3.41]
    assert raw.t[-1] == pytest.approx(999 * 0.08)


@real
def test_read_cstr() -> None:
    path = REAL / "forgi86__sysid-neural-structures-fitting/cstr.dat"
    want = np.array(ws_rows(path))
    assert want.shape == (7500, 4)
    raw = read_csv(path, sig("column_2", "column_3", time="column_1"))
    np.testing.assert_array_equal(raw.t, want[:, 0])
    np.testing.assert_array_equal(raw.u, want[:, 1])
    np.testing.assert_array_equal(raw.y, want[:, 2])
    assert np.all(np.diff(raw.t) > 0)
    raw_t = read_csv(path, sig("column_2", "column_4", dt_=6.0))  # 0.1 min = 6 s
    np.testing.assert_array_equal(raw_t.y, want[:, 3])
    with pytest.raises(LogError, match="does not look like a table"):
        read_csv(path.with_suffix(".txt"), sig("column_2", "column_3", dt_=6.0))


@real
def test_read_cascaded_tanks() -> None:
    path = REAL / "forgi86__sysid-neural-structures-fitting/dataBenchmark.csv"
    rows = csv_rows(path)
    assert rows[0] == ["uEst", "uVal", "yEst", "yVal", "Ts", ""]
    raw = read_csv(path, sig("uEst", "yEst", dt_=4.0))
    assert raw.u.size == 1024  # the blank last line is not a sample
    np.testing.assert_array_equal(raw.u, [float(r[0]) for r in rows[1:]])
    np.testing.assert_array_equal(raw.y, [float(r[2]) for r in rows[1:]])
    val = read_csv(path, sig("uVal", "yVal", dt_=4.0))
    np.testing.assert_array_equal(val.y, [float(r[3]) for r in rows[1:]])


@real
def test_read_plotjuggler_date_strings() -> None:
    path = REAL / "facontidavide__PlotJuggler/simple_parse_timestamp.csv"
    raw = read_csv(path, sig("A", "C", time="timestamp"))
    t0 = dt.datetime(2021, 1, 20, 10, 11, 32, 332000, tzinfo=dt.UTC).timestamp()
    assert raw.t[0] == pytest.approx(t0, abs=1e-6)
    np.testing.assert_allclose(raw.t - raw.t[0], [0.0, 0.2, 0.4, 0.6, 0.61], atol=1e-6)
    rows = csv_rows(path)[1:]
    np.testing.assert_array_equal(raw.u, [fl(r[1]) for r in rows])  # " " → NaN
    np.testing.assert_array_equal(raw.y, [fl(r[3]) for r in rows])
    assert np.isnan(raw.u[0]) and raw.u[1] == 4.0


@real
def test_read_plotjuggler_simple_and_turtle() -> None:
    simple = REAL / "facontidavide__PlotJuggler/simple.csv"
    raw = read_csv(simple, sig("B", "D", time="timestamp"))
    rows = csv_rows(simple)[1:]
    np.testing.assert_array_equal(raw.t, [float(r[0]) for r in rows])
    np.testing.assert_array_equal(raw.u, [fl(r[2]) for r in rows])
    np.testing.assert_array_equal(raw.y, [fl(r[4]) for r in rows])
    turtle = REAL / "facontidavide__PlotJuggler/turtle.csv"
    raw = read_csv(turtle, sig("/turtle1/cmd_vel/linear/x", "/turtle1/cmd_vel/angular/z", "__time"))
    rows = csv_rows(turtle)[1:]
    np.testing.assert_array_equal(raw.t, [float(r[0]) for r in rows])
    np.testing.assert_array_equal(raw.u, [fl(r[4]) for r in rows])  # sparse: NaN where empty
    assert np.all(np.diff(raw.t) >= 0)


@real
def test_read_fake_joints_ns_time() -> None:
    path = REAL / "facontidavide__PlotJuggler/fake_joints.csv"
    rows = csv_rows(path)
    assert rows[0][0] == "%time"
    raw = read_csv(path, sig("field.position0", "field.position1", time="%time"))
    ns = np.array([int(r[0]) for r in rows[1:]])
    np.testing.assert_allclose(raw.t, ns / 1e9, rtol=0, atol=1e-6)
    assert 1.4e9 < raw.t[0] < 1.5e9  # seconds since the epoch (2017-02-08)
    assert np.all(np.diff(raw.t) > 0)
    assert np.median(np.diff(raw.t)) == pytest.approx(1e-3, rel=0.01)
    np.testing.assert_array_equal(raw.u, [float(r[10]) for r in rows[1:]])
    assert raw.u[0] == 5.08752096556  # the single-sample discrepancy with the bag
    stamp = read_csv(path, sig("field.position0", "field.position1", time="field.header.stamp"))
    lag = raw.t - stamp.t  # receive time after the header stamp: 0.05 … 5 ms
    assert lag.min() > 0 and lag.max() < 0.01 and np.median(lag) < 1e-3


@real
def test_read_catvehicle() -> None:
    folder = REAL / "jmscslgroup__bagpy/2016-06-01-14-57-13"
    for name, rate in (("-catvehicle-cmd_vel.csv", 5.0), ("-catvehicle-vel.csv", 20.0)):
        path = folder / name
        rows = csv_rows(path)
        assert rows[0][:2] == ["Time", "linear.x"]
        raw = read_csv(path, sig("linear.x", "angular.z", time="Time"))
        np.testing.assert_array_equal(raw.t, [float(r[0]) for r in rows[1:]])
        np.testing.assert_array_equal(raw.u, [float(r[1]) for r in rows[1:]])
        assert np.all(np.diff(raw.t) >= 0)
        assert 1.46e9 < raw.t[0] < 1.47e9
        assert 1 / np.median(np.diff(raw.t)) == pytest.approx(rate, rel=0.1)
    cmd = read_csv(folder / "-catvehicle-cmd_vel.csv", sig("linear.x", "angular.z", time="Time"))
    assert np.all(np.isnan(cmd.y))  # the literal "nan" strings


@real
def test_read_gas_furnace_padded_numbers() -> None:
    path = REAL / "zhenwendai__RGP/gas_furnace.csv"
    rows = csv_rows(path)[1:]
    raw = read_csv(path, sig("InputGasRate", "CO2", dt_=9.0))
    np.testing.assert_array_equal(raw.u, [float(r[0]) for r in rows])
    np.testing.assert_array_equal(raw.y, [float(r[1]) for r in rows])


# --------------------------------------------------------------------------- synthetic dialects


def test_trailing_comma(tmp_path: Path) -> None:
    p = write(tmp_path, "a.csv", "t,u,y,\n0,1.5,2,\n0.1,3,-4.25,\n\n")
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.t.tolist() == [0.0, 0.1]
    assert raw.u.tolist() == [1.5, 3.0]
    assert raw.y.tolist() == [2.0, -4.25]
    info = inspect_csv(p)
    assert [t.name for t in info.topics] == ["t", "u", "y"]
    assert info.details["rows"] == 2


def test_quoted_header_with_spaces(tmp_path: Path) -> None:
    p = write(tmp_path, "q.csv", '" t "," u [V]", "y"\n0,1,2\n1,3,4\n')
    raw = read_csv(p, sig("u [V]", "y", "t"))
    assert raw.t.tolist() == [0.0, 1.0]
    assert raw.u.tolist() == [1.0, 3.0]
    assert raw.y.tolist() == [2.0, 4.0]
    assert [t.name for t in inspect_csv(p).topics] == ["t", "u [V]", "y"]


def test_bom_and_crlf(tmp_path: Path) -> None:
    p = write(tmp_path, "bom.csv", b"\xef\xbb\xbftime,u,y\r\n0.5,1,2\r\n1.5,3,4\r\n")
    raw = read_csv(p, sig("u", "y", "time"))
    assert raw.t.tolist() == [0.5, 1.5]
    assert raw.y.tolist() == [2.0, 4.0]
    assert inspect_csv(p).topics[0].name == "time"


def test_semicolons(tmp_path: Path) -> None:
    p = write(tmp_path, "s.csv", "t;u;y\n0;1.5;2\n0.01;-3;4e-3\n")
    assert sniff(p).delimiter == ";"
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.t.tolist() == [0.0, 0.01]
    assert raw.u.tolist() == [1.5, -3.0]
    assert raw.y.tolist() == [2.0, 0.004]


def test_semicolons_with_decimal_commas(tmp_path: Path) -> None:
    p = write(tmp_path, "de.csv", "Zeit;Eingang;Ausgang\n0,0;1,5;2,25\n0,1;-3,0;4,0\n")
    d = sniff(p)
    assert d.delimiter == ";" and d.decimal_comma
    raw = read_csv(p, sig("Eingang", "Ausgang", "Zeit"))
    assert raw.t.tolist() == [0.0, 0.1]
    assert raw.u.tolist() == [1.5, -3.0]
    assert raw.y.tolist() == [2.25, 4.0]
    info = inspect_csv(p)
    assert info.details["decimal_comma"] is True and info.details["time_column"] == "Zeit"


def test_comment_lines(tmp_path: Path) -> None:
    text = "# recorded 2024-03-01\n\n# rig 2\nt,u,y\n0,1,2\n# pause\n0.5,3,4\n1.0,5,6\n"
    p = write(tmp_path, "c.csv", text)
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.t.tolist() == [0.0, 0.5, 1.0]
    assert raw.u.tolist() == [1.0, 3.0, 5.0]
    assert raw.y.tolist() == [2.0, 4.0, 6.0]
    # comments only at the top: skipped by line count
    p2 = write(tmp_path, "c2.csv", "# a\n# b\nt,u,y\n0,1,2\n1,3,4\n")
    assert read_csv(p2, sig("u", "y", "t")).u.tolist() == [1.0, 3.0]


def test_commented_header_names_headerless_data(tmp_path: Path) -> None:
    """numpy.savetxt(header="t u y") writes the names as a comment line."""
    p = tmp_path / "np.txt"
    np.savetxt(p, np.array([[0.0, 1.0, 2.0], [0.1, 3.0, 4.0]]), header="t u y")
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.t.tolist() == [0.0, 0.1]
    assert raw.u.tolist() == [1.0, 3.0]
    assert raw.y.tolist() == [2.0, 4.0]
    assert [t.name for t in inspect_csv(p).topics] == ["t", "u", "y"]


def test_whitespace_with_header(tmp_path: Path) -> None:
    p = write(tmp_path, "w.dat", "  time   u\ty \n  0.0   1.5\t-2\n\t0.25  3   4e1  \n")
    d = sniff(p)
    assert d.delimiter == " " and d.header
    raw = read_csv(p, sig("u", "y", "time"))
    assert raw.t.tolist() == [0.0, 0.25]
    assert raw.u.tolist() == [1.5, 3.0]
    assert raw.y.tolist() == [-2.0, 40.0]


def test_whitespace_without_header(tmp_path: Path) -> None:
    text = "   1.0e-01\t   2.5e+00\t\n   2.0e-01\t   -3.5e+00\t\r\n   3.0e-01\t   4.0e+00\t\n"
    p = write(tmp_path, "nohdr.dat", text)
    d = sniff(p)
    assert d.delimiter == " " and not d.header
    raw = read_csv(p, sig("column_2", "column_2", time="column_1"))
    assert raw.t.tolist() == [0.1, 0.2, 0.3]
    assert raw.u.tolist() == [2.5, -3.5, 4.0]
    info = inspect_csv(p)
    assert [t.name for t in info.topics] == ["column_1", "column_2"]
    assert info.details["time_column"] == "column_1"  # the first monotonic column
    with pytest.raises(LogError, match=r"no column 'u' \(columns: column_1, column_2\)"):
        read_csv(p, sig("u", "column_2", dt_=0.1))


def test_headerless_comma(tmp_path: Path) -> None:
    p = write(tmp_path, "h.csv", "0,1,2\n1,3,4\n2,5,6\n")
    raw = read_csv(p, sig("column_2", "column_3", time="column_1"))
    assert raw.t.tolist() == [0.0, 1.0, 2.0]
    assert raw.u.tolist() == [1.0, 3.0, 5.0]
    assert raw.y.tolist() == [2.0, 4.0, 6.0]


def test_tab_separated_keeps_empty_cells(tmp_path: Path) -> None:
    p = write(tmp_path, "t.tsv", "t\tu\ty\n0\t1\t2\n1\t\t4\n2\t5\t6\n")
    assert sniff(p).delimiter == "\t"
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.y.tolist() == [2.0, 4.0, 6.0]
    assert raw.u[0] == 1.0 and np.isnan(raw.u[1]) and raw.u[2] == 5.0


def test_ns_integer_epoch_time(tmp_path: Path) -> None:
    ns = 1_700_000_000_000_000_000 + np.arange(5) * 1_000_000 + np.array([0, 3, 0, 7, 0])
    lines = "".join(f"{n},{k},{2 * k}\n" for k, n in enumerate(ns))
    p = write(tmp_path, "ns.csv", "stamp,u,y\n" + lines)
    raw = read_csv(p, sig("u", "y", "stamp"))
    np.testing.assert_array_equal(raw.t, ns.astype(np.float64) * 1e-9)
    assert raw.t[0] == pytest.approx(1.7e9)
    np.testing.assert_allclose(np.diff(raw.t), 1e-3, atol=1e-6)
    info = inspect_csv(p)
    assert info.details["time_unit"] == "ns"
    assert info.start_ns == int(ns[0]) and info.end_ns == int(ns[-1])
    assert info.topics[0].rate_hz == pytest.approx(1000.0, rel=1e-4)


@pytest.mark.parametrize(("scale", "unit"), [(1_000, "ms"), (1_000_000, "us")])
def test_ms_and_us_epoch_time(tmp_path: Path, scale: int, unit: str) -> None:
    stamps = 1_700_000_000 * scale + np.arange(4) * (scale // 100)  # 100 Hz
    p = write(tmp_path, f"{unit}.csv", "t,u,y\n" + "".join(f"{s},1,2\n" for s in stamps))
    raw = read_csv(p, sig("u", "y", "t"))
    np.testing.assert_allclose(raw.t, stamps / scale, rtol=0, atol=1e-6)
    assert inspect_csv(p).details["time_unit"] == unit


def test_time_unit_from_name(tmp_path: Path) -> None:
    p = write(tmp_path, "ms.csv", "time_ms,u,y\n0,1,2\n10,3,4\n20,5,6\n")
    assert read_csv(p, sig("u", "y", "time_ms")).t.tolist() == [0.0, 0.01, 0.02]
    q = write(tmp_path, "plain.csv", "t,u,y\n0,1,2\n10,3,4\n20,5,6\n")
    assert read_csv(q, sig("u", "y", "t")).t.tolist() == [0.0, 10.0, 20.0]  # seconds by default


def test_integer_counts_since_boot(tmp_path: Path) -> None:
    """PX4-style µs since boot (no epoch) stepping by 4000: read as µs (250 Hz), noted."""
    stamps = 123_456_789 + np.arange(6) * 4000
    p = write(tmp_path, "px4.csv", "timestamp,u,y\n" + "".join(f"{s},1,2\n" for s in stamps))
    raw = read_csv(p, sig("u", "y", "timestamp"))
    np.testing.assert_allclose(raw.t, stamps * 1e-6)
    info = inspect_csv(p)
    assert info.details["time_unit"] == "us"
    note = info.topics[0].note
    assert note is not None and "guess" in note and "signals.time_unit" in note
    assert info.topics[0].rate_hz == pytest.approx(250.0)


def test_declared_time_unit_replaces_the_guess(tmp_path: Path) -> None:
    """signals.time_unit: the same counts read as ns where µs were guessed, and a plain `t`
    column of ms (read as seconds by default) read as ms; date strings refuse it."""
    stamps = 123_456_789 + np.arange(6) * 4000
    p = write(tmp_path, "px4.csv", "timestamp,u,y\n" + "".join(f"{s},1,2\n" for s in stamps))
    raw = read_csv(p, replace(sig("u", "y", "timestamp"), time_unit="ns"))
    np.testing.assert_allclose(raw.t, stamps * 1e-9)
    assert not any("guess" in n for n in raw.notes)
    q = write(tmp_path, "ms.csv", "t,u,y\n0,1,2\n10,3,4\n20,5,6\n")
    assert read_csv(q, replace(sig("u", "y", "t"), time_unit="ms")).t.tolist() == [0.0, 0.01, 0.02]
    d = write(tmp_path, "d.csv", "t,u,y\n2024-03-01T12:00:00Z,1,2\n2024-03-01T12:00:01Z,3,4\n")
    with pytest.raises(LogError, match=r"d\.csv: signals\.time_unit = 'ms'.*date/time strings"):
        read_csv(d, replace(sig("u", "y", "t"), time_unit="ms"))


def test_iso_date_strings(tmp_path: Path) -> None:
    text = (
        "timestamp,u,y\n"
        "2024-03-01T12:00:00Z,1,2\n"
        "2024-03-01T12:00:00.250Z,3,4\n"
        "2024-03-01T12:00:00.5Z,5,6\n"
        "2024-03-01T12:00:01Z,7,8\n"
    )
    p = write(tmp_path, "iso.csv", text)
    raw = read_csv(p, sig("u", "y", "timestamp"))
    t0 = dt.datetime(2024, 3, 1, 12, 0, 0, tzinfo=dt.UTC).timestamp()
    np.testing.assert_allclose(raw.t - t0, [0.0, 0.25, 0.5, 1.0], atol=1e-6)
    assert raw.u.tolist() == [1.0, 3.0, 5.0, 7.0]
    # a space instead of T, an offset, and no zone (taken as UTC)
    q = write(tmp_path, "iso2.csv", "time,u,y\n2024-03-01 14:00:00.5+02:00,1,2\n")
    assert read_csv(q, sig("u", "y", "time")).t[0] == pytest.approx(t0 + 0.5, abs=1e-6)
    r = write(tmp_path, "iso3.csv", "time,u,y\n2024-03-01 12:00:01,1,2\n")
    assert read_csv(r, sig("u", "y", "time")).t[0] == pytest.approx(t0 + 1.0, abs=1e-6)


def test_day_first_dates_when_month_first_fails(tmp_path: Path) -> None:
    text = "time,u,y\n31/01/2024 10:00:00,1,2\n31/01/2024 10:00:02,3,4\n"
    p = write(tmp_path, "eu.csv", text)
    t0 = dt.datetime(2024, 1, 31, 10, 0, 0, tzinfo=dt.UTC).timestamp()
    np.testing.assert_allclose(read_csv(p, sig("u", "y", "time")).t - t0, [0.0, 2.0], atol=1e-6)
    assert inspect_csv(p).details["time_unit"] == "%d/%m/%Y %H:%M:%S%.f"


def test_type_change_after_inference_window(tmp_path: Path) -> None:
    """Integers for 12 000 rows, then a fraction: the whole column is still read."""
    n = 12_000
    lines = [f"{k * 0.001:.3f},{k},1" for k in range(n)] + [f"{n * 0.001:.3f},2.5,1"]
    p = write(tmp_path, "late.csv", "t,u,y\n" + "\n".join(lines) + "\n")
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.u.size == n + 1 and raw.u[-1] == 2.5 and raw.u[100] == 100.0


def test_existing_log_reads_as_before(tmp_path: Path) -> None:
    """A plain polars-written log: same values as polars, truth as text."""
    t = np.arange(50) * 0.001
    df = pl.DataFrame(
        {"t": t, "u": np.sin(t), "y": np.cos(t), "sigma": ["01"] * 50, "x0": t * 2, "x1": t * 3}
    )
    p = tmp_path / "log.csv"
    df.write_csv(p)
    raw = read_csv(p, sig("u", "y", "t", truth="sigma", states=("x0", "x1")))
    back = pl.read_csv(p)
    np.testing.assert_array_equal(raw.t, back["t"].to_numpy())
    np.testing.assert_array_equal(raw.u, back["u"].to_numpy())
    assert raw.truth is not None and raw.truth.to_list() == ["01"] * 50
    assert raw.truth_states is not None and raw.truth_states.shape == (50, 2)
    no_states = read_csv(p, sig("u", "y", "t", truth="sigma", states=("x0",)), with_states=False)
    assert no_states.truth_states is None


def test_glob_characters_in_file_name(tmp_path: Path) -> None:
    p = write(tmp_path, "run[1]*.csv", "t,u,y\n0,1,2\n1,3,4\n")
    assert read_csv(p, sig("u", "y", "t")).u.tolist() == [1.0, 3.0]


def test_latin1_header_is_read(tmp_path: Path) -> None:
    p = write(tmp_path, "l1.csv", "t,u,T_\xb0C\n0,1,2\n1,3,4\n".encode("latin-1"))
    info = inspect_csv(p)
    assert info.details["encoding"].startswith("not UTF-8")
    assert read_csv(p, sig("u", "u", "t")).u.tolist() == [1.0, 3.0]


# ----------------------------------------------------------------------------------- errors


def test_error_non_numeric_column_names_values(tmp_path: Path) -> None:
    p = write(tmp_path, "bad.csv", "t,u,y\n0,1,2\n1,abc,4\n2,3,6\n3,n/a,8\n")
    with pytest.raises(LogError) as err:
        read_csv(p, sig("u", "y", "t"))
    msg = str(err.value)
    assert str(p) in msg and "'u'" in msg and "not numeric" in msg
    assert "row 2: 'abc'" in msg and "row 4: 'n/a'" in msg and "2 of 4" in msg


def test_error_missing_column_lists_columns(tmp_path: Path) -> None:
    p = write(tmp_path, "m.csv", " t , u , yy \n0,1,2\n")
    with pytest.raises(LogError, match=r"no column 'y' \(columns: t, u, yy\)") as err:
        read_csv(p, sig("u", "y", "t"))
    assert str(p) in str(err.value)


def test_error_bad_time_column(tmp_path: Path) -> None:
    p = write(tmp_path, "bt.csv", "t,u,y\nmonday,1,2\ntuesday,3,4\n")
    with pytest.raises(LogError, match="time column 't' holds neither numbers nor date"):
        read_csv(p, sig("u", "y", "t"))


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "empty"),
        (b"   \n\n  \n", "empty"),
        (b"# only\n# comments\n", "only comments"),
        (b"t,u,y\n", "no rows"),
        (
            b"version https://git-lfs.github.com/spec/v1\noid sha256:4d7a21\nsize 12345\n",
            "LFS",
        ),
        (bytes(range(256)) * 40, "binary"),
        ("t,u,y\n0,1,2\n".encode("utf-16"), "UTF-16"),
        (b"\x89PNG\r\n\x1a\n" + bytes(np.random.default_rng(0).integers(0, 256, 4000)), "binary"),
        (b"This file describes\nthe data set and its\ncolumns in a few words.\n", "not look like"),
    ],
)
def test_error_unreadable(tmp_path: Path, content: bytes, match: str) -> None:
    p = write(tmp_path, "x.csv", content)
    with pytest.raises(LogError, match=match) as err:
        read_csv(p, sig("u", "y", "t"))
    assert str(p) in str(err.value) and "\n" not in str(err.value)
    if match != "no rows":  # inspect shows a header-only table (0 rows) without an error
        with pytest.raises(LogError, match=match):
            inspect_csv(p)


def test_inspect_header_only(tmp_path: Path) -> None:
    p = write(tmp_path, "h.csv", "t,u,y\n")
    info = inspect_csv(p)
    assert [t.name for t in info.topics] == ["t", "u", "y"]
    assert info.details["rows"] == 0 and "the table has no rows" in info.notes


def test_sniff_reads_only_the_start(tmp_path: Path) -> None:
    """The dialect comes from the first KiB: a 2 MB file is sniffed without reading it all."""
    p = tmp_path / "big.csv"
    body = "".join(f"{k * 0.001:.3f},{k % 7},{k % 5}\n" for k in range(100_000))
    p.write_text("t,u,y\n" + body)
    d = sniff(p)
    assert d.delimiter == "," and d.header and not d.comments
    with p.open("a") as fh:  # junk at the end does not change the sniffed dialect
        fh.write("#" * 100 + "\n")
    assert sniff(p) == d


def test_whitespace_comments_blank_lines_and_odd_bytes(tmp_path: Path) -> None:
    text = "# DaISy-style data\n\n  t   u   y\n  0   1   2\n\n# gap\n  1   3   4\n  2   5   6\n\n"
    p = write(tmp_path, "c.dat", text)
    raw = read_csv(p, sig("u", "y", "t"))
    assert raw.t[~np.isnan(raw.t)].tolist() == [0.0, 1.0, 2.0]
    assert raw.u[~np.isnan(raw.u)].tolist() == [1.0, 3.0, 5.0]
    # a unit-separator byte in a name takes the slow (regex) path, same values
    q = write(tmp_path, "x1f.dat", "t u\x1fv y\n0 1 2\n1 3 4\n")
    assert read_csv(q, sig("u\x1fv", "y", "t")).y.tolist() == [2.0, 4.0]


def test_excel_sep_hint(tmp_path: Path) -> None:
    p = write(tmp_path, "x.csv", "sep=;\nt;u;y\n0;1;2\n1;3;4\n")
    d = sniff(p)
    assert d.delimiter == ";" and d.skip_lines == 1 and d.header
    assert read_csv(p, sig("u", "y", "t")).y.tolist() == [2.0, 4.0]


def test_inspect_finds_unnamed_date_column(tmp_path: Path) -> None:
    text = "when,label,u,y\n2024-03-01 12:00:00,a,1,2\n2024-03-01 12:00:00.5,b,3,4\n"
    p = write(tmp_path, "d.csv", text)
    info = inspect_csv(p)
    assert info.details["time_column"] == "when"
    assert info.topics[0].rate_hz == pytest.approx(2.0)
    label = info.topics[1]
    assert label.numeric_fields == [] and label.note is not None and "'a'" in label.note
    assert [t.numeric_fields for t in info.topics[2:]] == [["u"], ["y"]]


def test_error_empty_time_column(tmp_path: Path) -> None:
    p = write(tmp_path, "e.csv", "t,u,y\n,1,2\n,3,4\n")
    with pytest.raises(LogError, match="time column 't' holds no values"):
        read_csv(p, sig("u", "y", "t"))
    q = write(tmp_path, "e2.csv", "t,u,y\n0,,2\n1, ,4\n")
    with pytest.raises(LogError, match="column 'u' holds no values"):
        read_csv(q, sig("u", "y", "t"))


def test_excel_tab_hint(tmp_path: Path) -> None:
    p = write(tmp_path, "x.txt", "sep=\t\nt\tu\ty\n0\t1\t2\n")
    assert sniff(p).delimiter == "\t"
    assert read_csv(p, sig("u", "y", "t")).u.tolist() == [1.0]

"""The `slpv` command line (typer CliRunner): outputs, overwrite rules, one-line user errors."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from conftest import SCHEMA_DIR, paper_sim_table, write_toml
from typer.testing import CliRunner, Result

from slpv_cli.cli import app

OUTPUTS = ("summary.json", "timeseries.parquet", "segments.csv", "report.html")


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_user_error(res: Result, *needles: str) -> str:
    """Exit 2, one line, no traceback; the line contains every needle."""
    out = res.output
    assert res.exit_code == 2, f"exit {res.exit_code}: {out}\n{res.exception!r}"
    assert "Traceback" not in out
    lines = [ln for ln in out.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line, got:\n{out}"
    print(lines[0])  # shown with -s
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in: {lines[0]}"
    return lines[0]


@pytest.fixture(scope="module")
def analyzed(
    cli_files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """One `slpv analyze` run on the 20 s paper log; the inputs' bytes before it."""
    out = tmp_path_factory.mktemp("cli_out") / "result"
    before = {k: cli_files[k].read_bytes() for k in ("csv", "config")}
    res = invoke("analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out)
    return {"res": res, "out": out, "before": before}


def test_analyze_succeeds(analyzed: dict[str, Any]) -> None:
    res = analyzed["res"]
    assert res.exit_code == 0, res.output
    for name in OUTPUTS:
        assert (analyzed["out"] / name).is_file(), name
        assert str(analyzed["out"] / name) in res.output
    # no temporary files left behind
    assert sorted(p.name for p in analyzed["out"].iterdir()) == sorted(OUTPUTS)


def test_inputs_untouched(analyzed: dict[str, Any], cli_files: dict[str, Path]) -> None:
    assert analyzed["res"].exit_code == 0
    for key, data in analyzed["before"].items():
        assert cli_files[key].read_bytes() == data, key


def test_summary_json(analyzed: dict[str, Any], cli_files: dict[str, Path]) -> None:
    s = json.loads((analyzed["out"] / "summary.json").read_text())
    assert s["log"]["path"] == str(cli_files["csv"])
    assert s["log"]["samples"] == 20_000
    assert s["log"]["sample_time"] == pytest.approx(0.001)
    assert s["model"] == {"n": 3, "m": 0, "parameters": ["a0", "a1", "a2", "b0"]}
    assert s["filter"]["xi"] == pytest.approx(0.8889, abs=1e-4)
    assert s["bound"]["method"] == "theorem"
    assert [seg["mode"] for seg in s["segments"]] == ["1", "2"]
    assert s["truth"]["accuracy"] >= 0.99
    assert s["switch_count"] == 1


def test_summary_matches_schema(analyzed: dict[str, Any]) -> None:
    schema_path = SCHEMA_DIR / "summary.schema.json"
    if not schema_path.exists():
        pytest.skip("schemas/summary.schema.json is not written yet")
    import jsonschema

    schema = json.loads(schema_path.read_text())
    s = json.loads((analyzed["out"] / "summary.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(s)


def test_timeseries_parquet(analyzed: dict[str, Any], cli_files: dict[str, Path]) -> None:
    ts = pl.read_parquet(analyzed["out"] / "timeseries.parquet")
    s = json.loads((analyzed["out"] / "summary.json").read_text())
    expected = ["t", "u", "y", "theta_a0", "theta_a1", "theta_a2", "theta_b0", "eta1", "sigma_hat"]
    for col in expected:
        assert col in ts.columns, col
    assert ts.height == s["log"]["samples"]
    log = pl.read_csv(cli_files["csv"])
    assert ts.height == log.height  # a regular log: one grid sample per row
    np.testing.assert_allclose(ts["t"].to_numpy(), log["t"].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(ts["u"].to_numpy(), log["u"].to_numpy(), atol=1e-9)
    first = s["window"]["first_valid"]
    assert first == pytest.approx(5.0 + 0.8889, abs=0.002)
    thetas = [c for c in ts.columns if c.startswith("theta_")]
    early = ts.filter(pl.col("t") < first)
    assert early.height > 5000
    for c in thetas:
        assert early[c].null_count() == early.height, c
        assert ts.filter(pl.col("t") == first)[c].null_count() == 0, c
    assert early["sigma_hat"].null_count() == early.height
    late = ts.filter(pl.col("t") > 8.0)
    assert set(late["sigma_hat"].cast(pl.Utf8).drop_nulls().unique().to_list()) == {"1", "2"}
    assert late["theta_b0"].null_count() == 0
    assert ts["sigma_hat"].dtype in (pl.Utf8, pl.String, pl.Categorical, pl.Enum)


def test_segments_csv(analyzed: dict[str, Any]) -> None:
    table = pl.read_csv(analyzed["out"] / "segments.csv", schema_overrides={"mode": pl.Utf8})
    s = json.loads((analyzed["out"] / "summary.json").read_text())
    assert table.columns[:5] == ["reading", "index", "mode", "start", "end"]
    # the offline segments first (with θ and its standard errors), then the causal ones
    assert table["reading"].to_list() == ["offline"] * len(s["offline"]["segments"]) + [
        "causal"
    ] * len(s["segments"])
    for reading, segs in (("offline", s["offline"]["segments"]), ("causal", s["segments"])):
        seg = table.filter(pl.col("reading") == reading)
        assert seg["mode"].to_list() == [x["mode"] for x in segs]
        np.testing.assert_allclose(seg["start"].to_numpy(), [x["start"] for x in segs])
        np.testing.assert_allclose(seg["end"].to_numpy(), [x["end"] for x in segs])
    off = table.filter(pl.col("reading") == "offline")
    for p in s["model"]["parameters"]:
        np.testing.assert_allclose(
            off[f"theta_{p}"].to_numpy(), [x["theta"][p] for x in s["offline"]["segments"]]
        )


def test_no_overwrite_without_force(analyzed: dict[str, Any], cli_files: dict[str, Path]) -> None:
    out = analyzed["out"]
    assert analyzed["res"].exit_code == 0
    stamps = {n: (out / n).stat().st_mtime_ns for n in OUTPUTS}
    data = {n: (out / n).read_bytes() for n in OUTPUTS}
    res = invoke("analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out)
    line = assert_user_error(res, "--force")
    assert any(str(out / n) in line for n in OUTPUTS), line
    for n in OUTPUTS:
        assert (out / n).stat().st_mtime_ns == stamps[n], n
        assert (out / n).read_bytes() == data[n], n


def test_force_and_json(
    cli_files: dict[str, Path], tmp_path: Path, analyzed: dict[str, Any]
) -> None:
    out = tmp_path / "again"
    shutil.copytree(analyzed["out"], out)
    (out / "summary.json").write_text("{}")
    before = {k: cli_files[k].read_bytes() for k in ("csv", "config")}
    res = invoke(
        "analyze",
        cli_files["csv"],
        "--config",
        cli_files["config"],
        "--out",
        out,
        "--force",
        "--json",
    )
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    written = json.loads((out / "summary.json").read_text())
    assert printed == written
    assert written["log"]["samples"] == 20_000
    # the same analysis as the first run (only the output folder differs)
    first = json.loads((analyzed["out"] / "summary.json").read_text())
    assert written["segments"] == first["segments"]
    assert written["delta"] == first["delta"]
    for k, data in before.items():
        assert cli_files[k].read_bytes() == data


# ------------------------------------------------------------------------------- user errors


def small_csv(path: Path, t: np.ndarray, u: np.ndarray, y: np.ndarray, **extra: Any) -> Path:
    pl.DataFrame({"t": t, "u": u, "y": y, **extra}).write_csv(path, float_precision=9)
    return path


def analyze_error(log: Path, config: Path, out: Path, *needles: str) -> str:
    before = log.read_bytes() if log.is_file() else None
    res = invoke("analyze", log, "--config", config, "--out", out)
    line = assert_user_error(res, *needles)
    if before is not None:
        assert log.read_bytes() == before
    assert not (out / "summary.json").exists()
    return line


def test_missing_log(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "nope.csv"
    analyze_error(log, cli_files["config"], tmp_path / "o", str(log))


def test_missing_config(cli_files: dict[str, Path], tmp_path: Path) -> None:
    cfg = tmp_path / "nope.toml"
    analyze_error(cli_files["csv"], cfg, tmp_path / "o", str(cfg))


def test_config_schema_error(cli_files: dict[str, Path], tmp_path: Path) -> None:
    text = cli_files["config"].read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("window = 5.0", 'window = "5"'))
    analyze_error(cli_files["csv"], bad, tmp_path / "o", "identification.window")


def test_csv_missing_column(cli_files: dict[str, Path], tmp_path: Path) -> None:
    t = np.arange(10_000) * 0.001
    log = tmp_path / "cols.csv"
    pl.DataFrame({"t": t, "u": np.sin(t), "yy": np.cos(t), "sigma": ["1"] * t.size}).write_csv(log)
    line = analyze_error(log, cli_files["config"], tmp_path / "o", "'y'")
    for col in ("t", "u", "yy"):
        assert col in line.split("columns")[-1], line


def test_csv_missing_column_with_units(cli_files: dict[str, Path], tmp_path: Path) -> None:
    """Column names with units in brackets (common in real logs) are listed as they are."""
    t = np.arange(10_000) * 0.001
    log = tmp_path / "units.csv"
    pl.DataFrame({"t": t, "u[V]": np.sin(t), "y[m]": np.cos(t), "sigma": ["1"] * t.size}).write_csv(
        log
    )
    analyze_error(log, cli_files["config"], tmp_path / "o", "'u'", "u[V]", "y[m]")


def test_time_backwards(cli_files: dict[str, Path], tmp_path: Path) -> None:
    t = np.arange(10_000) * 0.001
    t[500], t[501] = t[501], t[500]  # 0.501 then 0.5
    log = small_csv(tmp_path / "back.csv", t, np.sin(t), np.cos(t), sigma=["1"] * t.size)
    line = analyze_error(log, cli_files["config"], tmp_path / "o", "backwards")
    assert "0.5" in line and "501" in line, line
    assert "np.float64" not in line, "numpy reprs leak into the message"


def test_log_too_short(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = pl.read_csv(cli_files["csv"]).filter(pl.col("t") < 3.0)
    path = tmp_path / "short.csv"
    log.write_csv(path)
    line = analyze_error(path, cli_files["config"], tmp_path / "o", "T + ξ")
    assert "3" in line


def test_constant_input(cli_files: dict[str, Path], tmp_path: Path) -> None:
    t = np.arange(20_000) * 0.001
    log = small_csv(
        tmp_path / "const.csv", t, np.full(t.size, 1.5), np.full(t.size, 0.7), sigma=["1"] * t.size
    )
    line = analyze_error(log, cli_files["config"], tmp_path / "o")
    assert "not exciting" in line or "not excited" in line, line


def test_empty_file(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "empty.csv"
    log.write_bytes(b"")
    analyze_error(log, cli_files["config"], tmp_path / "o", "empty")


def test_header_only(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "header.csv"
    log.write_text("t,u,y,sigma\n")
    analyze_error(log, cli_files["config"], tmp_path / "o", "no rows")


def test_lfs_pointer(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "lfs.csv"
    log.write_text(
        "version https://git-lfs.github.com/spec/v1\n"
        "oid sha256:4d7a214614ab2935c943f9e0ff69d22eadbb8f32b1258daaa5e2ca24d17e2393\n"
        "size 12345\n"
    )
    analyze_error(log, cli_files["config"], tmp_path / "o", "LFS")


def test_output_is_a_file(cli_files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "file"
    out.write_text("x")
    res = invoke("analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out)
    assert_user_error(res, str(out))
    assert out.read_text() == "x"


# ------------------------------------------------------------------------------- simulate


@pytest.fixture
def sim_config(tmp_path: Path, paper_doc_base: dict[str, Any]) -> Path:
    doc = copy.deepcopy(paper_doc_base)
    doc["simulation"] = paper_sim_table(
        paper_doc_base,
        duration=4.0,
        sample_time=0.002,
        schedule=[{"start": 0.0, "mode": "1"}, {"start": 2.0, "mode": "2"}],
    )
    return write_toml(tmp_path / "sim.toml", doc)


def test_simulate_writes_truth(sim_config: Path, tmp_path: Path) -> None:
    out = tmp_path / "log.csv"
    before = sim_config.read_bytes()
    res = invoke("simulate", sim_config, "--out", out)
    assert res.exit_code == 0, res.output
    assert str(out) in res.output
    df = pl.read_csv(out, schema_overrides={"sigma": pl.Utf8})
    for col in ("t", "u", "y", "sigma", "rho", "x0", "x1", "x2"):
        assert col in df.columns, col
    assert df.height == 2000
    np.testing.assert_allclose(df["t"].to_numpy(), np.arange(2000) * 0.002, atol=1e-9)
    assert df["sigma"].to_list()[:1000] == ["1"] * 1000
    assert df["sigma"].to_list()[1000:] == ["2"] * 1000
    np.testing.assert_allclose(df["rho"].to_numpy(), np.sin(0.1047 * df["t"].to_numpy()), atol=1e-6)
    u = 3 * sum(np.sin(w * df["t"].to_numpy()) for w in (10, 1, 0.1, 0.01))
    np.testing.assert_allclose(df["u"].to_numpy(), u, atol=1e-6)  # printed to ≥ 6 decimals
    assert sim_config.read_bytes() == before


def test_simulate_refuses_overwrite(sim_config: Path, tmp_path: Path) -> None:
    out = tmp_path / "log.csv"
    out.write_text("keep me\n")
    stamp = out.stat().st_mtime_ns
    res = invoke("simulate", sim_config, "--out", out)
    assert_user_error(res, str(out), "--force")
    assert out.read_text() == "keep me\n"
    assert out.stat().st_mtime_ns == stamp
    res = invoke("simulate", sim_config, "--out", out, "--force")
    assert res.exit_code == 0, res.output
    assert pl.read_csv(out).height == 2000


def test_simulate_without_simulation_table(tmp_path: Path, paper_doc_base: dict[str, Any]) -> None:
    doc = {k: v for k, v in copy.deepcopy(paper_doc_base).items() if k != "simulation"}
    cfg = write_toml(tmp_path / "nosim.toml", doc)
    res = invoke("simulate", cfg, "--out", tmp_path / "x.csv")
    assert_user_error(res, "[simulation]")
    assert not (tmp_path / "x.csv").exists()


def test_simulate_bad_schedule(sim_config: Path, tmp_path: Path) -> None:
    text = sim_config.read_text().replace('mode = "2"', 'mode = "nine"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert_user_error(invoke("simulate", bad, "--out", tmp_path / "x.csv"), "nine")


def test_time_unit_on_a_message_log_is_refused_before_reading(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parent.parent / "sample_logs"
    text = (root / "paper_example_mcap.toml").read_text(encoding="utf-8")
    assert text.count("[signals]\n") == 1
    cfg = tmp_path / "unit.toml"
    cfg.write_text(text.replace("[signals]\n", '[signals]\ntime_unit = "ms"\n'), encoding="utf-8")
    res = invoke("analyze", root / "paper_example.mcap", "--config", cfg, "--out", tmp_path / "o")
    assert_user_error(res, str(cfg), "signals.time_unit = 'ms'", "message log")
    assert not (tmp_path / "o").exists()

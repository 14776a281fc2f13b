"""The Python API (issue 10): `slpv.analyze` / `inspect` / `synth` give what the CLI writes and
prints, a config may be a dict, user errors raise SlpvError subclasses (never exit), and
`Result.write` follows the CLI's no-overwrite rules."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import polars as pl
import pytest
from typer.testing import CliRunner, Result

import slpv_cli as slpv
from slpv_cli.cli import app

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_logs"
CSV = SAMPLE / "paper_example.csv"
TOML = SAMPLE / "paper_example.toml"


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("api") / "cli"
    res = invoke("analyze", CSV, "--config", TOML, "--out", out, "--quiet")
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def api_run() -> slpv.Result:
    return slpv.analyze(CSV, config=TOML)


def read_segments(path: Path) -> pl.DataFrame:
    return pl.read_csv(path, schema_overrides={"mode": pl.Utf8})


def test_analyze_equals_the_cli(cli_run: Path, api_run: slpv.Result) -> None:
    r = api_run
    assert r.summary == json.loads((cli_run / "summary.json").read_text())
    assert r.timeseries.equals(pl.read_parquet(cli_run / "timeseries.parquet"), null_equal=True)
    assert r.timeseries.columns[:4] == ["t", "u", "y", "theta_a0"]
    assert r.segments.equals(read_segments(cli_run / "segments.csv"))
    causal = r.segments.filter(pl.col("reading") == "causal")
    assert causal["mode"].to_list() == ["1", "2", "1", "2"]
    assert r.outputs == ["timeseries.parquet", "segments.csv", "report.html", "summary.json"]


def test_write_gives_the_cli_files_and_never_overwrites(
    cli_run: Path, api_run: slpv.Result, tmp_path: Path
) -> None:
    out = tmp_path / "api"
    written = api_run.write(out)
    assert [p.name for p in written] == api_run.outputs
    for name in ("summary.json", "segments.csv", "report.html"):
        assert (out / name).read_bytes() == (cli_run / name).read_bytes(), name
    assert pl.read_parquet(out / "timeseries.parquet").equals(
        pl.read_parquet(cli_run / "timeseries.parquet"), null_equal=True
    )
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(slpv.OutputError, match="exists; pass --force"):
        api_run.write(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing touched
    (out / "summary.json").write_text("{}")
    api_run.write(out, overwrite=True)
    assert json.loads((out / "summary.json").read_text()) == api_run.summary
    (tmp_path / "file").write_text("x")
    with pytest.raises(slpv.OutputError, match="is not a folder"):
        api_run.write(tmp_path / "file")


def test_write_never_overwrites_an_input(tmp_path: Path, paper_doc_base: dict[str, Any]) -> None:
    log = tmp_path / "segments.csv"  # a log named like an output, in the output folder
    log.write_bytes(CSV.read_bytes())
    r = slpv.analyze(log, config=TOML, report=False)
    with pytest.raises(slpv.OutputError, match="is one of the inputs"):
        r.write(tmp_path, overwrite=True)
    assert log.read_bytes() == CSV.read_bytes()


def test_config_as_a_dict(api_run: slpv.Result, paper_doc_base: dict[str, Any]) -> None:
    doc = copy.deepcopy(paper_doc_base)
    r = slpv.analyze(CSV, config=doc)
    want = copy.deepcopy(api_run.summary)
    want["config"] = "(config dict)"
    assert r.summary == want
    assert r.timeseries.equals(api_run.timeseries, null_equal=True)
    assert doc == paper_doc_base  # the caller's dict is not modified
    # the dict is what is used: tuples are arrays, and a fixed δ shows in the result
    doc["bound"] = {"method": "fixed", "delta": 0.25}
    doc["modes"][0]["a0"] = tuple(doc["modes"][0]["a0"])
    r = slpv.analyze(CSV, config=doc, report=False)
    assert r.summary["delta"] == 0.25
    assert r.summary["bound"]["method"] == "fixed"
    assert r.outputs == ["timeseries.parquet", "segments.csv", "summary.json"]


def test_user_errors_raise_the_projects_exceptions(
    tmp_path: Path, paper_doc_base: dict[str, Any]
) -> None:
    with pytest.raises(slpv.LogError, match="no such file"):
        slpv.analyze(tmp_path / "missing.csv", config=TOML)
    with pytest.raises(slpv.ConfigError, match="no such config file"):
        slpv.analyze(CSV, config=tmp_path / "missing.toml")
    bad = copy.deepcopy(paper_doc_base)
    bad["filter"]["colour"] = "blue"
    with pytest.raises(slpv.ConfigError, match=r"^\(config dict\): filter: unknown key"):
        slpv.analyze(CSV, config=bad)
    short = tmp_path / "short.csv"
    short.write_text("\n".join(CSV.read_text().splitlines()[:200]) + "\n")
    with pytest.raises(slpv.DataError, match="the analysis needs more than"):
        slpv.analyze(short, config=TOML)
    infeasible = copy.deepcopy(paper_doc_base)
    infeasible["observer"] = {"design": "paper", "delta_A": 3.1}
    with pytest.raises(slpv.InfeasibleError, match="largest"):
        slpv.synth(infeasible)
    with pytest.raises(slpv.ConfigError, match="design"):
        slpv.synth(TOML, design="best")
    for err in (slpv.LogError, slpv.ConfigError, slpv.DataError, slpv.InfeasibleError):
        assert issubclass(err, slpv.SlpvError)


def test_inspect_equals_inspect_json() -> None:
    for log in (CSV, SAMPLE / "paper_example.mcap"):
        res = invoke("inspect", log, "--json")
        assert res.exit_code == 0, res.output
        assert slpv.inspect(log) == json.loads(res.output)


def untimed(gains: dict[str, Any]) -> dict[str, Any]:
    """A gains document without the solver's wall times (the only part that varies)."""
    out = copy.deepcopy(gains)
    for mode in out["modes"]:
        mode.pop("solve_time_s")
    return out


def test_synth_equals_gains_json_and_feeds_analyze(tmp_path: Path) -> None:
    res = invoke("synth", "--config", TOML, "--out", tmp_path / "GAINS.json")
    assert res.exit_code == 0, res.output
    gains = slpv.synth(TOML)
    assert untimed(gains) == untimed(json.loads((tmp_path / "GAINS.json").read_text()))
    slpv.synth(TOML, out=tmp_path / "again.json")
    assert untimed(json.loads((tmp_path / "again.json").read_text())) == untimed(gains)
    with pytest.raises(slpv.OutputError):
        slpv.synth(TOML, out=tmp_path / "again.json")
    by_path = slpv.analyze(CSV, config=TOML, gains=tmp_path / "GAINS.json", report=False)
    by_dict = slpv.analyze(CSV, config=TOML, gains=gains, report=False)
    assert "x_hat_0" in by_dict.timeseries.columns
    assert by_dict.timeseries.equals(by_path.timeseries, null_equal=True)
    assert by_dict.summary["observer"] == by_path.summary["observer"]
    res = invoke(
        "analyze", CSV, "--config", TOML, "--gains", tmp_path / "GAINS.json",
        "--out", tmp_path / "cli", "--no-report", "--quiet",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert by_path.summary == json.loads((tmp_path / "cli" / "summary.json").read_text())


def test_message_log_result_and_analyze_many(tmp_path: Path) -> None:
    mcap = SAMPLE / "paper_example.mcap"
    cfg = tomllib.loads((SAMPLE / "paper_example_mcap.toml").read_text())
    r = slpv.analyze(mcap, config=cfg, report=False)
    assert r.outputs == ["timeseries.parquet", "segments.csv", "annotated.mcap", "summary.json"]
    assert r.write(tmp_path / "one")[2].stat().st_size > 0
    doc = slpv.analyze_many([mcap, mcap], config=cfg, out=tmp_path / "many", report=False)
    assert [row["folder"] for row in doc["logs"]] == ["paper_example_mcap", "paper_example_mcap_2"]
    assert doc == json.loads((tmp_path / "many" / "index.json").read_text())
    got = json.loads((tmp_path / "many" / "paper_example_mcap" / "summary.json").read_text())
    assert got == r.summary


def test_importing_the_package_stays_light() -> None:
    """`import slpv_cli` (every command does) loads the API only when it is used."""
    code = (
        "import sys, slpv_cli as s; assert 'polars' not in sys.modules, 'polars'; "
        "assert 'numba' not in sys.modules, 'numba'; assert callable(s.analyze); s.Result; "
        "assert 'polars' in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

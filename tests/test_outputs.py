"""Issue 5 outputs: report.html on every run (--no-report skips it), annotated.mcap for message
logs (--annotate for CSV) decoded with the mcap library's stock reader, progress lines, --quiet,
and several logs at once with an index."""

from __future__ import annotations

import itertools
import json
import shutil
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner, Result

from slpv_cli.cli import app

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_logs"


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def read_annotated(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    out: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    with path.open("rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            assert channel.message_encoding == "json" and schema is not None
            assert schema.encoding == "jsonschema"
            json.loads(schema.data)
            out[channel.topic].append((message.log_time, json.loads(message.data)))
    return out


@pytest.fixture(scope="module")
def mcap_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mcap") / "run"
    res = invoke(
        "analyze", SAMPLE / "paper_example.mcap", "--config", SAMPLE / "paper_example_mcap.toml",
        "--out", out,
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    return out


def test_message_log_run_writes_report_and_annotated_mcap(mcap_run: Path) -> None:
    summary = json.loads((mcap_run / "summary.json").read_text())
    assert summary["outputs"] == [
        "timeseries.parquet", "segments.csv", "report.html", "annotated.mcap", "summary.json"
    ]  # fmt: skip
    page = (mcap_run / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<svg" in page
    assert f"{summary['delta']:.6g}" in page


def test_annotated_mcap_holds_the_estimates_on_the_logs_own_stamps(mcap_run: Path) -> None:
    topics = read_annotated(mcap_run / "annotated.mcap")
    assert set(topics) == {"/slpv/u", "/slpv/y", "/slpv/theta", "/slpv/mode", "/slpv/mode_offline"}
    ts = pl.read_parquet(mcap_run / "timeseries.parquet")
    summary = json.loads((mcap_run / "summary.json").read_text())
    # the sample MCAP's stamps start at 1.7e9 s (ns), every 1 ms: 100 Hz here
    u = topics["/slpv/u"]
    assert len(u) == 6000
    stamps = np.array([s for s, _ in u])
    assert stamps[0] == 1_700_000_000 * 10**9
    assert np.all(np.diff(stamps) == 10_000_000)
    k = np.arange(0, ts.height, 10)
    np.testing.assert_allclose([m["value"] for _, m in u], ts["u"].to_numpy()[k], rtol=1e-12)
    theta = topics["/slpv/theta"]
    got = np.array([np.nan if m["a0"] is None else m["a0"] for _, m in theta])
    want = ts["theta_a0"].to_numpy()[k]
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got[~np.isnan(got)], want[~np.isnan(want)], rtol=1e-12)
    # every switch of σ̂ is there at its exact sample, with its segment index
    modes = topics["/slpv/mode"]
    changes = [(s, m) for (s0, m0), (s, m) in itertools.pairwise(modes) if m["mode"] != m0["mode"]]
    starts = [round(seg["start"] * 1e9) + 1_700_000_000 * 10**9 for seg in summary["segments"]]
    assert [s for s, _ in changes] == starts
    assert [m["segment"] for _, m in changes] == list(range(len(starts)))
    assert {m["status"] for _, m in modes} >= {"no_window", "assigned"}
    # the offline reading too: every change at its exact sample, with its offline segment
    off = topics["/slpv/mode_offline"]
    changes = [(s, m) for (s0, m0), (s, m) in itertools.pairwise(off) if m["mode"] != m0["mode"]]
    starts = [
        round(seg["start"] * 1e9) + 1_700_000_000 * 10**9 for seg in summary["offline"]["segments"]
    ][1:]
    assert [s for s, _ in changes] == starts
    assert [m["segment"] for _, m in changes] == list(range(1, len(starts) + 1))
    assert any(m["in_switch_interval"] for _, m in off)


def test_csv_run_annotates_only_on_request(tmp_path: Path) -> None:
    base = ["analyze", SAMPLE / "paper_example.csv", "--config", SAMPLE / "paper_example.toml"]
    res = invoke(*base, "--out", tmp_path / "a", "--no-report")
    assert res.exit_code == 0, res.output
    assert not (tmp_path / "a" / "annotated.mcap").exists()
    assert not (tmp_path / "a" / "report.html").exists()
    res = invoke(*base, "--out", tmp_path / "b", "--annotate")
    assert res.exit_code == 0, res.output
    topics = read_annotated(tmp_path / "b" / "annotated.mcap")
    assert topics["/slpv/u"][0][0] == 0  # the CSV's own time base: t = 0 s
    assert (tmp_path / "b" / "report.html").exists()


def test_progress_is_plain_without_a_tty_and_silent_with_quiet(tmp_path: Path) -> None:
    base = ["analyze", SAMPLE / "paper_example.csv", "--config", SAMPLE / "paper_example.toml"]
    res = invoke(*base, "--out", tmp_path / "a", "--no-report", "--progress")
    assert res.exit_code == 0, res.output
    for stage in ("reading paper_example.csv:", "windowed least squares:", "Algorithm 1:"):
        assert stage in res.output
    assert "\x1b[" not in res.output  # no terminal control codes in a log file
    res = invoke(*base, "--out", tmp_path / "b", "--no-report", "--quiet", "--progress")
    assert res.exit_code == 0 and res.output == ""
    # a small log (< 16 MB) shows no progress by default: the closing summary only
    res = invoke(*base, "--out", tmp_path / "c", "--no-report")
    assert res.exit_code == 0 and "windowed least squares:" not in res.output


def test_several_logs_give_one_folder_each_and_an_index(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(SAMPLE / "paper_example.csv", logs / "run1.csv")
    shutil.copy(SAMPLE / "paper_example.csv", logs / "run2.csv")
    (logs / "run3.csv").write_text("t,u,y,sigma\n", encoding="utf-8")  # no rows: fails alone
    out = tmp_path / "out"
    res = invoke(
        "analyze", str(logs / "run*.csv"), "--config", SAMPLE / "paper_example.toml",
        "--out", out, "--no-report", "--quiet",
    )  # fmt: skip
    assert res.exit_code == 2
    assert "1 of 3 logs failed" in res.output
    index = json.loads((out / "index.json").read_text())
    assert [r["ok"] for r in index["logs"]] == [True, True, False]
    assert "no rows" in index["logs"][2]["error"]
    for r in index["logs"][:2]:
        summary = json.loads((out / r["folder"] / "summary.json").read_text())
        assert r["switch_count"] == summary["switch_count"] == 3
        assert r["time_in_mode"] == summary["time_fraction"]["modes"]
        assert r["accuracy"] >= 0.99
    page = (out / "index.html").read_text()
    assert "run1.csv" in page and "no rows" in page

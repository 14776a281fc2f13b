"""Logs that used to be read quietly wrong or with an unclear message (issue 12, item 6): each
now gives a warning with a correct result, or one clear line."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from fuzzing import time_limit
from test_cli import assert_user_error, invoke

ROOT = Path(__file__).resolve().parent.parent
BAG, BAG_TOML = (
    ROOT / "sample_logs" / "paper_example_ros2",
    ROOT / "sample_logs" / "paper_example_ros2.toml",
)


def analyze_json(log: Path, config: Path, out: Path) -> dict:
    res = invoke("analyze", log, "--config", config, "--out", out, "--no-report")
    assert res.exit_code == 0, res.output
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def reference(cli_files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict:
    return analyze_json(cli_files["csv"], cli_files["config"], tmp_path_factory.mktemp("ref") / "r")


def lines_of(cli_files: dict[str, Path]) -> list[bytes]:
    data = cli_files["csv"].read_bytes()
    assert data.endswith(b"\n")
    return data[:-1].split(b"\n")


def test_csv_cut_mid_line_is_said(cli_files: dict[str, Path], tmp_path: Path) -> None:
    lines = lines_of(cli_files)
    kept = b"\n".join(lines[:15_001])  # header + 15,000 rows
    log = tmp_path / "cut.csv"
    log.write_bytes(kept + b"\n" + lines[15_001][:14])  # the next row cut after 14 bytes
    summary = analyze_json(log, cli_files["config"], tmp_path / "r")
    assert summary["log"]["raw_samples"] == 15_000
    assert any("looks cut short" in w and "that row is skipped" in w for w in summary["warnings"])


def test_csv_without_final_line_break_is_noted(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "noeol.csv"
    log.write_bytes(cli_files["csv"].read_bytes()[:-1])
    summary = analyze_json(log, cli_files["config"], tmp_path / "r")
    assert summary["log"]["raw_samples"] == 20_000
    assert any("does not end with a line break" in w for w in summary["warnings"])


def test_two_columns_of_the_same_name(cli_files: dict[str, Path], tmp_path: Path) -> None:
    lines = lines_of(cli_files)
    log = tmp_path / "dup.csv"
    log.write_bytes(b"\n".join([lines[0] + b",y"] + [ln + b",0.5" for ln in lines[1:]]) + b"\n")
    header = lines[0].decode().split(",")
    res = invoke("analyze", log, "--config", cli_files["config"], "--out", tmp_path / "r")
    assert_user_error(res, "2 columns 'y'", f"columns {header.index('y') + 1}, {len(header) + 1}")


def test_empty_signal_name(cli_files: dict[str, Path], tmp_path: Path) -> None:
    text = cli_files["config"].read_text().replace('y = "y"', 'y = ""')
    assert 'y = ""' in text
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    res = invoke("analyze", cli_files["csv"], "--config", cfg, "--out", tmp_path / "r")
    assert_user_error(res, "signals.y", "non-empty")


def test_trailing_end_of_log_row(
    cli_files: dict[str, Path], tmp_path: Path, reference: dict
) -> None:
    log = tmp_path / "footer.csv"
    log.write_bytes(cli_files["csv"].read_bytes() + b"END OF LOG\n")
    summary = analyze_json(log, cli_files["config"], tmp_path / "r")
    assert any("'END OF LOG'" in w and "skipped" in w for w in summary["warnings"])
    assert summary["log"]["raw_samples"] == 20_000
    assert summary["segments"] == reference["segments"]
    assert summary["delta"] == pytest.approx(reference["delta"], rel=1e-9)


def test_cr_only_line_endings(cli_files: dict[str, Path], tmp_path: Path, reference: dict) -> None:
    log = tmp_path / "mac.csv"
    log.write_bytes(cli_files["csv"].read_bytes().replace(b"\n", b"\r"))
    summary = analyze_json(log, cli_files["config"], tmp_path / "r")
    assert any("lone CR" in w for w in summary["warnings"])
    assert summary["segments"] == reference["segments"]
    assert summary["delta"] == pytest.approx(reference["delta"], rel=1e-9)
    res = invoke("inspect", log, "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["details"]["rows"] == 20_000 and info["details"]["time_column"] == "t"


def test_damaged_metadata_yaml_is_one_line(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(BAG, bag)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [5\n   : :\n")
    for args in (["inspect", bag], ["analyze", bag, "--config", BAG_TOML, "--out", tmp_path / "r"]):
        assert_user_error(invoke(*args), "metadata.yaml", "not valid YAML", "line 3")


def test_sparse_csv_is_named(cli_files: dict[str, Path], tmp_path: Path) -> None:
    log = tmp_path / "sparse.csv"
    shutil.copy(cli_files["csv"], log)
    os.truncate(log, 10 * 1024**3)  # 10 GB, a hole of zeros after the data (sparse: no disk)
    for args in (
        ["inspect", log],
        ["analyze", log, "--config", cli_files["config"], "--out", tmp_path / "r"],
    ):
        assert_user_error(invoke(*args), str(log), "NUL bytes", "(10.7 GB)")


def test_inspect_wide_csv(tmp_path: Path) -> None:
    width = 20_000
    log = tmp_path / "wide.csv"
    rows = [",".join(f"c{i}" for i in range(width))]
    rows += [",".join(str(k + 0.5 * i) for i in range(width)) for k in range(5)]
    log.write_text("\n".join(rows) + "\n")
    res = invoke("inspect", log, "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["details"]["columns"] == width and len(info["topics"]) == width
    assert info["topics"][-1]["name"] == f"c{width - 1}" and info["topics"][-1]["count"] == 5
    res = invoke("inspect", log)
    assert res.exit_code == 0
    assert f"c{width - 1}  [Float64]" in res.output  # nothing truncated


def test_log_too_short_to_judge_accuracy(cli_files: dict[str, Path], tmp_path: Path) -> None:
    """Found by the fuzzing suite: a log that ends within T + ξ + ζ of its start has no sample
    to judge σ̂ against the truth; the terminal summary printed None * 100 (a TypeError)."""
    lines = lines_of(cli_files)
    log = tmp_path / "short.csv"
    log.write_bytes(b"\n".join(lines[: 5_892 + 1]) + b"\n")  # t = 0 … 5.891 s
    res = invoke("analyze", log, "--config", cli_files["config"], "--out", tmp_path / "r")
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["truth"]["accuracy"] is None
    assert "accuracy" in res.output and "— outside" in res.output


def test_sqlite_bag_with_a_huge_message_id(fuzz_logs: dict, tmp_path: Path) -> None:
    """Found by the fuzzing suite: message ids need not be dense; one huge id made the reader
    step through 2**20-id ranges for ever. Now it skips to the next id, and reads all."""
    import sqlite3

    bag = tmp_path / "bag"
    shutil.copytree(fuzz_logs["ros2_sqlite3"].log, bag)
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:
        (count,) = con.execute("SELECT count(*) FROM messages").fetchone()
        con.execute(
            "UPDATE messages SET id = 4000000000000000 WHERE id = (SELECT max(id) FROM messages)"
        )
    with time_limit(60):
        res = invoke("inspect", bag, "--json")
    assert res.exit_code == 0, res.output
    assert sum(t["count"] for t in json.loads(res.stdout)["topics"]) == count
    with time_limit(60):
        summary = analyze_json(bag, fuzz_logs["ros2_sqlite3"].config, tmp_path / "r")
    assert summary["log"]["raw_samples"] == 1400

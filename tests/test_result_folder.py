"""One run's result per folder, outputs that cannot be written, and bugs (issue 12): a crash
or a different input format never leaves a mixed folder; an OS error is one line naming the
path; an unexpected exception is one line saying it is a bug, exit 3, with the traceback saved."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import polars as pl
import pytest
from test_cli import assert_user_error, invoke

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_logs"
MCAP, MCAP_TOML = SAMPLE / "paper_example.mcap", SAMPLE / "paper_example_mcap.toml"
BAG, BAG_TOML = SAMPLE / "paper_example_ros2", SAMPLE / "paper_example_ros2.toml"


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def no_staging_left(folder: Path) -> None:
    assert not [p for p in folder.parent.iterdir() if ".staging-" in p.name]


@pytest.fixture(scope="module")
def mcap_result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mcap_result") / "r"
    res = invoke("analyze", MCAP, "--config", MCAP_TOML, "--out", out)
    assert res.exit_code == 0, res.output
    assert (out / "annotated.mcap").is_file()
    return out


def test_force_with_another_format_leaves_one_result(
    mcap_result: Path, cli_files: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "r"
    shutil.copytree(mcap_result, out)
    (out / "notes.txt").write_text("mine")  # not an slpv output: left alone
    res = invoke(
        "analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out, "--force"
    )
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["log"]["format"] == "csv"
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([*summary["outputs"], "notes.txt"])  # no annotated.mcap of the MCAP run
    assert (out / "notes.txt").read_text() == "mine"
    no_staging_left(out)


def test_crash_while_writing_leaves_the_earlier_result(
    mcap_result: Path, cli_files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "r"
    shutil.copytree(mcap_result, out)
    before = snapshot(out)

    def broken(*_args: object) -> str:
        raise TypeError("float() argument must be a real number, not 'NoneType'")

    monkeypatch.setattr("slpv_cli.report.html_report.render_report", broken)
    res = invoke(
        "analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out, "--force"
    )
    assert res.exit_code == 3, res.output
    line = res.output.strip()
    assert "\n" not in line and "bug" in line and "TypeError" in line
    trace = Path(re.search(r"traceback in (\S+\.txt)", line).group(1))  # type: ignore[union-attr]
    text = trace.read_text()
    assert "Traceback (most recent call last)" in text and "in broken" in text
    trace.unlink()
    assert snapshot(out) == before, "the earlier result must be untouched"
    no_staging_left(out)


def test_multi_log_result_replaced_whole(cli_files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "many"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    shutil.copy(cli_files["csv"], a)
    shutil.copy(cli_files["csv"], b)
    res = invoke("analyze", a, b, "--config", cli_files["config"], "--out", out, "--no-report")
    assert res.exit_code == 0, res.output
    assert (out / "a_csv" / "summary.json").is_file() and (out / "b_csv" / "summary.json").is_file()
    res = invoke("analyze", a, "--config", cli_files["config"], "--out", out, "--force")
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == sorted(summary["outputs"])


def test_empty_out_refused(cli_files: dict[str, Path], tmp_path: Path) -> None:
    for args in (
        ["analyze", cli_files["csv"], "--config", cli_files["config"], "--out", ""],
        ["synth", "--config", cli_files["config"], "--out", ""],
        ["simulate", cli_files["config"], "--out", ""],
    ):
        res = invoke(*args)
        assert res.exit_code == 2 and "is empty" in res.output and "Traceback" not in res.output


def test_out_inside_the_input_bag_refused(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(BAG, bag)
    before = snapshot(bag)
    for out in (bag, bag / "results"):
        res = invoke("analyze", bag, "--config", BAG_TOML, "--out", out, "--force")
        assert_user_error(res, str(out), "inside the input log folder")
    assert snapshot(bag) == before


@pytest.mark.parametrize("where", ["file_parent", "proc", "sys"])
@pytest.mark.parametrize("command", ["analyze", "synth", "simulate"])
def test_unwritable_out_is_one_line(
    cli_files: dict[str, Path], tmp_path: Path, where: str, command: str
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    name = {"analyze": "res", "synth": "gains.json", "simulate": "log.csv"}[command]
    out = {"file_parent": blocker / name, "proc": Path("/proc") / name, "sys": Path("/sys") / name}[
        where
    ]
    args = {
        "analyze": ["analyze", cli_files["csv"], "--config", cli_files["config"], "--out", out],
        "synth": ["synth", "--config", cli_files["config"], "--out", out],
        "simulate": ["simulate", cli_files["config"], "--out", out],
    }[command]
    line = assert_user_error(invoke(*args), str(out), "cannot write")
    if where == "file_parent":
        assert f"{blocker} is a file, not a folder" in line


def test_simulate_never_replaces_a_folder_that_is_not_a_bag(
    cli_files: dict[str, Path], tmp_path: Path
) -> None:
    folder = tmp_path / "work"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    res = invoke("simulate", cli_files["config"], "--out", folder, "--force")
    assert_user_error(res, str(folder), "not a ROS 2 bag")
    assert (folder / "thesis.tex").read_text() == "precious"


def test_corrupted_huge_value_is_skipped_not_a_crash(
    cli_files: dict[str, Path], tmp_path: Path
) -> None:
    df = pl.read_csv(cli_files["csv"])
    y = df["y"].to_numpy().copy()
    y[12_345] = 1e308
    log = tmp_path / "huge.csv"
    df.with_columns(pl.Series("y", y)).write_csv(log, float_precision=9)
    out = tmp_path / "r"
    res = invoke("analyze", log, "--config", cli_files["config"], "--out", out)
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["delta"] is not None and summary["delta"] > 0
    assert any("1e+308 at t = 12.345 s" in w for w in summary["warnings"]), summary["warnings"]


def test_a_bug_anywhere_is_exit_3(
    cli_files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_args: object, **_kw: object) -> None:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr("slpv_cli.io.read_log.inspect_log", broken)
    res = invoke("inspect", cli_files["csv"])
    assert res.exit_code == 3
    assert res.output.count("\n") == 1 and "bug in slpv (ZeroDivisionError" in res.output
    Path(re.search(r"traceback in (\S+\.txt)", res.output).group(1)).unlink()  # type: ignore[union-attr]


def test_concurrent_runs_leave_one_result(cli_files: dict[str, Path], tmp_path: Path) -> None:
    """Two runs (a CSV and an MCAP) writing into the same --out at once: the folder ends up
    holding exactly one of them, whole."""
    import subprocess
    import sys

    slpv = str(Path(sys.executable).parent / "slpv")
    out = tmp_path / "shared"
    runs = [
        [slpv, "analyze", str(cli_files["csv"]), "-c", str(cli_files["config"])],
        [slpv, "analyze", str(MCAP), "-c", str(MCAP_TOML)],
    ]
    for _ in range(1):
        procs = [
            subprocess.Popen([*cmd, "-o", str(out), "--force", "-q", "--no-report"]) for cmd in runs
        ]
        assert [p.wait(timeout=300) for p in procs] == [0, 0]
        summary = json.loads((out / "summary.json").read_text())
        assert sorted(p.name for p in out.iterdir()) == sorted(summary["outputs"])
        assert ("annotated.mcap" in summary["outputs"]) == (summary["log"]["format"] == "mcap")
        no_staging_left(out)

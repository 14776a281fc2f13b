"""Issue 13: `slpv inspect` a person can read at 80 columns — one block per topic, every numeric
field path in full (relative to its topic), `--paths` for grep — and `slpv --version`."""

from __future__ import annotations

import json
from importlib.metadata import version
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from slpv_cli.cli import app
from slpv_cli.report.inspect_view import pack, relative_path

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "real_logs"
CAR = REAL / "mcap" / "reductstore__reductstore_agent" / "demo.mcap"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/real_logs not present")


def invoke(*args: str | Path, columns: int = 80) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": str(columns)})


def _paths_from_blocks(text: str, topics: list[str]) -> set[str]:
    """Rebuild the full paths from the listing: a block starts with the topic name, then its
    indented lines of paths relative to it (lines in parentheses are notes)."""
    found: set[str] = set()
    current: str | None = None
    for line in text.splitlines():
        head = line.split("  [", 1)[0]
        if not line.startswith(" ") and head in topics:
            current = head
            continue
        body = line.strip()
        if current is None or not line.startswith("    ") or body.startswith("("):
            continue
        if " messages · " in body or " rows · " in body:
            continue  # the block's count, rate and jitter
        for token in line.split():
            found.add(current + token if token[0] in ".[" else token)
    return found


@needs_real
@pytest.mark.parametrize("columns", [80, 100])
def test_inspect_car_mcap_shows_every_path_in_full(columns: int) -> None:
    res = invoke("inspect", CAR, "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    want = {f for t in info["topics"] for f in t["numeric_fields"]}
    assert "/nissan/gps/duro/imu.linear_acceleration_covariance[8]" in want
    res = invoke("inspect", CAR, columns=columns)
    assert res.exit_code == 0, res.output
    assert "…" not in res.output  # nothing is cut
    topics = [t["name"] for t in info["topics"]]
    assert _paths_from_blocks(res.output, topics) == want
    for t in info["topics"]:  # one block per topic: its counts, rate and jitter under its name
        assert f"{t['name']}  [{t['type']}]" in res.output
        assert f"{t['count']} messages" in res.output
    # lines fit the terminal unless one path alone is longer
    for line in res.output.splitlines():
        assert (
            len(line) <= columns
            or len(line.split()) == 1
            or line.startswith(("/", "note:", "    (", "    timing", "6 topics"))
        ), line


@needs_real
def test_inspect_paths_mode_lists_full_paths_one_per_line() -> None:
    res = invoke("inspect", CAR, "--json")
    info = json.loads(res.stdout)
    res = invoke("inspect", CAR, "--paths", columns=40)
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines() == [f for t in info["topics"] for f in t["numeric_fields"]]


def test_inspect_csv_sample_lists_columns() -> None:
    res = invoke("inspect", ROOT / "sample_logs" / "paper_example.csv")
    assert res.exit_code == 0, res.output
    for col in ("t", "u", "y", "sigma", "x2"):
        assert any(line.startswith(f"{col}  [") for line in res.output.splitlines()), col
    res = invoke("inspect", ROOT / "sample_logs" / "paper_example.csv", "--paths")
    assert res.stdout.splitlines() == ["t", "u", "y", "sigma", "rho", "x0", "x1", "x2"]


def test_pack_and_relative_paths() -> None:
    assert relative_path("/imu", "/imu.orientation.x") == ".orientation.x"
    assert relative_path("/imu", "/imu_raw.x") == "/imu_raw.x"  # not under /imu
    assert relative_path("/a", "/a[2]") == "[2]"
    items = [f".field_{k}" for k in range(10)] + [".x" * 60]
    lines = pack(items, 40)
    assert all(len(line) <= 40 for line in lines[:-1])
    assert lines[-1].strip() == ".x" * 60  # longer than the line: alone, not cut
    assert sorted(tok for line in lines for tok in line.split()) == sorted(items)


def test_version_from_the_package_metadata() -> None:
    res = invoke("--version")
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == f"slpv {version('slpv')}"

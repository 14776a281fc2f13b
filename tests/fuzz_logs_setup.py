"""The small logs the fuzzing suite mutates, written once per session with `slpv simulate`."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
from fuzzing import dump_toml

from slpv_cli.simulate_run import run_simulate

ROOT = Path(__file__).resolve().parent.parent

# format: (log name, simulate --format, --storage, config)
FORMATS = {
    "csv": ("log.csv", "csv", "mcap", "csv"),
    "mcap": ("log.mcap", "mcap", "mcap", "msg"),
    "ros1": ("log.bag", "ros1bag", "mcap", "msg"),
    "ros2_sqlite3": ("bag_sqlite3", "ros2bag", "sqlite3", "msg"),
    "ros2_mcap": ("bag_mcap", "ros2bag", "mcap", "msg"),
}
MSG_SIGNALS = {
    "time": "log",
    "u": "/u.data",
    "y": "/y.data",
    "truth": "/truth/mode.data",
    "truth_states": [f"/truth/state.data[{i}]" for i in range(3)],
}


@dataclass(frozen=True)
class FuzzLog:
    log: Path
    config: Path


def fuzz_doc() -> dict:
    """The paper example, 14 s at 10 ms (a switch at 6 s): small, and still analyzable."""
    doc = tomllib.loads((ROOT / "sample_logs" / "paper_example.toml").read_text("utf-8"))
    sim = doc["simulation"]
    sim.update(duration=14.0, sample_time=0.01)
    sim["schedule"] = [{"start": 0.0, "mode": "1"}, {"start": 6.0, "mode": "2"}]
    return doc


@pytest.fixture(scope="session")
def fuzz_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FuzzLog]:
    folder = tmp_path_factory.mktemp("fuzz_logs")
    doc = fuzz_doc()
    csv_cfg = folder / "csv.toml"
    csv_cfg.write_text(dump_toml(doc), encoding="utf-8")
    msg = copy.deepcopy(doc)
    msg["signals"] = MSG_SIGNALS
    msg_cfg = folder / "msg.toml"
    msg_cfg.write_text(dump_toml(msg), encoding="utf-8")
    out = {}
    for fmt, (name, kind, storage, cfg) in FORMATS.items():
        run_simulate(csv_cfg, folder / name, False, fmt=kind, storage=storage)
        out[fmt] = FuzzLog(folder / name, csv_cfg if cfg == "csv" else msg_cfg)
    return out

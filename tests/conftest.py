"""Shared fixtures: the paper's example (method.md), a second system (n = 2, m = 1, q = 3), small
simulated logs and a minimal TOML writer. Logs are small (≤ 40 s at h = 1 ms) and session-scoped.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from fuzz_logs_setup import fuzz_logs  # noqa: F401 - the fuzzing suite's logs (a fixture)

from slpv_cli.config import Config, parse_config
from slpv_cli.pipeline import Analysis, analyze
from slpv_cli.signal.grid import to_grid
from slpv_cli.sim.simulate import simulate, spec_from_config
from slpv_cli.types import RawLog, Signals

ROOT = Path(__file__).resolve().parent.parent
PAPER_TOML = ROOT / "sample_logs" / "paper_example.toml"
SCHEMA_DIR = ROOT / "schemas"

# the paper's Section 5 boxes Ω1, Ω2 (plus-sign convention), rows a0, a1, a2, b0
PAPER_BOXES = {
    "1": {"a0": [-7, -3], "a1": [-3, -1], "a2": [-12, -6], "b0": [3, 5]},
    "2": {"a0": [-13, -9], "a1": [-7, -5], "a2": [-20, -14], "b0": [13, 15]},
}

# switches every 12 s over 40 s (the last segment is 16 s, longer than T + ξ)
PAPER_SCHEDULE = [(0.0, "1"), (12.0, "2"), (24.0, "1")]
PAPER_DURATION = 40.0
PAPER_NOISE = 0.05477  # the paper's noise: variance 0.003


# ------------------------------------------------------------------------------- TOML writer


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError("TOML writer: non-finite float")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"TOML writer: unsupported value {v!r}")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _is_table_array(v):
            out.append(f"{k} = {_toml_value(v)}")
    for k, v in table.items():
        name = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.append(f"\n[{name}]")
            _emit(v, name, out)
        elif _is_table_array(v):
            for item in v:
                out.append(f"\n[[{name}]]")
                _emit(item, name, out)


def dump_toml(doc: Mapping[str, Any]) -> str:
    """A minimal TOML writer for the configs of these tests (round-trip checked)."""
    out: list[str] = []
    _emit(doc, "", out)
    text = "\n".join(out) + "\n"
    assert tomllib.loads(text) == _plain(doc), "TOML writer round trip failed"
    return text


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def write_toml(path: Path, doc: Mapping[str, Any]) -> Path:
    path.write_text(dump_toml(doc), encoding="utf-8")
    return path


# ------------------------------------------------------------------------------- the paper


@pytest.fixture(scope="session")
def paper_doc_base() -> dict[str, Any]:
    """sample_logs/paper_example.toml parsed (shared: deep-copy before changing it)."""
    return tomllib.loads(PAPER_TOML.read_text(encoding="utf-8"))


def paper_sim_table(base: Mapping[str, Any], **overrides: Any) -> dict[str, Any]:
    sim = copy.deepcopy(dict(base["simulation"]))
    sim["duration"] = PAPER_DURATION
    sim["schedule"] = [{"start": s, "mode": m} for s, m in PAPER_SCHEDULE]
    sim.update(overrides)
    return sim


def paper_noise_doc(
    base: dict[str, Any], schedule: list[tuple[float, str]], **sim: Any
) -> dict[str, Any]:
    """The sample config with δ fixed at 2, the truth column, and a 100 s simulation at the
    paper's output noise following `schedule` ((start, mode) pairs); `sim` overrides or adds
    [simulation] keys."""
    doc = copy.deepcopy(base)
    doc.pop("observer", None)
    doc["bound"] = {"method": "fixed", "delta": 2.0}
    doc["signals"] = {"time": "t", "u": "u", "y": "y", "truth": "sigma"}
    doc["simulation"] |= {
        "duration": 100.0,
        "output_noise_std": PAPER_NOISE,
        "schedule": [{"start": s, "mode": m} for s, m in schedule],
        **sim,
    }
    return doc


def make_config(doc: Mapping[str, Any], path: str = "test_config.toml") -> Config:
    return parse_config(copy.deepcopy(dict(doc)), Path(path))


def sim_columns(doc: Mapping[str, Any]) -> dict[str, np.ndarray]:
    n, m = int(doc["model"]["n"]), int(doc["model"]["m"])
    return simulate(spec_from_config(doc["simulation"], n, m))


def signals_of(cols: Mapping[str, np.ndarray], cfg: Config, truth: bool = True) -> Signals:
    raw = RawLog(
        source="simulated",
        fmt="array",
        t=np.asarray(cols["t"], dtype=np.float64),
        u=np.asarray(cols["u"], dtype=np.float64),
        y=np.asarray(cols["y"], dtype=np.float64),
        truth=np.asarray(cols["sigma"]).astype(object) if truth else None,
    )
    return to_grid(raw, cfg.signals.sample_time, cfg.signals.max_gap)


def run_pipeline(doc: Mapping[str, Any], cols: Mapping[str, np.ndarray]) -> Analysis:
    cfg = make_config(doc)
    return analyze(cfg, signals_of(cols, cfg))


class PaperRuns:
    """The paper's system simulated once per variant (session cache)."""

    def __init__(self, base: dict[str, Any]) -> None:
        self.base = base
        self._cache: dict[str, tuple[dict[str, np.ndarray], Analysis]] = {}

    def doc(self, **sim_overrides: Any) -> dict[str, Any]:
        doc = copy.deepcopy(self.base)
        doc["simulation"] = paper_sim_table(self.base, **sim_overrides)
        return doc

    def get(self, key: str, **sim_overrides: Any) -> tuple[dict[str, np.ndarray], Analysis]:
        if key not in self._cache:
            doc = self.doc(**sim_overrides)
            cols = sim_columns(doc)
            self._cache[key] = (cols, run_pipeline(doc, cols))
        return self._cache[key]


@pytest.fixture(scope="session")
def paper_runs(paper_doc_base: dict[str, Any]) -> PaperRuns:
    return PaperRuns(paper_doc_base)


# ------------------------------------------------------------------------------- second system

# n = 2, m = 1: y'' = a0 y + a1 y' + b0 u + b1 u' (plus sign). Three well separated boxes.
THREE_MODE_BOXES = {
    "slow": {"a0": [-5, -3], "a1": [-3, -2], "b0": [1, 3], "b1": [0.5, 1.5]},
    "mid": {"a0": [-11, -9], "a1": [-5, -4], "b0": [5, 7], "b1": [2.5, 3.5]},
    "fast": {"a0": [-17, -15], "a1": [-7, -6], "b0": [9, 11], "b1": [4.5, 5.5]},
}
# θ = nominal + gain ρ, ρ = sin(0.2 t) ∈ [-1, 1]: stays strictly inside each box
THREE_MODE_SIM = {
    "slow": {"a0": [-4, 0.6], "a1": [-2.5, 0.3], "b0": [2, 0.6], "b1": [1, 0.3]},
    "mid": {"a0": [-10, 0.6], "a1": [-4.5, 0.3], "b0": [6, 0.6], "b1": [3, 0.3]},
    "fast": {"a0": [-16, 0.6], "a1": [-6.5, 0.3], "b0": [10, 0.6], "b1": [5, 0.3]},
}
THREE_MODE_SCHEDULE = [(0.0, "slow"), (13.0, "mid"), (26.0, "fast")]


@pytest.fixture(scope="session")
def three_mode_doc() -> dict[str, Any]:
    return {
        "model": {"n": 2, "m": 1},
        "signals": {"time": "t", "u": "u", "y": "y", "truth": "sigma"},
        "filter": {"cutoff": 9.0, "discretization": "zoh"},
        "identification": {"window": 4.0},
        "bound": {"method": "separable"},
        "modes": [{"name": k, **v} for k, v in THREE_MODE_BOXES.items()],
        "simulation": {
            "duration": 40.0,
            "sample_time": 0.001,
            "seed": 7,
            "input_noise_std": 0.05477,
            "output_noise_std": 0.01,
            "rho": {"amplitude": 1.0, "omega": 0.2},
            "input": {"amplitudes": [2, 2, 2, 2], "omegas": [7, 2.3, 0.7, 0.13]},
            "modes": [{"name": k, **v} for k, v in THREE_MODE_SIM.items()],
            "schedule": [{"start": s, "mode": m} for s, m in THREE_MODE_SCHEDULE],
        },
    }


@pytest.fixture(scope="session")
def three_mode_run(
    three_mode_doc: dict[str, Any],
) -> tuple[dict[str, np.ndarray], Analysis]:
    cols = sim_columns(three_mode_doc)
    return cols, run_pipeline(three_mode_doc, cols)


# ------------------------------------------------------------------------------- CLI files


@pytest.fixture(scope="session")
def cli_files(
    tmp_path_factory: pytest.TempPathFactory, paper_doc_base: dict[str, Any]
) -> dict[str, Path]:
    """A 20 s paper log (switch at 10 s) as CSV with its config, written once."""
    folder = tmp_path_factory.mktemp("cli_inputs")
    doc = copy.deepcopy(paper_doc_base)
    doc["simulation"] = paper_sim_table(
        paper_doc_base,
        duration=20.0,
        schedule=[{"start": 0.0, "mode": "1"}, {"start": 10.0, "mode": "2"}],
    )
    config = write_toml(folder / "paper20.toml", doc)
    cols = sim_columns(doc)
    csv = folder / "paper20.csv"
    pl.DataFrame({k: v for k, v in cols.items() if k != "sigma_index"}).write_csv(
        csv, float_precision=9
    )
    return {"config": config, "csv": csv, "folder": folder}


def settle_mask(t: np.ndarray, switch_times: list[float], settle: float) -> np.ndarray:
    """True for samples within `settle` s after the start or after a switch."""
    mask = np.zeros(t.size, dtype=bool)
    for s in [float(t[0]), *switch_times]:
        mask |= (t >= s) & (t < s + settle)
    return mask


def excited_uy(N: int, seed: int, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """A rich input u (two sines and white noise) and an output y that integrates it, N
    samples of h: a log every window of which excites the regressors (future-window tests)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * h
    u = np.sin(3 * t) + 0.5 * np.sin(11 * t + 1) + 0.2 * rng.standard_normal(N)
    y = np.cumsum(u) * h + 0.3 * np.sin(5 * t) + 0.01 * rng.standard_normal(N)
    return u, y

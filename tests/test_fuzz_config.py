"""Fuzzing the config (issue 12): random values for every key of the config schema (NaN, inf,
huge, negative, wrong types, tables for numbers, 600-deep arrays, deleted keys), one to three
at a time; `slpv analyze`, `slpv synth` (when [observer], the model or the boxes changed) and
`slpv simulate` (when [simulation] changed) exit 0 with a valid result or 2 with one line,
never a traceback, a hang or a crash. Bounded here; SLPV_FUZZ_EXAMPLES=1000 for the long run."""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path
from typing import Any

import pytest
from fuzz_logs_setup import FuzzLog, fuzz_doc
from fuzzing import (
    COUNTS,
    LONG,
    check_outcome,
    check_summary,
    count,
    dump_toml,
    fuzz_settings,
    invoke,
    key_and_value,
    schema_keys,
    set_key,
)
from hypothesis import given
from hypothesis import strategies as st

KEYS = schema_keys()
MEMORY = 512 << 20  # the fuzzed runs see 512 MiB free: huge grids and simulations are refused


@pytest.fixture
def small_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("slpv_cli.limits.available_memory", lambda: MEMORY)


def test_every_schema_key_is_fuzzed() -> None:
    tops = {k[0] for k in KEYS}
    assert {"model", "signals", "filter", "identification", "bound", "classification"} <= tops
    assert {"modes", "observer", "simulation"} <= tops
    assert ("simulation", "input", "omegas") in KEYS and ("modes", 0, "a0") in KEYS
    assert ("simulation", "schedule", 1, "start") in KEYS and ("observer", "delta_A") in KEYS


@fuzz_settings(ci_examples=40)
@given(changes=st.lists(key_and_value(KEYS), min_size=1, max_size=3))
def test_fuzzed_config(
    fuzz_logs: dict[str, FuzzLog], small_memory: None, changes: list[tuple[Any, Any]]
) -> None:
    doc = copy.deepcopy(fuzz_doc())
    for path, value in changes:
        set_key(doc, path, value)
    tops = {path[0] for path, _ in changes}
    with tempfile.TemporaryDirectory(prefix="slpv-fuzz-") as tmp:
        cfg = Path(tmp) / "fuzzed.toml"
        cfg.write_text(dump_toml(doc), encoding="utf-8")
        what = f"config {changes}"
        out = Path(tmp) / "out"
        res = invoke("analyze", fuzz_logs["csv"].log, "--config", cfg, "--out", out)
        outcome = check_outcome(res, f"analyze {what}")
        if outcome == "ok":
            check_summary(out)
        count("config analyze", outcome)
        if tops & {"observer", "model", "modes"}:
            res = invoke("synth", "--config", cfg, "--out", Path(tmp) / "gains.json")
            count("config synth", check_outcome(res, f"synth {what}"))
        if "simulation" in tops or "model" in tops:
            res = invoke("simulate", cfg, "--out", Path(tmp) / "sim.csv")
            count("config simulate", check_outcome(res, f"simulate {what}"))


def test_fuzz_counts_reported(capsys: pytest.CaptureFixture[str]) -> None:
    """Print the counts of the runs above (the long run's report; shown with -s)."""
    with capsys.disabled():
        if LONG:
            for name, c in sorted(COUNTS.items()):
                if name.startswith("config"):
                    print(f"fuzz {name}: {sum(c.values())} runs, {c}")

"""Fuzzing the log readers (issue 12): small logs written by `slpv simulate` in every format
(CSV, MCAP, ROS 1 bag, ROS 2 bag with sqlite3 and mcap storage), truncated, bit-flipped,
zeroed in blocks and given oversized length fields at the formats' real length fields; `slpv
inspect` and `slpv analyze` of each mutant exit 0 with a valid result or 2 with one line, never
a traceback, a hang or a crash. Bounded here; SLPV_FUZZ_EXAMPLES=1000 for the long run."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from fuzz_logs_setup import FORMATS, FuzzLog
from fuzzing import (
    COUNTS,
    LONG,
    Mutation,
    check_outcome,
    check_summary,
    count,
    fuzz_settings,
    invoke,
    mutate,
    mutations,
)
from hypothesis import given
from hypothesis import strategies as st


@pytest.mark.parametrize("fmt", list(FORMATS))
@fuzz_settings(ci_examples=20)
@given(ops=mutations, pick=st.integers(min_value=0, max_value=99))
def test_mutated_log(
    fuzz_logs: dict[str, FuzzLog], fmt: str, ops: list[Mutation], pick: int
) -> None:
    src = fuzz_logs[fmt]
    with tempfile.TemporaryDirectory(prefix="slpv-fuzz-") as tmp:
        log = Path(tmp) / src.log.name
        if src.log.is_dir():
            shutil.copytree(src.log, log)
            files = sorted(p for p in log.iterdir() if p.is_file())
            storage = [p for p in files if p.name != "metadata.yaml"]
            # mostly the storage file; metadata.yaml one time in five
            target = files[pick % len(files)] if pick % 5 == 0 else storage[pick % len(storage)]
        else:
            shutil.copy(src.log, log)
            target = log
        target.write_bytes(mutate(target.name, target.read_bytes(), ops))
        what = f"{fmt} {target.name} {ops}"
        count(f"{fmt} inspect", check_outcome(invoke("inspect", log, "--json"), f"inspect {what}"))
        out = Path(tmp) / "out"
        res = invoke("analyze", log, "--config", src.config, "--out", out)
        outcome = check_outcome(res, f"analyze {what}")
        if outcome == "ok":
            check_summary(out)
        count(f"{fmt} analyze", outcome)


def test_fuzz_counts_reported(capsys: pytest.CaptureFixture[str]) -> None:
    """Print the counts of the runs above (shown with -s; the long run's report)."""
    with capsys.disabled():
        if LONG:
            for name, c in sorted(COUNTS.items()):
                print(f"fuzz {name}: {sum(c.values())} runs, {c}")

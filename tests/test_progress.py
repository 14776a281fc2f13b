"""Progress per stage and per block: the stage managers of report/progress.py, and the pipeline's
block-by-block stage ticking once per block whatever the block size."""

from __future__ import annotations

import contextlib
import copy
import io
import re
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

import numpy as np
import pytest
from conftest import make_config, signals_of, sim_columns
from rich.console import Console

from slpv_cli.report.progress import make_stage, silent
from slpv_cli.types import Tick


def test_plain_progress_prints_block_lines_apart_and_the_stage_time() -> None:
    buf = io.StringIO()
    stage = make_stage(Console(file=buf, force_terminal=False, width=200), quiet=False, every=0.0)
    with stage("filtering") as tick:
        assert tick is not None
        for k in range(1, 4):
            tick(k, 3)
    lines = buf.getvalue().splitlines()
    # a line per unfinished block (none for the last: the stage's own line follows)
    assert [re.sub(r"\(.*\)", "()", ln) for ln in lines[:-1]] == [
        "filtering: 1/3 ()",
        "filtering: 2/3 ()",
    ]
    assert re.fullmatch(r"filtering: \d+\.\d\d s", lines[-1])
    buf = io.StringIO()
    stage = make_stage(Console(file=buf, force_terminal=False), quiet=False, every=3600.0)
    with stage("filtering") as tick:
        assert tick is not None
        tick(1, 3)  # within `every` of the start: no line
    assert len(buf.getvalue().splitlines()) == 1


def test_terminal_progress_updates_the_spinner_and_quiet_says_nothing() -> None:
    buf = io.StringIO()
    stage = make_stage(Console(file=buf, force_terminal=True, width=120), quiet=False)
    with stage("filtering") as tick:
        assert tick is not None
        tick(1, 2)
        tick(2, 2)
    assert "✓" in buf.getvalue() and "filtering" in buf.getvalue()
    quiet = make_stage(Console(file=io.StringIO()), quiet=True)
    assert quiet is silent
    with quiet("filtering") as tick:
        assert tick is not None
        tick(1, 1)  # a no-op


def _recording_stage() -> tuple[Callable[[str], AbstractContextManager[Tick]], dict[str, Any]]:
    """A stage manager that records every stage's ticks, and the record (name → ticks)."""
    seen: dict[str, list[tuple[int, int]]] = {}

    @contextlib.contextmanager
    def stage(name: str) -> Iterator[Tick]:
        calls: list[tuple[int, int]] = []
        seen[name] = calls
        yield lambda done, total: calls.append((done, total))

    return stage, seen


@pytest.fixture(scope="module")
def small_log(paper_doc_base: dict[str, Any]) -> tuple[Any, Any]:
    doc = copy.deepcopy(paper_doc_base)
    doc.pop("observer", None)
    doc["simulation"] |= {"seed": 3}  # the sample's 60 s, three switches
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    return cfg, signals_of(cols, cfg)


@pytest.mark.parametrize("block", [7919, 1 << 20])
def test_the_block_stage_ticks_once_per_block(
    small_log: tuple[Any, Any], block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli.ident import causal_blocks
    from slpv_cli.pipeline import analyze

    cfg, sig = small_log
    monkeypatch.setattr(causal_blocks, "BLOCK_SAMPLES", block)
    stage, seen = _recording_stage()

    analyze(cfg, sig, stage=stage, offline=False)
    total = -(-sig.t.size // block)
    ticks = seen["state-variable filter and windowed least squares"]
    assert ticks == [(k, total) for k in range(1, total + 1)]
    assert total == (1 if block > sig.t.size else int(np.ceil(sig.t.size / block)))

    @contextlib.contextmanager
    def own(name: str) -> Iterator[None]:  # an API caller's manager that yields nothing
        yield

    analyze(cfg, sig, stage=own, offline=False)


def test_the_offline_stage_ticks_per_switch_and_segment_up_to_its_total(
    small_log: tuple[Any, Any],
) -> None:
    from slpv_cli.pipeline import analyze

    cfg, sig = small_log
    stage, seen = _recording_stage()

    a = analyze(cfg, sig, stage=stage)
    assert a.offline is not None
    ticks = seen["offline estimate (past and future)"]
    done = [d for d, _ in ticks]
    totals = {t for _, t in ticks}
    assert len(totals) == 1 and ticks[-1] == (totals.pop(),) * 2  # one total, reached at the end
    # the sample's three switches lie inside one gap-free piece, away from the log's edges: a
    # tick when the readings are done (0 of the total), per switch located and per segment
    # refitted, and the closing one
    assert len(a.offline.switches) == 3
    assert done == sorted(done) and done[0] == 0
    assert len(ticks) == 1 + len(a.offline.switches) + len(a.offline.segments) + 1

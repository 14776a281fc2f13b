"""annotated.mcap built in bulk and block by block (report/annotate.py) against a slow reference
that encodes every message by itself with json.dumps, decoded with the mcap library's stock
reader: the same topics, stamps and objects whatever the block size, on a jittered log with gaps
(null σ̂, no_window, null θ̂), with the observer's x̂ and the offline estimate."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import make_config, paper_noise_doc, signals_of, sim_columns
from mcap.reader import make_reader

from slpv_cli.pipeline import Analysis, analyze
from slpv_cli.report.annotate import BLOCK, STATUS, sample_indices, write_annotated
from slpv_cli.types import Candidate

Messages = dict[str, list[tuple[int, dict[str, Any]]]]


def _decoded(path: Path) -> Messages:
    """The messages by topic (through the summary's chunk indexes, CRCs checked), after checking
    that the summary's statistics count them."""
    out: Messages = defaultdict(list)
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        for _schema, channel, message in reader.iter_messages():
            out[channel.topic].append((message.log_time, json.loads(message.data)))
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    by_id = {c.id: c.topic for c in summary.channels.values()}
    counts = {by_id[k]: v for k, v in summary.statistics.channel_message_counts.items()}
    assert counts == {k: len(v) for k, v in out.items()}
    return dict(out)


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _reference(a: Analysis, max_rate: float = 100.0) -> Messages:
    """Every message built on its own (the writer's former, per-message code)."""
    sig = a.signals
    idx = sample_indices(sig.t.size, sig.h, max_rate)
    origin = sig.epoch_start_ns if sig.epoch_start_ns is not None else 0
    stamps_all = origin + np.round(sig.t * 1e9).astype(np.int64)
    out: Messages = {}

    def numbers(names: list[str], cols: list[Any]) -> list[tuple[int, dict[str, Any]]]:
        return [
            (int(stamps_all[k]), {n: _num(c[k]) for n, c in zip(names, cols, strict=True)})
            for k in idx.tolist()
        ]

    out["/slpv/u"] = numbers(["value"], [sig.u])
    ys: list[Any] = [sig.y] + ([] if a.x_hat is None else [a.x_hat[:, 0]])
    out["/slpv/y"] = numbers(["value", "y_hat"][: len(ys)], ys)
    names = a.config.names
    out["/slpv/theta"] = numbers(
        [*names, "eta1"], [a.ls.theta[:, i] for i in range(len(names))] + [a.ls.eta1]
    )
    if a.x_hat is not None:
        xh = a.x_hat
        out["/slpv/x_hat"] = numbers(
            [f"x{i}" for i in range(xh.shape[1])], [xh[:, i] for i in range(xh.shape[1])]
        )
    modes = [b.name for b in a.config.modes]
    midx = np.union1d(idx, np.flatnonzero(np.diff(a.sigma.astype(np.int64))) + 1)
    seg_start = np.array([s.start for s in a.segments])
    rows = []
    for k in midx.tolist():
        s, c = int(a.sigma[k]), int(a.candidate[k])
        if s >= 0:
            seg = int(np.searchsorted(seg_start, sig.t[k] + 1e-9 * sig.h, side="right") - 1)
            body: dict[str, Any] = {"mode": modes[s], "segment": seg}
        else:
            body = {"mode": None, "segment": None}
        if c >= 0:
            body["status"] = "assigned" if s == c else "held"
        elif c == Candidate.INVALID and not a.ls.complete[k]:
            body["status"] = "no_window"
        else:
            body["status"] = STATUS[Candidate(c)]
        rows.append((int(stamps_all[k]), body))
    out["/slpv/mode"] = rows
    if a.offline is not None:
        off = a.offline
        sigma = off.sigma.astype(np.int64)
        oidx = np.union1d(idx, np.flatnonzero(np.diff(sigma)) + 1)
        starts = np.array([s.start for s in off.segments], dtype=np.int64)
        rows = []
        for k in oidx.tolist():
            m = int(sigma[k])
            sg = int(np.searchsorted(starts, k, side="right") - 1)
            inside = any(sw.lo <= k <= sw.hi for sw in off.switches)
            rows.append(
                (
                    int(stamps_all[k]),
                    {
                        "mode": modes[m] if m >= 0 else None,
                        "segment": sg if m >= 0 and sg >= 0 else None,
                        "in_switch_interval": inside,
                    },
                )
            )
        out["/slpv/mode_offline"] = rows
    return out


@pytest.fixture(scope="module")
def jittered(paper_doc_base: dict[str, Any]) -> Analysis:
    doc = paper_noise_doc(
        paper_doc_base,
        [(0.0, "1"), (17.3, "2")],
        duration=40.0,
        jitter_std=0.0002,
        drop_fraction=0.005,
        gaps=[[12.0, 12.03], [27.0, 27.06]],
        seed=5,
    )
    cols = sim_columns(doc)
    cfg = make_config({k: v for k, v in doc.items() if k != "simulation"})
    # any gains make the observer run (x̂ is only written here, not judged)
    return analyze(cfg, signals_of(cols, cfg), gains=np.full((2, 3), 2.0))


@pytest.mark.parametrize("block", [BLOCK, 997])  # one block; 41 blocks (edges anywhere)
def test_bulk_payloads_equal_the_per_message_reference(
    jittered: Analysis, tmp_path: Path, block: int
) -> None:
    a = jittered
    assert a.x_hat is not None and a.offline is not None
    assert Candidate.INVALID in set(np.unique(a.candidate).tolist()) and np.any(a.sigma < 0)
    count = write_annotated(tmp_path / "a.mcap", a, block=block)
    got, want = _decoded(tmp_path / "a.mcap"), _reference(a)
    assert set(got) == set(want)
    assert count == sum(len(v) for v in want.values())
    for topic, rows in want.items():
        assert got[topic] == rows, topic
    # the log holds what the reference must reproduce: nulls, both statuses of a gap, a switch
    mode_rows = [b for _, b in got["/slpv/mode"]]
    assert {"no_window", "assigned"} <= {b["status"] for b in mode_rows}
    assert any(b["mode"] is None for b in mode_rows)
    assert any(v is None for _, b in got["/slpv/theta"] for v in b.values())
    assert any(b["in_switch_interval"] for _, b in got["/slpv/mode_offline"])


def test_non_finite_numbers_are_null_and_floats_round_trip(tmp_path: Path) -> None:
    from slpv_cli.io.mcap_writer import BatchWriter
    from slpv_cli.report.annotate import _numbers

    rng = np.random.default_rng(3)
    x = rng.normal(size=2000) * 10.0 ** rng.integers(-300, 300, 2000)
    x[:5] = [np.nan, np.inf, -np.inf, -0.0, 5e-324]
    w = BatchWriter(profile="")
    cid = w.add_channel("/x", "json", w.add_schema("X", "jsonschema", b"{}"))
    w.add_packed(cid, np.arange(x.size, dtype=np.int64), *_numbers(["v"], [x]))
    w.write(tmp_path / "x.mcap")
    back = [b["v"] for _, b in _decoded(tmp_path / "x.mcap")["/x"]]
    assert back[:3] == [None, None, None]
    assert back[3:] == x[3:].tolist()
    assert math.copysign(1.0, back[3]) == -1.0


def test_streaming_writer_refuses_late_channels_and_older_blocks(tmp_path: Path) -> None:
    from slpv_cli.io.mcap_writer import BatchWriter

    w = BatchWriter(profile="")
    cid = w.add_channel("/x", "json", w.add_schema("X", "jsonschema", b"{}"))
    pays = np.frombuffer(b"{}{}", np.uint8)
    with pytest.raises(ValueError, match="older"), w.streaming(tmp_path / "x.mcap") as out:
        out.add_packed(cid, np.array([10, 20]), pays, np.array([2, 2]))
        out.flush()
        with pytest.raises(ValueError, match="before streaming"):
            out.add_channel("/late", "json", 1)
        out.add_packed(cid, np.array([15, 30]), pays, np.array([2, 2]))
        out.flush()
    with pytest.raises(ValueError, match="no messages"):
        BatchWriter().write(tmp_path / "empty.mcap")
    assert not (tmp_path / "empty.mcap").exists()


def test_a_flush_with_an_empty_topic_before_others_keeps_every_payload(tmp_path: Path) -> None:
    """A topic with no rows in a block (annotate skips those; a library user need not) takes no
    payload start: the later topics' payloads are not shifted onto their neighbours'."""
    from slpv_cli.io.mcap_writer import BatchWriter

    w = BatchWriter(profile="")
    sid = w.add_schema("X", "jsonschema", b"{}")
    empty, a, b = (w.add_channel(t, "json", sid) for t in ("/empty", "/a", "/b"))
    with w.streaming(tmp_path / "x.mcap") as out:
        out.add_packed(empty, np.array([], np.int64), np.array([], np.uint8), np.array([]))
        out.add_packed(a, np.array([1, 3]), np.frombuffer(b'{"v":1}{"v":3}', np.uint8), [7, 7])
        out.add_packed(b, np.array([2]), np.frombuffer(b'{"v":22}', np.uint8), np.array([8]))
        out.flush()
    with (tmp_path / "x.mcap").open("rb") as fh:
        got = [
            (channel.topic, message.log_time, json.loads(message.data)["v"])
            for _s, channel, message in make_reader(fh, validate_crcs=True).iter_messages()
        ]
    assert got == [("/a", 1, 1), ("/b", 2, 22), ("/a", 3, 3)]

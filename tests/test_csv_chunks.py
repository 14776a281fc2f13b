"""A large plain CSV read by chunks of lines (io/csv_chunks.py) against the whole-file read:
the same RawLog — t, u, y, truth, states, notes — or the same one-line error, with chunks of a
few hundred bytes (many chunk edges) on synthetic logs (jittered float time, integer ns time,
truth labels, CRLF, BOM, a cut last line, an empty field, quotes, a footer, a later text value,
an integer column that turns float) and on every real CSV file of ../shared/real_logs that
reads with its first columns."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slpv_cli.config import SignalsConfig
from slpv_cli.errors import LogError
from slpv_cli.io import csv_chunks
from slpv_cli.io.csv_reader import read_csv

REAL = Path("/work/shared/real_logs/csv")


def _signals(
    u: str, y: str, time: str | None, truth: str | None = None, **kw: Any
) -> SignalsConfig:
    return SignalsConfig(
        u=u, y=y, time=time, sample_time=kw.get("dt"), max_gap=None, truth=truth,
        truth_states=kw.get("states", ()),
    )  # fmt: skip


def _outcome(read: Callable[[], Any]) -> Any:
    try:
        raw = read()
    except LogError as err:
        return ("error", str(err))
    return raw


def _both(
    path: Path, signals: SignalsConfig, monkeypatch: pytest.MonkeyPatch, chunk: int = 300
) -> tuple[Any, Any, list[int]]:
    calls: list[int] = []
    real = csv_chunks.read_chunked

    def counted(*a: Any, **k: Any) -> Any:
        out = real(*a, **k)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(csv_chunks, "CHUNKED_MIN_BYTES", 1 << 62)
    whole = _outcome(lambda: read_csv(path, signals))
    monkeypatch.setattr(csv_chunks, "CHUNKED_MIN_BYTES", 0)
    monkeypatch.setattr(csv_chunks, "CHUNK_BYTES", chunk)
    monkeypatch.setattr(csv_chunks, "read_chunked", counted)
    chunked = _outcome(lambda: read_csv(path, signals))
    return whole, chunked, calls


def _same(a: Any, b: Any) -> None:
    if isinstance(a, tuple):
        assert a == b
        return
    for name in ("t", "u", "y", "truth_states"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None
        else:
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y, err_msg=name)
    if a.truth is None:
        assert b.truth is None
    else:
        assert a.truth.equals(b.truth)
    assert a.notes == b.notes and a.source == b.source and a.fmt == b.fmt


def _log(n: int = 3000, seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.0008, 0.0012, n))
    u, y = rng.normal(size=(2, n))
    return t, u, y, np.where(np.arange(n) // 700 % 2 == 0, "idle", "run")


def _write(path: Path, lines: list[str], eol: str = "\n", bom: bool = False) -> Path:
    text = eol.join(lines) + eol
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


def _rows(t: np.ndarray, u: np.ndarray, y: np.ndarray, mode: np.ndarray) -> list[str]:
    return [
        f"{a!r},{b!r},{c!r},{m},{a * 2:.3f}"
        for a, b, c, m in zip(t.tolist(), u.tolist(), y.tolist(), mode.tolist(), strict=True)
    ]


HEAD = "t,u,y,mode,x0"
SIG = _signals("u", "y", "t", "mode", states=("x0",))


def test_plain_log_is_read_by_chunks_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(tmp_path / "a.csv", [HEAD, *_rows(*_log())])
    whole, chunked, calls = _both(path, SIG, monkeypatch)
    assert calls == [True]  # the chunked read stood for the whole read
    _same(whole, chunked)
    assert whole.t.size == 3000


@pytest.mark.parametrize("chunk", [40, 97, 1000, 1 << 20])
def test_crlf_bom_and_integer_ns_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, chunk: int
) -> None:
    t, u, y, _mode = _log(2000, 1)
    ns = (1_700_000_000_000_000_000 + np.round(t * 1e9)).astype(np.int64)
    cols = zip(ns.tolist(), u.tolist(), y.tolist(), strict=True)
    lines = ["ns;u;y"] + [f"{a};{b!r};{c!r}" for a, b, c in cols]
    path = _write(tmp_path / "b.csv", lines, eol="\r\n", bom=True)
    whole, chunked, calls = _both(path, _signals("u", "y", "ns"), monkeypatch, chunk)
    assert calls == [True]
    _same(whole, chunked)


@pytest.mark.parametrize(
    "change",
    [
        "footer",  # a last line that is not data: the whole read skips it with a note
        "text",  # a later "n/a": the whole read's error names it
        "float",  # an integer column that turns float after the inferred rows
        "empty",  # an empty field: NaN in the whole read
        "quotes",  # a quoted field
        "cut",  # the last line cut short, no line break
        "blank",  # blank lines at the end
    ],
)
def test_what_chunks_cannot_stand_for_is_read_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, change: str
) -> None:
    t, u, y, mode = _log(12_000, 2)
    rows = _rows(t, u, y, mode)
    if change == "footer":
        rows.append("END OF LOG,,,,")
    if change == "text":
        rows[11_000] = rows[11_000].replace(f"{float(u[11_000])!r}", "n/a")
    if change == "float":
        rows = [
            f"{k},{b!r},{c!r},{m},1" for k, (b, c, m) in enumerate(zip(u, y, mode, strict=True))
        ]
        rows[11_500] = rows[11_500].replace("11500,", "11500.5,", 1)
    if change == "empty":
        rows[5000] = rows[5000].replace(f",{float(y[5000])!r},", ",,", 1)
    if change == "quotes":
        rows[8000] = rows[8000].replace(",run,", ',"run",').replace(",idle,", ',"idle",')
    path = _write(tmp_path / "c.csv", [HEAD, *rows])
    if change == "cut":
        path.write_bytes(path.read_bytes() + b"99.0,1.0")
    if change == "blank":
        path.write_bytes(path.read_bytes() + b"\n\n")
    whole, chunked, calls = _both(path, SIG, monkeypatch, 5000)
    assert calls == [False]  # given up: read whole, with its own rules and messages
    _same(whole, chunked)


def _real_cases() -> list[Path]:
    if not REAL.is_dir():
        return []
    return sorted(p for p in REAL.rglob("*") if p.is_file())


@pytest.mark.skipif(not REAL.is_dir(), reason="real_logs not available")
@pytest.mark.parametrize("path", _real_cases(), ids=lambda p: p.name)
def test_real_csv_files_read_by_chunks_the_same(
    path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slpv_cli.io.csv_reader import inspect_csv

    try:
        info = inspect_csv(path)
    except LogError:
        pytest.skip("not a table")
    names = [tp.name for tp in info.topics]
    if len(names) < 2:
        pytest.skip("fewer than two columns")
    signals = _signals(names[-2], names[-1], None, dt=0.01)
    whole, chunked, _ = _both(path, signals, monkeypatch, 700)
    _same(whole, chunked)

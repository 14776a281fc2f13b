"""A large plain CSV read by chunks of lines into spilled arrays (spill.py): polars holds ≈ 1.8×
the columns it parses when it reads a file whole (2 GB for an 8-hour 1 kHz log), a chunk's worth
this way.

Only for files of at least CHUNKED_MIN_BYTES whose dialect has nothing line-based chunks could
cut wrong (no whitespace delimiter, comment lines, decimal comma, lone-CR lines, invalid UTF-8,
quotes), and whose wanted columns the first chunk reads as numbers (the truth column as text).
Every chunk is read with the first chunk's types (polars' inference reads the first 10,000
rows, as the whole-file read does); a chunk that does not parse with them (a later "n/a", a
footer, a float in an integer column) or holds a quote gives up, and the caller reads the file
whole with its own rules and messages. The result is the whole-file read's, value for value.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import polars as pl

from slpv_cli.io.text_format import Dialect
from slpv_cli.spill import Spill, release_all

CHUNKED_MIN_BYTES = 64 << 20  # smaller files are read whole
CHUNK_BYTES = 32 << 20  # bytes of lines per chunk
INFER_ROWS = 10_000  # as csv_reader._read's infer_schema_length


@dataclass
class Chunked:
    """The wanted columns as arrays (numeric: their dtype as read; truth: a Utf8 Series)."""

    columns: dict[str, np.ndarray]
    truth: pl.Series | None
    rows: int


def eligible(path: Path, dialect: Dialect) -> bool:
    d = dialect
    unsafe = d.whitespace or d.comments or d.decimal_comma or d.cr_only or d.lossy
    return path.stat().st_size >= CHUNKED_MIN_BYTES and not unsafe


def read_chunked(
    path: Path, dialect: Dialect, header: list[str], wanted: list[str], truth: str | None
) -> Chunked | None:
    """The wanted columns of a large plain CSV, or None when the chunks cannot stand for the
    whole-file read (the caller then reads it whole)."""
    idx = sorted(header.index(c) for c in wanted)
    auto: dict[str, str] = {}  # polars' own names of the wanted columns → theirs
    sep = dialect.delimiter
    spill = Spill()
    out: dict[str, np.ndarray] = {}
    texts: list[pl.Series] = []
    rows = size = 0
    schema: dict[str, pl.DataType] | None = None
    overrides: dict[str, pl.DataType] = {}  # the truth column as text, then the first chunk's
    with path.open("rb") as fh:
        for _ in range(dialect.skip_lines + int(dialect.header)):  # lines, not samples
            fh.readline()
        for data, quoted in _ahead(_line_blocks(fh)):  # chunks of the file, not samples
            if quoted:
                return None
            if schema is None:  # polars' names of the wanted columns (the first line read alone)
                data = data.removeprefix(b"\xef\xbb\xbf")
                line = data[: data.find(b"\n") + 1]
                try:
                    first = pl.read_csv(line, has_header=False, separator=sep, infer_schema=False)
                except pl.exceptions.PolarsError:
                    return None
                if first.width < len(header):
                    return None
                auto = {first.columns[i]: header[i] for i in idx}
                overrides = {k: pl.Utf8() for k, c in auto.items() if c == truth}
            try:
                df = pl.read_csv(
                    data,
                    has_header=False,
                    separator=sep,
                    columns=idx,
                    quote_char=None,
                    infer_schema_length=INFER_ROWS if schema is None else 0,
                    schema_overrides=overrides,
                    eol_char="\n",
                )
            except (pl.exceptions.PolarsError, OSError):
                return None
            df = df.rename(auto)
            if schema is None:  # the first chunk's types, for the others; numbers only
                schema = overrides = {k: df.schema[c] for k, c in auto.items()}
                numbers = [schema[k] for k, c in auto.items() if c != truth]
                if not all(t.is_integer() or t.is_float() for t in numbers):
                    return None  # text, dates, nulls: the whole-file read's rules
            n = df.height
            if rows == 0 and n:  # the rows of the whole file, from this chunk's bytes per row
                size = max(n, int(n * (path.stat().st_size / len(data)) * 1.02) + 1024)
            for c in wanted:
                col = df.get_column(c)
                if c == truth:  # 4 bytes a label, not ≈ 16 as text
                    texts.append(col.cast(pl.Categorical))
                    continue
                if col.null_count():
                    return None  # empty fields, blank or cut lines: the whole read's rules
                out[c] = _append(spill, out.get(c), rows, col.to_numpy(), size)
            rows += n
            release_all()  # the chunk's pages of the spilled columns
    if schema is None or rows == 0:
        return None
    columns = {c: a[:rows] for c, a in out.items()}
    series = pl.concat(texts, rechunk=True) if texts else None
    return Chunked(columns, series, rows)


def _line_blocks(fh: BinaryIO) -> Iterator[tuple[bytes, bool]]:
    """The rest of the file in blocks of whole lines of about CHUNK_BYTES (the last one as it
    ends), each with whether it holds a quote."""
    rest = b""
    while True:  # chunks of the file, not samples
        buf = fh.read(CHUNK_BYTES)
        data = rest + buf
        if buf:
            cut = data.rfind(b"\n") + 1
            if cut == 0:  # a line longer than a chunk: read on
                rest = data
                continue
            data, rest = data[:cut], data[cut:]
        if data:
            yield data, b'"' in data
        if not buf:
            return


def _ahead(blocks: Iterator[tuple[bytes, bool]]) -> Iterator[tuple[bytes, bool]]:
    """`blocks`, the next one read on a thread while the caller parses this one (polars parses
    without the GIL): reading the hour's CSV took 0.81–1.14 s before, 0.69–0.93 s with it."""
    with ThreadPoolExecutor(1) as pool:
        nxt = pool.submit(next, blocks, None)
        while (got := nxt.result()) is not None:  # blocks, not samples
            nxt = pool.submit(next, blocks, None)
            yield got


def _append(
    spill: Spill, arr: np.ndarray | None, at: int, values: np.ndarray, size: int
) -> np.ndarray:
    """`values` written at row `at` of `arr` (a spilled array of `size` rows at first, grown
    ×1.5 when full)."""
    need = at + values.size
    if arr is None or arr.size < need:
        grown = spill.empty(max(need, size if arr is None else arr.size * 3 // 2), values.dtype)
        if arr is not None:
            grown[:at] = arr[:at]
        arr = grown
    arr[at:need] = values
    return arr

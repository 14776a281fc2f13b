"""CSV and whitespace-delimited text logs → RawLog (columns by name, time in seconds), and what
``slpv inspect`` shows of them. :mod:`slpv_cli.io.text_format` sniffs the dialect (its rules, the
names of header-less columns, the time-unit heuristics); polars then reads the columns asked for
from the whole file (whitespace-delimited text rewritten with commas in memory first), or
:mod:`slpv_cli.io.csv_chunks` reads a large plain file of numbers by chunks, with the same result.
"""

from __future__ import annotations

import io
import re
from collections.abc import Callable
from dataclasses import replace
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
from polars.exceptions import ComputeError, NoDataError, SchemaError, ShapeError

from slpv_cli.config import SignalsConfig
from slpv_cli.errors import LogError
from slpv_cli.io import csv_chunks
from slpv_cli.io.messages import F64, LogInfo, TopicInfo, rate_and_jitter, read_head
from slpv_cli.io.text_format import (
    DELIMITER_NAMES,
    Dialect,
    TimeColumn,
    numeric_strings,
    parse_datetimes,
    sniff,
    split_fields,
    time_name_rank,
    to_time,
)
from slpv_cli.spill import Spill
from slpv_cli.types import RawLog

_WS_EDGES = re.compile(rb"(?m)^[ \t]+|[ \t\r]+$")
_WS_RUNS = re.compile(rb"[ \t]+")
TAIL_BYTES = 1 << 20


def _check_file(path: Path) -> bytes:
    """The last TAIL_BYTES of a file that is not empty and does not end in zeros."""
    head = read_head(path, 200)  # (a missing or unreadable file: one line naming it)
    if not head.strip():
        raise LogError(f"{path}: the file is empty")
    size = path.stat().st_size
    with path.open("rb") as fh:
        fh.seek(max(0, size - TAIL_BYTES))
        tail = fh.read()
    end = tail[-4096:]
    if b"\x00" not in head and end.count(b"\x00") > len(end) // 2:  # text, then zeros
        raise LogError(
            f"{path}: the file ({size / 1e9:.3g} GB) ends in NUL bytes (zeros), not text: a "
            "preallocated, sparse or damaged file; cut it where the data ends"
        )
    return tail


def _source(path: Path, dialect: Dialect) -> str | bytes:
    """What polars reads: the file itself, or whitespace-delimited text rewritten with commas
    (in polars: lines as one text column, runs of blanks → ",", written back; reading a 3.6 M
    line file this way takes about 2.5 s in all, a Python regex alone takes 25 s)."""
    if not dialect.whitespace:
        return str(path)
    try:
        lines = pl.read_csv(
            str(path),
            has_header=False,
            separator="\x1f",
            quote_char=None,
            schema={"line": pl.Utf8},
            encoding="utf8-lossy" if dialect.lossy else "utf8",
            eol_char="\r" if dialect.cr_only else "\n",
            glob=False,
        )
    except _READ_ERRORS:  # a \x1f byte in the text: the slow way
        data = path.read_bytes().removeprefix(b"\xef\xbb\xbf")
        data = data.replace(b"\r", b"\n") if dialect.cr_only else data
        return _WS_RUNS.sub(b",", _WS_EDGES.sub(b"", data))
    fixed = lines.select(
        pl.col("line").str.strip_chars(" \t\r\ufeff").str.replace_all(r"[ \t]+", ",")
    )
    buf = io.BytesIO()
    fixed.write_csv(buf, include_header=False, quote_style="never")
    return buf.getvalue()


def _options(dialect: Dialect) -> dict[str, Any]:
    return {
        "has_header": dialect.header,
        "separator": "," if dialect.whitespace else dialect.delimiter,
        "comment_prefix": "#" if dialect.comments else None,
        "quote_char": '"',
        "skip_lines": dialect.skip_lines,
        "with_column_names": dialect.column_names,
        "encoding": "utf8-lossy" if dialect.lossy else "utf8",
        "decimal_comma": dialect.decimal_comma and not dialect.whitespace,
        "eol_char": "\r" if dialect.cr_only and not dialect.whitespace else "\n",
        "glob": False,
    }


def _cannot_read(path: Path, err: Exception) -> LogError:
    text = (str(err).strip().splitlines() or [type(err).__name__])[0]
    if "os error 12" in text or "allocate" in text.lower():
        return LogError(
            f"{path}: not enough memory to read this CSV ({path.stat().st_size / 1e9:.3g} GB) "
            f"({text}); read a part of it, or free memory"
        )
    return LogError(f"{path}: cannot be read as CSV: {text}")


def _last_line(tail: bytes, size: int, dialect: Dialect, width: int) -> tuple[bool, list[str]]:
    """(drop the last row, the notes) from the `tail` of a file of `size` bytes: a last line
    without a line break, and with fewer fields than the header, is a file cut short."""
    eol = b"\r" if dialect.cr_only else b"\n"
    if tail.endswith(eol) or not tail.strip() or (eol not in tail and size > len(tail)):
        return False, []
    last = tail.rsplit(eol, 1)[-1].decode("utf-8", errors="replace").strip("\r\ufeff")
    if not last.strip() or last.lstrip().startswith("#"):
        return False, []
    fields = split_fields(last, dialect.delimiter)
    if len(fields) < width:
        return True, [
            f"the last line has {len(fields)} of {width} fields and no line break: the file "
            "looks cut short; that row is skipped"
        ]
    return False, ["the file does not end with a line break: it may have been cut short"]


def _footer(df: pl.DataFrame, names: list[str], dialect: Dialect) -> int:
    """How many of the last rows (at most 3) are not data, e.g. an 'END OF LOG' line."""
    rows: list[int] = []
    if df.height < 10:
        return 0  # too short to tell a footer from data
    for name in names:
        col = df.get_column(name)
        if col.dtype != pl.Utf8:
            continue
        bad = np.flatnonzero(numeric_strings(col, dialect.decimal_comma)[1].to_numpy())
        if bad.size > 3:
            return 0  # not a footer: the column is not numeric (reported as such)
        rows += bad.tolist()
    return 0 if not rows or min(rows) < df.height - 3 else df.height - min(rows)


def _duplicates(path: Path, header: list[str], wanted: list[str]) -> None:
    """Refuse a wanted column whose name the header holds twice (polars renames the second)."""
    for name in wanted:
        again = [
            i for i, h in enumerate(header) if re.fullmatch(re.escape(name) + r"_duplicated_\d+", h)
        ]
        if again and name in header:
            where = [header.index(name), *again]
            raise LogError(
                f"{path}: the header names {len(where)} columns '{name}' (columns "
                f"{', '.join(str(i + 1) for i in where)}): the config cannot tell them apart; "
                "rename them"
            )


_READ_ERRORS = (ComputeError, NoDataError, ShapeError, SchemaError, OSError)


def _header(path: Path, source: str | bytes, dialect: Dialect) -> list[str]:
    try:
        return pl.read_csv(source, n_rows=0, **_options(dialect)).columns
    except NoDataError:
        return []
    except _READ_ERRORS as err:
        raise _cannot_read(path, err) from err


def _drop_trailing_blank(df: pl.DataFrame) -> pl.DataFrame:
    """Blank last lines come out as all-null rows: drop them."""
    if df.height == 0 or df.width == 0 or any(v is not None for v in df.row(df.height - 1)):
        return df
    rows = np.flatnonzero(df.select(~pl.all_horizontal(pl.all().is_null())).to_series().to_numpy())
    return df.head(int(rows[-1]) + 1 if rows.size else 0)


def _read(
    path: Path,
    source: str | bytes,
    dialect: Dialect,
    cols: list[str] | list[int] | None = None,
    overrides: dict[str, Any] | None = None,
) -> pl.DataFrame:
    opts = _options(dialect)
    try:
        try:
            df = pl.read_csv(
                source, columns=cols, schema_overrides=overrides, infer_schema_length=10000, **opts
            )
        except ComputeError:
            # a type inferred from the first rows broke later (1 → 1.5, 3 → "n/a"): all as text
            # (used columns converted and checked one by one), "#" lines skipped (sniffed or not)
            opts["comment_prefix"] = "#"
            df = pl.read_csv(source, columns=cols, infer_schema=False, **opts)
    except NoDataError:
        return pl.DataFrame()
    except _READ_ERRORS as err:
        raise _cannot_read(path, err) from err
    return _drop_trailing_blank(df)


def _numeric(df: pl.DataFrame, name: str, path: Path, dialect: Dialect) -> F64:
    """Column `name` (read_csv has refused the wanted columns the header lacks) as float64."""
    col = df.get_column(name)
    if col.dtype.is_numeric() or col.dtype == pl.Boolean:
        return col.cast(pl.Float64).to_numpy()
    if col.dtype == pl.Null:
        raise LogError(f"{path}: column '{name}' holds no values")
    if col.dtype != pl.Utf8:
        raise LogError(f"{path}: column '{name}' is not numeric ({col.dtype})")
    num, bad = numeric_strings(col, dialect.decimal_comma)
    if bad.any():
        rows = np.flatnonzero(bad.to_numpy())
        shown = ", ".join(f"row {int(i) + 1}: {col[int(i)]!r}" for i in rows[:3])
        raise LogError(
            f"{path}: column '{name}' is not numeric: {rows.size} of {col.len()} values are not "
            f"numbers ({shown})"
        )
    if num.null_count() == num.len():
        raise LogError(f"{path}: column '{name}' holds no values")
    return num.to_numpy()


def _time(col: pl.Series, path: Path, dialect: Dialect, unit: str | None) -> TimeColumn:
    name = col.name
    tc = to_time(col, dialect.decimal_comma, unit)
    if unit is not None and tc is not None and tc.unit == "datetime":
        raise LogError(
            f"{path}: signals.time_unit = '{unit}', but time column '{name}' holds date/time "
            "strings (their unit is read from them): remove signals.time_unit"
        )
    if tc is None:
        first = col.drop_nulls().head(3).to_list()
        raise LogError(
            f"{path}: time column '{name}' holds neither numbers nor date/time strings "
            f"(first values: {first})"
        )
    if not np.isfinite(tc.seconds).any():
        raise LogError(f"{path}: time column '{name}' holds no values")
    return tc


def read_csv(path: Path, signals: SignalsConfig, with_states: bool = True) -> RawLog:
    """Read the time, u, y (and optional truth) columns of a CSV / text log; the true-state
    columns only `with_states` (they cost memory on long logs and only the observer uses them).

    The unit of a numeric time column is `signals.time_unit`, else guessed (see
    :mod:`slpv_cli.io.text_format`); date/time strings become seconds since the epoch."""
    tail = _check_file(path)
    dialect = sniff(path)
    source = _source(path, dialect)
    wanted = [c for c in (signals.time, signals.u, signals.y, signals.truth) if c]
    wanted = list(dict.fromkeys(wanted + list(signals.truth_states if with_states else ())))
    header = _header(path, source, dialect)
    if missing := [c for c in wanted if c not in header]:
        more = f", … ({len(header)} in all)" if len(header) > 20 else ""
        raise LogError(
            f"{path}: no column '{missing[0]}' (columns: {', '.join(header[:20])}{more})"
        )
    _duplicates(path, header, wanted)
    drop_last, tail_notes = _last_line(tail, path.stat().st_size, dialect, len(header))
    notes = [*dialect.notes, *tail_notes]
    if csv_chunks.eligible(path, dialect) and (
        chunked := csv_chunks.read_chunked(path, dialect, header, wanted, signals.truth)
    ):  # numeric columns, so no footer can be there
        rows = chunked.rows - int(drop_last)
        cols = chunked.columns  # (and the truth as a Categorical)
        truth = chunked.truth.head(rows) if signals.truth and chunked.truth is not None else None
        return _raw_log(
            path, dialect, signals, rows,
            lambda c: np.asarray(cols[c][:rows], dtype=np.float64),  # as `_numeric` of numbers
            lambda c: pl.Series(c, cols[c][:rows]), truth, with_states, notes,
        )  # fmt: skip
    overrides = {signals.truth: pl.Utf8} if signals.truth else None
    # polars wants indices for header-less files (its own names are column_0, …)
    select = wanted if dialect.header else [header.index(c) for c in wanted]
    df = _read(path, source, dialect, select, overrides)
    if drop_last and df.height:
        df = df.head(df.height - 1)
    footer = _footer(df, [c for c in (signals.time, signals.u, signals.y) if c], dialect)
    if footer:
        first = next(v for v in df.row(df.height - footer) if v is not None)
        notes.append(f"the last {footer} row(s) are not data ({first!r} …): skipped")
        df = df.head(df.height - footer)
    truth = df.get_column(signals.truth).cast(pl.Utf8) if signals.truth and df.height else None
    return _raw_log(
        path, dialect, signals, df.height, lambda c: _numeric(df, c, path, dialect),
        df.get_column, truth, with_states, notes,
    )  # fmt: skip


def _raw_log(
    path: Path,
    dialect: Dialect,
    signals: SignalsConfig,
    rows: int,
    number: Callable[[str], F64],
    column: Callable[[str], pl.Series],
    truth: pl.Series | None,
    with_states: bool,
    notes: list[str],
) -> RawLog:
    """The RawLog of `rows` rows: u, y and the true states by `number(name)` (float64), the
    time from `column(name)` (its unit and notes by `_time`)."""
    if rows <= 0:
        raise LogError(f"{path}: the log has no rows")
    u, y = number(signals.u), number(signals.y)
    if signals.time:
        tc = _time(column(signals.time), path, dialect, signals.time_unit)
        t = tc.seconds
        notes += [f"time column '{signals.time}': {n}" for n in tc.notes]
        if tc.format:
            notes.append(f"time column '{signals.time}': date/time strings ({tc.format}), UTC")
    else:
        assert signals.sample_time is not None
        t = np.arange(rows, dtype=np.float64) * float(signals.sample_time)
    states = None
    if with_states and signals.truth_states:
        states = Spill().stack([number(c) for c in signals.truth_states])
    return RawLog(str(path), "csv", t, u, y, truth=truth, truth_states=states, notes=tuple(notes))


def _monotonic(values: F64) -> bool:
    if values.size < 3 or not np.all(np.isfinite(values)):
        return False
    return bool(values[-1] > values[0] and np.all(np.diff(values) >= 0))


def _find_time(
    df: pl.DataFrame, numeric: dict[str, F64], dates: list[str], dialect: Dialect
) -> tuple[str, TimeColumn] | None:
    """A column named like time, else the first date-string column, else the first
    non-decreasing numeric one."""
    named = [n for n in df.columns if time_name_rank(n) is not None]
    named = sorted(named, key=lambda n: time_name_rank(n) or 0) + dates  # (stable)
    for name in chain(named, (n for n, values in numeric.items() if _monotonic(values))):
        col = df.get_column(name)  # (the non-decreasing ones, tried last, hold no nulls)
        if col.null_count() < col.len() and (tc := to_time(col, dialect.decimal_comma)) is not None:
            return name, tc
    return None


def _text_number_note(col: pl.Series) -> str:
    """Why polars left a numeric column as text (padding, blank cells, 'nan')."""
    stripped = col.str.strip_chars()
    parts = []
    padded = col.filter((stripped != col) & (stripped != ""))
    if padded.len():
        parts.append(f"numbers padded with spaces ({_examples(padded)})")
    if (stripped == "").any():
        parts.append("cells holding only spaces (missing)")
    words = col.filter(stripped.str.contains(r"^[-+]?(?i:nan|inf|infinity)$"))
    if words.len():
        parts.append(f"{_examples(words)} as text")
    return "; ".join(parts or ["numbers stored as text"]) + ": read as numbers"


def _examples(col: pl.Series) -> str:
    """Up to 3 distinct non-blank values of a text column, as reprs."""
    vals = col.filter(col.str.strip_chars() != "").unique(maintain_order=True).head(3).to_list()
    return ", ".join(repr(v) for v in vals)


def inspect_csv(path: Path) -> LogInfo:
    """Columns, types, counts, the detected time column (with its span, rate and jitter) and the
    dialect of a CSV / text log, for ``slpv inspect``."""
    _check_file(path)
    dialect = sniff(path)
    df = _read(path, _source(path, dialect), dialect)
    notes = list(dialect.notes)
    if not dialect.header and not dialect.comment_header:
        notes.append(
            f"no header row: the columns are named column_1 … column_{df.width}; "
            "use these names in [signals]"
        )
    if (
        dialect.trailing_delimiter
        and df.width > 1
        and df.columns[-1] == f"column_{df.width}"
        and df.get_column(df.columns[-1]).null_count() == df.height
    ):
        df = df.drop(df.columns[-1])
        notes.append("every line ends with the delimiter: the empty last column is ignored")
    if df.height == 0:
        notes.append("the table has no rows")

    numeric: dict[str, F64] = {}
    dates: list[str] = []
    topics: list[TopicInfo] = []
    for name in df.columns:
        col = df.get_column(name)
        dtype, count = str(col.dtype), col.len() - col.null_count()
        note: str | None = None
        if col.dtype.is_numeric() or col.dtype == pl.Boolean:
            numeric[name] = col.cast(pl.Float64).to_numpy()
        elif col.null_count() == col.len():
            note = "empty column (no values)"
        elif col.dtype == pl.Utf8:
            num, bad = numeric_strings(col, dialect.decimal_comma)
            if not bad.any():
                numeric[name] = num.to_numpy()
                dtype, count = str(pl.Float64), num.len() - num.null_count()
                note = _text_number_note(col)
            elif (parsed := parse_datetimes(col)) is not None:
                note = f"date/time strings ({parsed[1]}): usable as signals.time, not as u or y"
                dates.append(name)
            else:
                note = f"text ({_examples(col)}): not usable as u or y"
        else:
            note = f"{col.dtype}: not usable as u or y"
        fields = [name] if name in numeric else []
        if fields and numeric[name].size and not np.isfinite(numeric[name]).any():
            note = "all values are NaN"
        # (start, end, rate and jitter: the time column's, below)
        topics.append(TopicInfo(name, dtype, count, None, None, None, None, fields, note))

    found = _find_time(df, numeric, dates, dialect) if df.height else None
    start_ns = end_ns = None
    details: dict[str, object] = {
        "delimiter": DELIMITER_NAMES[dialect.delimiter],
        "header": "yes" if dialect.header else "no",
    }
    if found is not None:
        time_name, tc = found
        stamps = tc.stamps_ns()
        if stamps.size:
            start_ns, end_ns = int(stamps.min()), int(stamps.max())
        rate, jitter = rate_and_jitter(stamps)
        what = f"date/time strings ({tc.format})" if tc.format else f"time stamps in {tc.unit}"
        note = "; ".join([f"the time column: {what}", *tc.notes])
        if tc.format:
            note += "; give it as signals.time"
        at = df.columns.index(time_name)
        topics[at] = replace(
            topics[at], start_ns=start_ns, end_ns=end_ns, rate_hz=rate, jitter=jitter, note=note
        )
        details.update(time_column=time_name, time_unit=tc.format or tc.unit)
    elif df.height:
        notes.append("no time column: give signals.sample_time (rows are equally spaced)")
    details.update(rows=df.height, columns=df.width)
    if dialect.decimal_comma:
        details["decimal_comma"] = True
    if dialect.lossy:
        details["encoding"] = "not UTF-8 (undecodable bytes replaced)"
    return LogInfo(str(path), "csv", start_ns, end_ns, topics, notes=notes, details=details)

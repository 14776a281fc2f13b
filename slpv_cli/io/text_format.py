"""Dialect sniffing and time-column interpretation for CSV and whitespace-delimited text logs.

Only the first 16 KiB of a file are sniffed (up to 1 MiB when the first lines are very long).

Dialect rules
-------------
* Encoding: UTF-8, with or without a BOM (the BOM is dropped). A file that is not valid UTF-8 but
  looks like text (e.g. Latin-1 "°C" in a header) is read with invalid bytes replaced (a note
  says so). NUL bytes, a UTF-16 BOM, or more than 5 % control bytes mean binary: a LogError.
* Lines before the first table line that are blank, start with ``#`` (after spaces), or are an
  Excel ``sep=;`` hint are skipped; ``#`` lines later in the file are comments too.
* Delimiter, tried on up to 200 table lines (quotes honoured): a delimiter is *consistent* when
  at least 90 % of the lines split into the same number (≥ 2) of fields. ``;`` wins when it is
  consistent and its fields are decimal-comma numbers or at least as many as the ``,`` split
  gives (``1,5;2,5`` → semicolons with decimal commas); then ``,``; then a tab, unless the tab
  fields are padded with spaces (``"   1.0e-01\\t   1.0e+02\\t"``), which is read as runs of
  whitespace; then runs of spaces/tabs; then a tab. One field per line is a one-column table.
  Anything else (prose such as a dataset description) is a LogError. Whitespace-delimited files
  do not honour quotes.
* Header row: a first table line holding any number is data (a date string next to numbers is
  data too). A first line without numbers is a header when some column below it is numeric;
  when nothing below is numeric either (an all-text table) it is a header unless all its fields
  look like dates/times, like the lines below.
* Header-less columns are ``column_1``, ``column_2``, … (1-based, as dataset descriptions count:
  "Column 1: time-steps"; not polars' ``column_0``…), or the names on the last comment line before
  the data when it holds one per column (numpy ``savetxt(header=...)`` writes ``# t u y``).
* Column names are stripped of surrounding spaces (``" u"`` → ``"u"``); an empty name (a
  trailing delimiter gives one) becomes ``column_<i>``; duplicates get ``_2``, ``_3``, ….
* Numbers padded with spaces (``" 0.000"``) and cells holding only spaces are accepted: such
  columns are stripped and converted when used (empty → missing).

Time columns
------------
* The time column shown by ``inspect`` is the first column named ``t``, ``time``, ``timestamp``,
  ``stamp``, … (case-insensitive; leading ``%``/``_`` ignored, so ``%time`` and ``__time``
  count), then a name ending in ``time``/``stamp`` (``field.header.stamp``); failing that, the
  first numeric column that is non-decreasing and not constant (``column_1`` of a header-less
  file with time steps). ``Ts`` is a sample *time*, not a time stamp, and is not taken.
* Date/time strings (ISO 8601 with ``T`` or a space, optional fraction and ``Z``/``±hh:mm``;
  ``Y/m/d``, ``m/d/Y``, ``d/m/Y``, ``d.m.Y`` with a time; a date alone; a time of day alone) are
  parsed with polars ``str.to_datetime``; the first format that parses every value wins, a
  non-decreasing result preferred (``m/d`` before ``d/m`` when both do). Times without a zone
  are taken as UTC; the result is seconds since the Unix epoch (time of day: since midnight).
* Numeric time columns: a unit in the name (``t_ns``, ``time[ms]``, ``stamp_us``, ``nsec``); then
  the magnitude: values in the epoch range of 1980–2100 in s, ms, µs or ns (3.2e8–4.2e9 s) take
  that unit (1.7e18 → ns); integer values that are no epoch and step by ≥ 1000 are counts of ms,
  µs or ns: the unit that puts the median rate closest to 100 Hz is taken (a guess, reported by
  ``inspect``); anything else is seconds.
"""

from __future__ import annotations

import csv
import math
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from slpv_cli.errors import LogError
from slpv_cli.io.messages import F64, I64

SNIFF_BYTES = 16 * 1024
SNIFF_MAX_BYTES = 1024 * 1024
SNIFF_LINES = 200
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
DELIMITER_NAMES = {",": "comma", ";": "semicolon", "\t": "tab", " ": "whitespace"}


@dataclass(frozen=True)
class Dialect:
    """How to read one text table (see the module docstring)."""

    delimiter: str  # ",", ";", "\t", or " " for runs of spaces/tabs
    header: bool
    skip_lines: int  # leading blank / comment / "sep=" lines before the first table line
    decimal_comma: bool = False
    lossy: bool = False  # not valid UTF-8: invalid bytes replaced
    comment_header: tuple[str, ...] | None = None  # names taken from the last leading comment
    trailing_delimiter: bool = False  # every line ends with the delimiter (an empty last column)
    comments: bool = False  # "#" lines after the first table line (polars is slower with them)
    notes: tuple[str, ...] = ()
    cr_only: bool = False  # lines end in a lone CR (classic Mac OS): read as line breaks

    @property
    def whitespace(self) -> bool:
        return self.delimiter == " "

    def column_names(self, names: list[str]) -> list[str]:
        """polars' raw names → the names a user puts in the config."""
        if not self.header:  # the comment line's names if they fit, else column_1, column_2, …
            ch = self.comment_header or ()
            ch = ch if len(names) - 1 <= len(ch) <= len(names) else ()
            names = [*ch, *([""] * (len(names) - len(ch)))]
        return clean_names(names)


def clean_names(names: list[str]) -> list[str]:
    seen: dict[str, None] = {}  # (in order)
    for i, raw in enumerate(names):
        name = raw.replace("\ufeff", "").strip()
        if len(name) >= 2 and name[0] == name[-1] == '"':
            name = name[1:-1].strip()
        name = name or f"column_{i + 1}"
        base, k = name, 2
        while name in seen:
            name = f"{base}_{k}"
            k += 1
        seen[name] = None
    return list(seen)


def _read_sample(path: Path) -> tuple[bytes, bool]:
    """The first SNIFF_BYTES (more for very long lines) and whether that is the whole file."""
    with path.open("rb") as fh:
        data = fh.read(SNIFF_BYTES)
        while data.count(b"\n") < 4 and len(data) < SNIFF_MAX_BYTES:
            more = fh.read(len(data))
            if not more:
                return data, True
            data += more
        return data, not fh.read(1)


def _decode(path: Path, sample: bytes, complete: bool) -> tuple[str, bool]:
    if sample.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise LogError(f"{path}: is UTF-16 encoded text; save it as UTF-8 to read it")
    if b"\x00" in sample:
        raise LogError(f"{path}: is a binary file (NUL bytes), not a CSV or text table")
    control = sum(1 for b in sample if b < 32 and b not in (9, 10, 13)) + sample.count(b"\x7f")
    if control > 0.05 * len(sample):
        raise LogError(f"{path}: is a binary file (control bytes), not a CSV or text table")
    if not complete:
        cut = sample.rfind(b"\n")
        sample = sample[: cut + 1] if cut >= 0 else sample
    try:
        return sample.decode("utf-8-sig"), False
    except UnicodeDecodeError:
        text = sample.decode("utf-8-sig", errors="replace")
    if text.count("\ufffd") > 0.05 * max(len(text), 1):
        raise LogError(f"{path}: unreadable encoding (neither UTF-8 nor mostly text)")
    return text, True


def _is_number(text: str, decimal_comma: bool = False) -> bool:
    try:  # (float strips blanks; "" is no number)
        float(text.replace(",", ".") if decimal_comma else text)
    except ValueError:
        return False
    return True


_BLANKS = re.compile(r"[ \t]+")


def split_fields(line: str, delimiter: str) -> list[str]:
    if delimiter == " ":  # spaces and tabs only, as the reader does (str.split() takes more)
        text = line.strip(" \t\r")
        return [f.strip('"') for f in _BLANKS.split(text)] if text else []
    try:
        return next(csv.reader([line], delimiter=delimiter, skipinitialspace=False), [])
    except csv.Error:  # a stray CR or NUL inside the line
        return line.split(delimiter)


_DECIMAL_COMMA = re.compile(r"^\s*[-+]?\d+,\d+(?:[eE][-+]?\d+)?\s*$")


def _choose_delimiter(path: Path, lines: list[str], hint: str | None) -> tuple[str, bool]:
    """(delimiter, decimal_comma)."""
    splits = {d: [split_fields(line, d) for line in lines] for d in (";", ",", "\t", " ")}
    stats: dict[str, tuple[int, float]] = {}  # the most common field count, its share of lines
    for d, fs in splits.items():
        mode, hits = Counter(len(f) for f in fs).most_common(1)[0]
        stats[d] = mode, hits / len(fs)

    def consistent(d: str) -> bool:
        mode, frac = stats[d]
        return mode >= 2 and frac >= 0.9

    def decimal_commas(d: str) -> bool:
        cells = [c for fs in splits[d] for c in fs if "," in c]
        return bool(cells) and all(_DECIMAL_COMMA.match(c) for c in cells)

    if hint is not None:
        return hint, hint == ";" and decimal_commas(";")
    if consistent(";") and (decimal_commas(";") or stats[";"][0] >= stats[","][0]):
        return ";", decimal_commas(";")
    if consistent(","):
        return ",", False
    if consistent("\t"):
        cells = [c for fs in splits["\t"] for c in fs if c]
        padded = sum(1 for c in cells if c != c.strip())
        if padded <= 0.5 * len(cells) or not consistent(" "):
            return "\t", False
    if consistent(" "):
        return " ", False
    if stats[","][0] == 1 and stats[","][1] >= 0.9 and stats[" "][0] == 1:
        return ",", False  # one value per line
    counts = sorted({len(f) for f in splits[" "]})[:6]
    raise LogError(
        f"{path}: does not look like a table: no delimiter (comma, semicolon, tab, whitespace) "
        f"splits the first lines into the same number of fields (whitespace gives "
        f"{', '.join(map(str, counts))} … fields per line); is it a description or a report?"
    )


_DATE_LIKE = re.compile(r"^\s*\d{1,4}[-/.:]\d{1,2}")


def _has_header(rows: list[list[str]], decimal_comma: bool) -> bool:
    first, rest = rows[0], rows[1:]
    if any(_is_number(c, decimal_comma) for c in first):
        return False
    for j, cell in enumerate(first):
        if not cell.strip():
            continue
        below = [r[j] for r in rest if j < len(r) and r[j].strip()]
        if below and sum(_is_number(c, decimal_comma) for c in below) >= 0.5 * len(below):
            return True
    # no numeric column below to contrast with: an all-text table keeps its first line as the
    # header, unless that line is all dates/times (then it is data like the lines below)
    return not all(_DATE_LIKE.match(c) for c in first if c.strip())


def sniff(path: Path) -> Dialect:
    """The dialect of the text table at `path` (LogError if it is binary or not a table)."""
    sample, complete = _read_sample(path)
    cr_only = b"\r" in sample and b"\n" not in sample
    if cr_only:
        sample = sample.replace(b"\r", b"\n")
    text, lossy = _decode(path, sample, complete)
    all_lines = text.split("\n")
    if not complete and all_lines and all_lines[-1] == "":
        all_lines.pop()
    skip = 0
    hint: str | None = None
    last_comment: str | None = None
    for i, raw in enumerate(all_lines):
        stripped = raw.strip()
        if i == 0 and (sep := re.fullmatch(r" *sep=(.)\s*", raw.rstrip("\r"))):
            hint = sep.group(1)
        elif stripped.startswith("#"):
            last_comment = stripped.lstrip("#").strip()
        elif stripped:
            break
        skip += 1
    body = [raw.rstrip("\r") for raw in all_lines[skip:] if raw.strip()]
    lines = [line for line in body if not line.lstrip().startswith("#")][:SNIFF_LINES]
    # leading comments are skipped by line count; only later ones need polars' comment_prefix
    comments = any(line.lstrip().startswith("#") for line in body)
    if not lines:
        what = "only comments and blank lines" if skip and last_comment is not None else "empty"
        raise LogError(f"{path}: the file is {what}: no table found")
    delimiter, decimal_comma = _choose_delimiter(path, lines, hint)
    rows = [split_fields(line, delimiter) for line in lines]
    header = _has_header(rows, decimal_comma)
    notes: list[str] = []
    comment_header: tuple[str, ...] | None = None
    if not header and last_comment:
        names = split_fields(last_comment, delimiter)
        width = Counter(len(r) for r in rows).most_common(1)[0][0]
        if len(names) in (width, width - 1) and not any(_is_number(n) for n in names):
            comment_header = tuple(names)
            notes.append(f"column names taken from the comment line '# {last_comment}'")
    trailing = delimiter != " " and all(line.rstrip().endswith(delimiter) for line in lines)
    if lossy:
        notes.append("the file is not valid UTF-8: undecodable bytes were replaced")
    if decimal_comma:
        notes.append("numbers use a decimal comma")
    if cr_only:
        notes.append("lines end in a lone CR (classic Mac OS line endings): read as line breaks")
    return Dialect(
        delimiter=delimiter,
        header=header,
        skip_lines=skip,
        decimal_comma=decimal_comma,
        lossy=lossy,
        comment_header=comment_header,
        trailing_delimiter=trailing,
        comments=comments,
        notes=tuple(notes),
        cr_only=cr_only,
    )


_TIME_NAMES = re.compile(
    r"t|time|times|timestamp|timestamps|stamp|datetime|date_time|date|time_s|t_s|time_sec|sec|secs"
    r"|seconds|elapsed|elapsed_time|zeit|temps|tiempo|tempo"
)
_UNIT_IN_NAME = re.compile(
    r"(?<![a-z])(ns|nsec|nanosec\w*|us|usec|µs|microsec\w*|ms|msec|millis\w*)(?![a-z])"
)


def time_name_rank(name: str) -> int | None:
    """0: a plain time name, 1: ends in time/stamp, None: not a time name."""
    key = name.strip().lower().lstrip("%_#@. ")
    base = re.sub(r"[\s\[\(].*$", "", key)  # "time [s]", "t (ms)"
    base = re.sub(r"_(ns|us|ms|s|sec|nsec|usec|msec)$", "", base)
    if _TIME_NAMES.fullmatch(base) or _TIME_NAMES.fullmatch(key):
        return 0
    return 1 if re.search(r"(time|stamp)$", base) else None


def unit_from_name(name: str) -> str | None:
    m = _UNIT_IN_NAME.search(name.lower())
    word = m.group(1) if m else ""
    if word.startswith("n"):
        return "ns"
    if word.startswith(("u", "µ", "micro")):
        return "us"
    return "ms" if word else None


_EPOCH_S = (3.15e8, 4.2e9)  # 1980 … 2100


def guess_time_unit(values: F64, integral: bool) -> tuple[str, str | None]:
    """(unit, note) for numeric time stamps without a declared unit (see the module docstring)."""
    if values.size == 0:
        return "s", None
    lo, hi = float(np.min(values)), float(np.max(values))
    finite = values
    if not (math.isfinite(lo) and math.isfinite(hi)):
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            return "s", None
        lo, hi = float(np.min(finite)), float(np.max(finite))
    for unit in ("s", "ms", "us", "ns"):
        scale = 1.0 / TIME_UNITS[unit]
        if _EPOCH_S[0] * scale <= lo and hi <= _EPOCH_S[1] * scale:
            note = None if unit == "s" else f"epoch time stamps in {unit} (from their magnitude)"
            return unit, note
    steps = np.diff(finite) if integral else finite[:0]
    steps = steps[steps > 0]
    step = float(np.median(steps)) if steps.size else 0.0
    if step >= 1000:
        unit = min(
            ("ms", "us", "ns"), key=lambda u: abs(math.log10(1.0 / (step * TIME_UNITS[u])) - 2.0)
        )
        rate = 1.0 / (step * TIME_UNITS[unit])
        return unit, (
            f"integer time stamps stepping by {step:g}: taken as {unit} ({rate:.4g} Hz); a guess "
            "from the step: if it is wrong, set signals.time_unit"
        )
    return "s", None


@dataclass(frozen=True)
class TimeColumn:
    """One column read as time stamps: seconds (float64, NaN where missing), the unit it was read
    in, and for integer / date-string stamps the exact ns values."""

    seconds: F64
    unit: str  # "s", "ms", "us", "ns", or "datetime"
    format: str | None = None  # the date/time format, for date strings
    exact_ns: I64 | None = None  # nulls dropped
    notes: list[str] = field(default_factory=list)

    def stamps_ns(self) -> I64:
        """The non-missing stamps in ns (int64)."""
        if self.exact_ns is not None:
            return self.exact_ns
        sec = self.seconds[np.isfinite(self.seconds)]
        return np.round(sec * 1e9).astype(np.int64)


_DT_FORMATS: tuple[tuple[str, bool], ...] = (
    ("%Y-%m-%d %H:%M:%S%.f", False),
    ("%Y-%m-%d %H:%M:%S%.f%#z", True),
    ("%Y/%m/%d %H:%M:%S%.f", False),
    ("%m/%d/%Y %H:%M:%S%.f", False),
    ("%d/%m/%Y %H:%M:%S%.f", False),
    ("%d.%m.%Y %H:%M:%S%.f", False),
    ("%Y-%m-%d %H:%M", False),
    ("%m/%d/%Y %H:%M", False),
    ("%d/%m/%Y %H:%M", False),
    ("%Y-%m-%d", False),
    ("%m/%d/%Y", False),
    ("%d/%m/%Y", False),
    ("%d.%m.%Y", False),
)
_TIME_OF_DAY = "%H:%M:%S%.f"


def _normalize_dt(s: pl.Series) -> pl.Series:
    s = s.str.strip_chars().str.strip_chars('"').str.strip_chars()
    s = s.str.replace(r"^(\d{4}-\d\d-\d\d)[T_](\d)", "$1 $2")
    return s.str.replace(r"(\d)\s*Z$", "$1+00:00").str.replace(r"(\d)\s+([+-]\d\d:?\d\d)$", "$1$2")


def _dt_ns(s: pl.Series, fmt: str, aware: bool) -> pl.Series:
    if fmt == _TIME_OF_DAY:
        return s.str.to_time(fmt, strict=False).cast(pl.Int64)  # ns since midnight
    d = s.str.to_datetime(fmt, strict=False, time_unit="ns", time_zone="UTC" if aware else None)
    return d.dt.timestamp("ns")


def parse_datetimes(col: pl.Series) -> tuple[pl.Series, str] | None:
    """Int64 ns (since the epoch, or since midnight for a time of day) and the format, or None
    when no known format parses every value."""
    s = _normalize_dt(col.cast(pl.Utf8))
    s = pl.select(pl.when(s == "").then(None).otherwise(s)).to_series()
    valid = s.drop_nulls()
    if valid.len() == 0:
        return None
    probe = valid.head(500)
    fits: list[tuple[str, bool, bool]] = []
    for fmt, aware in (*_DT_FORMATS, (_TIME_OF_DAY, False)):
        try:
            ns = _dt_ns(probe, fmt, aware)
        except (pl.exceptions.ComputeError, pl.exceptions.InvalidOperationError):
            continue
        if ns.null_count() == 0:
            fits.append((fmt, aware, bool(np.all(np.diff(ns.to_numpy()) >= 0))))
    fits.sort(key=lambda f: not f[2])  # stable: the listed order among equals
    for fmt, aware, _ in fits:
        ns = _dt_ns(s, fmt, aware)
        if ns.null_count() == s.null_count():
            return ns, fmt
    return None


def numeric_strings(col: pl.Series, decimal_comma: bool) -> tuple[pl.Series, pl.Series]:
    """A string column as Float64 (stripped, "" → null) and the mask of cells that are not
    numbers."""
    s = col.str.strip_chars()
    s = pl.select(pl.when(s == "").then(None).otherwise(s)).to_series()
    if decimal_comma:
        s = s.str.replace(",", ".", literal=True)
    f = s.cast(pl.Float64, strict=False)
    return f, s.is_not_null() & f.is_null()


def to_time(
    col: pl.Series, decimal_comma: bool = False, unit: str | None = None
) -> TimeColumn | None:
    """Interpret one column as time stamps; None when it is neither numbers nor date strings.
    `unit` (signals.time_unit) is the unit of a numeric column, instead of the guess."""
    notes: list[str] = []
    ns = fmt = None
    if col.dtype in (pl.Datetime, pl.Date):
        ns = col.cast(pl.Datetime("ns")).dt.timestamp("ns")
    elif col.dtype == pl.Utf8:
        num, bad = numeric_strings(col, decimal_comma)
        if bad.any():
            parsed = parse_datetimes(col)
            if parsed is None:
                return None
            ns, fmt = parsed
            if fmt == _TIME_OF_DAY:
                notes.append("times of day (seconds since midnight; a midnight wrap is not undone)")
        col = num
    if ns is not None:
        stamps = ns.drop_nulls().to_numpy().astype(np.int64)
        return TimeColumn(ns.cast(pl.Float64).to_numpy() * 1e-9, "datetime", fmt, stamps, notes)
    if not (col.dtype.is_numeric() or col.dtype in (pl.Boolean, pl.Null)):
        return None
    values = col.cast(pl.Float64).to_numpy()
    integral = col.dtype.is_integer()
    if col.dtype.is_float():
        head = values[: min(values.size, 1000)]
        head = head[np.isfinite(head)]
        integral = bool(head.size) and bool(np.all(head == np.round(head)))
    unit = unit or unit_from_name(col.name)
    if unit is None:
        unit, note = guess_time_unit(values, integral)
        if note:
            notes.append(note)
    if unit == "s":
        return TimeColumn(seconds=values, unit=unit, notes=notes)
    scale = TIME_UNITS[unit]
    exact = None
    if col.dtype.is_integer():
        exact = col.drop_nulls().cast(pl.Int64).to_numpy() * round(scale * 1e9)
    return TimeColumn(seconds=values * scale, unit=unit, exact_ns=exact, notes=notes)

"""CSV logs → RawLog (columns by name, time in seconds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from slpv_cli.config import SignalsConfig
from slpv_cli.errors import LogError
from slpv_cli.types import RawLog


def _check_file(path: Path) -> None:
    if not path.exists():
        raise LogError(f"{path}: no such file")
    if path.is_dir():
        raise LogError(f"{path}: is a directory, expected a CSV log")
    with path.open("rb") as fh:
        head = fh.read(200)
    if head.startswith(b"version https://git-lfs"):
        raise LogError(f"{path}: is a Git LFS pointer, not the log itself (run `git lfs pull`)")
    if not head.strip():
        raise LogError(f"{path}: the file is empty")


def _numeric(df: pl.DataFrame, name: str, path: Path) -> np.ndarray:
    if name not in df.columns:
        cols = ", ".join(df.columns[:20])
        raise LogError(f"{path}: no column '{name}' (columns: {cols})")
    col = df.get_column(name)
    if not col.dtype.is_numeric():
        try:
            col = col.cast(pl.Float64, strict=True)
        except pl.exceptions.InvalidOperationError:
            bad = col.head(3).to_list()
            raise LogError(
                f"{path}: column '{name}' is not numeric (first values: {bad})"
            ) from None
    return col.cast(pl.Float64).to_numpy()


def read_csv(path: Path, signals: SignalsConfig, with_states: bool = True) -> RawLog:
    """Read the time, u, y (and optional truth) columns of a CSV log; the true-state columns
    only `with_states` (they cost memory on long logs and only the observer uses them)."""
    _check_file(path)
    wanted = [c for c in (signals.time, signals.u, signals.y, signals.truth) if c]
    if with_states:
        wanted += list(signals.truth_states)
    try:
        header = pl.read_csv(path, n_rows=0).columns
        overrides = {signals.truth: pl.Utf8} if signals.truth else None
        df = pl.read_csv(
            path,
            columns=[c for c in wanted if c in header] or None,
            schema_overrides=overrides,
            infer_schema_length=10000,
        )
    except (pl.exceptions.ComputeError, pl.exceptions.NoDataError, OSError) as err:
        raise LogError(f"{path}: cannot be read as CSV: {str(err).splitlines()[0]}") from None
    missing = [c for c in wanted if c not in header]
    if missing:
        raise LogError(f"{path}: no column '{missing[0]}' (columns: {', '.join(header[:20])})")
    if df.height == 0:
        raise LogError(f"{path}: the log has no rows")
    u = _numeric(df, signals.u, path)
    y = _numeric(df, signals.y, path)
    if signals.time:
        t = _numeric(df, signals.time, path)
    else:
        assert signals.sample_time is not None
        t = np.arange(df.height) * float(signals.sample_time)
    truth = None
    if signals.truth:
        truth = df.get_column(signals.truth).cast(pl.Utf8)
    states = None
    if with_states and signals.truth_states:
        states = np.column_stack([_numeric(df, c, path) for c in signals.truth_states])
    return RawLog(source=str(path), fmt="csv", t=t, u=u, y=y, truth=truth, truth_states=states)

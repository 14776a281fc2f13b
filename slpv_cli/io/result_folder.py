"""One run's result per folder: outputs are written into a staging folder beside `--out` and
moved in at the end, after every file of an earlier result there was removed.

A crash (or an error) before the end leaves `--out` as it was; a crash while moving leaves it
without summary.json / index.json (they go first and come last), i.e. visibly incomplete, never
a mix of two runs. Files in `--out` that no slpv run writes are left alone.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from slpv_cli.errors import OutputError
from slpv_cli.io.atomic import folder_beside

RESULT_FILES = (
    "timeseries.parquet",
    "segments.csv",
    "report.html",
    "annotated.mcap",
    "summary.json",
    "index.html",
    "index.json",
)
MARKERS = ("summary.json", "index.json")  # removed first, moved in last


def _old_folders(out: Path) -> list[Path]:
    """The per-log folders of an earlier multi-log result (listed in its index.json)."""
    try:
        doc = json.loads((out / "index.json").read_text(encoding="utf-8"))
        names = [str(e["folder"]) for e in doc["logs"]]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    plain = [out / n for n in names if "/" not in n and n not in ("", ".", "..")]
    return [
        p for p in plain if p.is_dir() and not p.is_symlink() and (p / "summary.json").is_file()
    ]


def earlier_result(out: Path) -> list[Path]:
    """Every file and folder of an earlier result in `out`."""
    if not out.is_dir():
        return []
    return [out / n for n in RESULT_FILES if (out / n).exists()] + _old_folders(out)


def check_result_folder(out: Path, force: bool, inputs: list[Path]) -> None:
    """Refuse an output folder that is a file, an input or inside an input log folder, or that
    holds an earlier result (without --force)."""
    if str(out) == "":
        raise OutputError("--out: is empty; give the output folder")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    where = out.resolve()
    for p in inputs:
        src = p.resolve()
        if where == src or (src.is_dir() and where.is_relative_to(src)):
            raise OutputError(f"{out}: is inside the input log folder {p}; choose another --out")
        if src.parent == where and src.name in RESULT_FILES:
            raise OutputError(f"{out / src.name}: is one of the inputs; choose another --out")
    old = earlier_result(out)
    if old and not force:
        raise OutputError(
            f"{old[0]}: exists; pass --force to overwrite ({len(old)} existing output file(s))"
        )


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    else:
        p.unlink(missing_ok=True)


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on `folder` (flock on the directory itself: no lock file is left
    behind) so that two runs moving their results into the same place do not interleave."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _move_in(stage: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for p in sorted(earlier_result(out), key=lambda p: p.name not in MARKERS):  # markers first
        _remove(p)
    for p in sorted(stage.iterdir(), key=lambda p: p.name in MARKERS):  # ... and come last
        _remove(out / p.name)  # a foreign file or folder of the same name as an output
        p.replace(out / p.name)


@contextlib.contextmanager
def staged_folder(out: Path) -> Iterator[Path]:
    """Yield an empty staging folder beside `out`; on success `out` holds exactly its entries
    (plus what `out` held that no slpv run writes). OS errors → OutputError naming the path."""
    with folder_beside(out, f".{out.name}.staging-") as stage:
        yield stage
        with _locked(out.parent):
            _move_in(stage, out)

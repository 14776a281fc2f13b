"""The log arguments of `slpv analyze`: glob patterns the shell left alone, and the logs' size
(for the progress default). Light on purpose: a run of several logs on Dask reads its arguments
without loading the analysis (the workers load it)."""

from __future__ import annotations

import glob
from pathlib import Path

from slpv_cli.errors import LogError


def expand_logs(logs: list[Path]) -> list[Path]:
    """The logs given, with glob patterns the shell left alone (quoted) expanded."""
    out: list[Path] = []
    for p in logs:
        if not p.exists() and glob.has_magic(str(p)):
            found = sorted(Path(m) for m in glob.glob(str(p)))  # noqa: PTH207 - absolute patterns
            if not found:
                raise LogError(f"{p}: no log matches this pattern")
            out += found
        else:
            out.append(p)
    return out


def log_bytes(logs: list[Path]) -> int:
    """Total size of the logs (a bag folder: its files)."""
    total = 0
    for p in logs:
        if p.is_dir():
            total += sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
        elif p.exists():
            total += p.stat().st_size
    return total

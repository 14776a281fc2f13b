"""Log-long arrays kept in a temporary file instead of the heap, so that the memory `slpv
analyze` holds is set by its blocks and not by the log's length.

A `Spill` hands out arrays (`empty`) that are ordinary numpy arrays for small logs and, above
`min_bytes`, `np.memmap`s of an unlinked temporary file (in `directory`, by default the
`TMPDIR`): every consumer reads and writes them as any array. The pages a stage touched stay
resident only until `release()`, which the pipeline calls after each block and each stage
(``madvise(MADV_DONTNEED)``: the shared mapping's pages leave the process, their contents stay
in the file and the page cache, which the kernel may write back and evict). The file has no
name: its space is freed when the last array of it is dropped, also after a crash.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import mmap
import os
import tempfile
import threading
import time
import weakref
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

__all__ = ["SPILL_MIN_BYTES", "TRIM_EVERY_S", "Spill", "in_memory", "release", "release_all"]

SPILL_MIN_BYTES = 16 << 20  # arrays smaller than this stay on the heap (2 M float64)
COPY_BYTES = 8 << 20  # `Spill.copy` writes this much between releases
ENV_DIR = "SLPV_SPILL_DIR"  # where the temporary files go (default: TMPDIR)
TRIM_EVERY_S = 0.2  # a block loop's `release_all` trims the heap at most this often

_DONTNEED: int | None = getattr(mmap, "MADV_DONTNEED", None)  # not on Windows: pages stay
_LIVE: list[weakref.ref[np.memmap]] = []  # every spill's file-backed arrays, while alive
_LOCK = threading.Lock()
_LAST_TRIM = [-math.inf]  # _clock() of the last trim
_clock = time.monotonic


def release_all(trim_every: float = 0.0) -> None:
    """Drop the resident pages of every live file-backed array of any spill (values kept),
    and hand the heap's free pages back to the system (glibc keeps ≈ 60 MB of an hour's read)
    unless that was done less than `trim_every` seconds ago (block loops: a trim costs
    0.6–3 ms, 0.3–1.6 s of an hour's run when made per block)."""
    with _LOCK:  # also called from worker threads (the offline estimate's noise, its pool)
        _LIVE[:] = [ref for ref in _LIVE if ref() is not None]
        live = list(_LIVE)
        now = _clock()
        trim = bool(live) and _TRIM is not None and now - _LAST_TRIM[0] >= trim_every
        if trim:
            _LAST_TRIM[0] = now
    for ref in live:
        mm = getattr(ref(), "_mmap", None)
        if isinstance(mm, mmap.mmap) and not mm.closed and _DONTNEED is not None:
            mm.madvise(_DONTNEED)
    if trim:
        trim_heap()


def release(*arrays: np.ndarray) -> None:
    """Drop the resident pages of the spilled arrays these are (or are views of), and only
    theirs: a block loop's cheap release (`release_all` walks every live mapping, ≈ 2 ms on
    an 8-hour log's — 2.4 s over the grid's median passes when called per block)."""
    if _DONTNEED is None:
        return
    for a in arrays:
        base: object = a
        while base is not None and not isinstance(getattr(base, "_mmap", None), mmap.mmap):
            base = getattr(base, "base", None)
        mm = getattr(base, "_mmap", None)
        if isinstance(mm, mmap.mmap) and not mm.closed:
            mm.madvise(_DONTNEED)


def _malloc_trim() -> Callable[[int], int] | None:
    try:
        trim: Callable[[int], int] = ctypes.CDLL(
            ctypes.util.find_library("c") or "libc.so.6"
        ).malloc_trim
        return trim
    except (OSError, AttributeError):  # not glibc
        return None


_TRIM = _malloc_trim()


def trim_heap() -> None:
    """Hand the heap's free pages back to the system now (glibc's malloc_trim; nothing where
    it is missing): after a stage that freed many block-sized arrays, whether or not any
    spill is live (a message log's read: its decoded blocks, once joined)."""
    if _TRIM is not None:
        _TRIM(0)


class Spill:
    """An allocator of log-long arrays and the release of their resident pages."""

    def __init__(self, directory: str | None = None, min_bytes: int = SPILL_MIN_BYTES) -> None:
        self.directory = directory if directory is not None else os.environ.get(ENV_DIR)
        self.min_bytes = min_bytes
        self.spilled_bytes = 0

    def empty(self, shape: int | tuple[int, ...], dtype: npt.DTypeLike = np.float64) -> np.ndarray:
        """An uninitialized array; file-backed when it holds at least `min_bytes`."""
        shp = (shape,) if isinstance(shape, int) else tuple(shape)
        nbytes = int(np.prod(shp, dtype=np.int64)) * np.dtype(dtype).itemsize
        if nbytes < self.min_bytes or nbytes == 0:
            return np.empty(shp, dtype=dtype)
        try:
            with tempfile.TemporaryFile(dir=self.directory, prefix="slpv-spill-") as fh:
                fh.truncate(nbytes)
                arr = np.memmap(fh, dtype=dtype, mode="w+", shape=shp)  # the map keeps the file
        except OSError:  # no room or no such folder: the heap, as without a spill
            return np.empty(shp, dtype=dtype)
        with _LOCK:
            _LIVE.append(weakref.ref(arr))
        self.spilled_bytes += nbytes
        return arr

    def copy(self, a: np.ndarray) -> np.ndarray:
        """`a` in a spilled array: a copy, or `a` itself when it stays on the heap or is a
        spilled array already (its pages released after the copy)."""
        if isinstance(a, np.memmap):
            return a
        out = self.empty(a.shape, a.dtype)
        if not isinstance(out, np.memmap):
            return a
        rows = max(1, COPY_BYTES // max(1, out[:1].nbytes))
        for k0 in range(0, out.shape[0], rows):  # blocks of rows: a block's pages resident
            out[k0 : k0 + rows] = a[k0 : k0 + rows]
            release(out, a)
        release_all()
        return out

    def stack(self, columns: list[np.ndarray]) -> np.ndarray:
        """np.column_stack(columns) of equal-length float columns in a spilled array, written
        by blocks of rows (a block's pages resident)."""
        n = int(columns[0].shape[0]) if columns else 0
        out = self.empty((n, len(columns)), np.float64)
        rows = max(1, COPY_BYTES // max(1, 8 * len(columns)))
        for k0 in range(0, n, rows):  # blocks of rows: a block's pages resident
            for j, c in enumerate(columns):  # a few columns
                out[k0 : k0 + rows, j] = c[k0 : k0 + rows]
            release(out, *columns)
        release_all()
        return out

    def release(self) -> None:
        """Drop the resident pages of the file-backed arrays (`release_all`)."""
        release_all()

    def release_block(self) -> None:
        """`release` after a block: the heap trimmed at most every TRIM_EVERY_S."""
        release_all(TRIM_EVERY_S)

    def releasing(self, tick: Callable[[int, int], None] | None) -> Callable[[int, int], None]:
        """`tick` (if any) that also releases this spill's pages, for block-by-block stages."""

        def tick_and_release(done: int, total: int) -> None:
            self.release_block()
            if tick is not None:
                tick(done, total)

        return tick_and_release


def in_memory() -> Spill:
    """A spill that never uses a file (every array on the heap)."""
    return Spill(min_bytes=1 << 62)

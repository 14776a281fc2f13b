"""How much the machine holds: the memory budget that sizes grids and simulations."""

from __future__ import annotations

import os
from pathlib import Path


def grid_bytes_per_sample(columns: int = 16) -> int:
    """Bytes `slpv analyze` needs per grid sample for a model of `columns` = r = n + m + 1
    regressors, with margin: t, u, y, the gaps, σ̂ and σ_offline, η1, η2, Y (≈ 60 B), Ψ and θ̂
    (8 B × r each) and the copies the stages and writers make of some of them. Measured peak RSS
    per sample on the paper's system (r = 4), every default on: 230–270 B on a 1-hour log
    (fixed costs included), 170 B on 8 hours as CSV (4.9 GB), 196 B as MCAP (5.6 GB); this
    gives 352 B there (the previous flat 1,024 B refused that 8-hour 1 kHz log on a 24 GB
    machine)."""
    return 160 + 48 * columns


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable; else free physical pages; else 4 GiB)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 4 << 30


def max_samples(bytes_per_sample: int) -> int:
    """The most samples that fit in half the available memory."""
    return max(1, available_memory() // 2 // bytes_per_sample)

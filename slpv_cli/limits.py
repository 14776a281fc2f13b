"""How much the machine holds: the memory budget that sizes grids and simulations."""

from __future__ import annotations

import os
from pathlib import Path

# bytes the analysis keeps per grid sample: u, y, t, the filter states, the regressor Ψ and
# θ̂ (r ≤ 16 columns each), η1, η2, σ̂, plus the report's copies
GRID_BYTES_PER_SAMPLE = 1024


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

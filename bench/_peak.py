"""Run `slpv …` and append its own peak RSS (MB) to the file named by SLPV_PEAK_FILE.

ru_maxrss survives exec on Linux (a child forked from a big benchmark process would report the
parent's size), so this reads VmHWM — the high-water mark of this process's own memory."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from slpv_cli.cli import main


def vm_hwm_mb() -> float:
    status = Path("/proc/self/status").read_text(encoding="utf-8")
    match = re.search(r"VmHWM:\s+(\d+) kB", status)
    return int(match.group(1)) / 1024 if match else float("nan")


if __name__ == "__main__":
    sys.argv[0] = "slpv"
    try:
        main()
    finally:
        with Path(os.environ["SLPV_PEAK_FILE"]).open("a", encoding="utf-8") as fh:
            fh.write(f"{vm_hwm_mb()}\n")

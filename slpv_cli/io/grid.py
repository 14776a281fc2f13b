"""Moved to `slpv_cli.signal.grid` (signal conditioning, not I/O); kept for the two importers
outside this change (pipeline.py, bench/offline_accuracy.py) until they import it from there."""

from slpv_cli.signal.grid import BRIDGE_BUDGET, max_gap_text, to_grid

__all__ = ["BRIDGE_BUDGET", "max_gap_text", "to_grid"]

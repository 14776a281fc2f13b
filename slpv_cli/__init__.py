"""slpv: discrete and continuous state estimation for switched LPV systems.

Implements Ríos, Mincarelli, Efimov, Perruquetti, Davila, "Discrete and continuous state
estimation for switched LPV systems by parameter identification" (see ``docs`` and
``../shared/design/method.md`` for the conventions).

The Python API (``import slpv_cli as slpv``): ``slpv.analyze`` → ``Result`` (``timeseries``,
``segments``, ``summary``, ``write``), ``slpv.analyze_many``, ``slpv.inspect``, ``slpv.synth``;
user errors raise ``SlpvError`` subclasses. Loaded on first use, so ``slpv inspect`` starts fast.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

# polars' allocator (jemalloc) keeps freed pages for 0.5–1 s (polars' own setting), and after
# the parse of a 1-hour CSV that is ≈ 250 MB of resident memory held into the analysis. Given
# back at once, the peak of `slpv analyze` on that log is 956 MB every run instead of
# 1,003–1,053 (measured; 961–1,044 with 0.2 s), for ≈ 0.3 s more writing the results
# (bench/bench_analyze.py). Polars prefixes its defaults to this variable and writes it back,
# so a process started by one that imported polars inherits them: those are replaced too; a
# setting of the user's own is kept. No effect where polars was imported before slpv_cli.
if os.environ.get("_RJEM_MALLOC_CONF", "") in ("", "dirty_decay_ms:500,muzzy_decay_ms:1000"):
    os.environ["_RJEM_MALLOC_CONF"] = "dirty_decay_ms:0,muzzy_decay_ms:0"

__version__ = "0.1.0"

if TYPE_CHECKING:
    from slpv_cli.api import analyze, analyze_many, inspect, load_config, synth
    from slpv_cli.errors import (
        ClusterError,
        ConfigError,
        DataError,
        InfeasibleError,
        LogError,
        OutputError,
        SlpvError,
    )
    from slpv_cli.result import Result

_API = ("analyze", "analyze_many", "inspect", "load_config", "synth")
_ERRORS = ("SlpvError", "ConfigError", "LogError", "DataError", "OutputError",
           "InfeasibleError", "ClusterError")  # fmt: skip

__all__ = [
    "ClusterError",
    "ConfigError",
    "DataError",
    "InfeasibleError",
    "LogError",
    "OutputError",
    "Result",
    "SlpvError",
    "__version__",
    "analyze",
    "analyze_many",
    "inspect",
    "load_config",
    "synth",
]


def __getattr__(name: str) -> Any:
    import importlib

    if name in _API:
        return getattr(importlib.import_module("slpv_cli.api"), name)
    if name in _ERRORS:
        return getattr(importlib.import_module("slpv_cli.errors"), name)
    if name == "Result":
        return importlib.import_module("slpv_cli.result").Result
    raise AttributeError(f"module 'slpv_cli' has no attribute {name!r}")

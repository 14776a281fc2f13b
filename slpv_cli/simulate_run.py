"""`slpv simulate`: a config's [simulation] table → a log with the truth (CSV, MCAP, bags).

CSV columns: t, u, y, sigma, rho, x0 … x{n-1} (and theta_* with --with-theta). Message logs
(MCAP with ROS 2 CDR, ROS 2 bag with mcap or sqlite3 storage, ROS 1 bag): topics /u and /y
(std_msgs/Float64 `data`), /truth/mode (std_msgs/String) and /truth/state
(std_msgs/Float64MultiArray, data = [x0 … x{n-1}]), stamped with log time = t.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from slpv_cli.config import read_toml, simulation_spec, validate_against_schema
from slpv_cli.errors import ConfigError
from slpv_cli.io.atomic import check_writable, write_with
from slpv_cli.sim.simulate import simulate

FORMATS = ("csv", "mcap", "ros1bag", "ros2bag")


def output_format(out: Path, fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in FORMATS:
            raise ConfigError(f"--format: '{fmt}' is not one of {', '.join(FORMATS)}")
        return fmt
    suffix = out.suffix.lower()
    by_suffix = {".csv": "csv", ".mcap": "mcap", ".bag": "ros1bag", "": "ros2bag"}
    if suffix not in by_suffix:
        raise ConfigError(
            f"{out}: cannot tell the format from '{suffix}': use .csv, .mcap, .bag, a folder name "
            "(ROS 2 bag) or --format"
        )
    return by_suffix[suffix]


def run_simulate(
    config: Path,
    out: Path,
    force: bool,
    with_theta: bool = False,
    precision: int = 6,
    fmt: str | None = None,
    storage: str = "mcap",
) -> dict[str, Any]:
    """Simulate and write the log; returns samples, duration and the number of switches."""
    doc = read_toml(config)
    validate_against_schema(doc, "config.schema.json", str(config))
    if "simulation" not in doc:
        raise ConfigError(f"{config}: no [simulation] table: nothing to simulate")
    kind = output_format(out, fmt)
    check_writable([out], force, [config], folders=kind == "ros2bag")
    spec = simulation_spec(doc, str(config))
    assert spec is not None
    try:
        spec.check_memory()
    except ConfigError as err:
        raise ConfigError(f"{config}: {err}") from err
    n = spec.n
    cols = simulate(spec)
    states = np.column_stack([cols[f"x{i}"] for i in range(n)])
    t, u, y, sigma = cols["t"], cols["u"], cols["y"], cols["sigma"]
    if kind == "csv":
        keep = ["t", "u", "y", "sigma", "rho"] + [f"x{i}" for i in range(n)]
        if with_theta:
            keep += [k for k in cols if k.startswith("theta_")]
        df = pl.DataFrame({k: cols[k] for k in keep})
        write_with(out, lambda p: df.write_csv(p, float_precision=precision))
    elif kind == "mcap":
        from slpv_cli.io.mcap_writer import write_mcap

        write_with(out, lambda p: write_mcap(p, t, u, y, sigma, states))
    elif kind == "ros1bag":
        from slpv_cli.io.rosbag_writer import write_ros1_bag

        write_ros1_bag(out, t, u, y, sigma, states)  # atomic: written beside `out`, then moved
    else:
        from slpv_cli.io.rosbag_writer import write_ros2_bag

        write_ros2_bag(out, t, u, y, sigma, states, storage=storage)
    switches = int((sigma[1:] != sigma[:-1]).sum())
    return {"samples": int(t.size), "duration": spec.duration, "switches": switches, "format": kind}

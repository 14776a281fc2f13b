"""`slpv simulate`: a config's [simulation] table → a CSV log with the truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import polars as pl

from slpv_cli.config import read_toml, validate_against_schema
from slpv_cli.errors import ConfigError
from slpv_cli.io.atomic import check_writable, write_with
from slpv_cli.sim.simulate import simulate, spec_from_config


def run_simulate(
    config: Path, out: Path, force: bool, with_theta: bool = False, precision: int = 6
) -> dict[str, Any]:
    """Simulate and write t, u, y and the truth: sigma, rho, x0 … x{n-1} (and θ if asked)."""
    doc = read_toml(config)
    validate_against_schema(doc, "config.schema.json", str(config))
    if "simulation" not in doc:
        raise ConfigError(f"{config}: no [simulation] table: nothing to simulate")
    if out.suffix.lower() != ".csv":
        raise ConfigError(f"{out}: slpv simulate writes CSV logs (.csv)")
    check_writable([out], force, [config])
    n, m = int(doc["model"]["n"]), int(doc["model"]["m"])
    try:
        spec = spec_from_config(doc["simulation"], n, m)
    except ConfigError as err:
        raise ConfigError(f"{config}: {err}") from None
    cols = simulate(spec)
    keep = ["t", "u", "y", "sigma", "rho"] + [f"x{i}" for i in range(n)]
    if with_theta:
        keep += [k for k in cols if k.startswith("theta_")]
    df = pl.DataFrame({k: cols[k] for k in keep})
    write_with(out, lambda p: df.write_csv(p, float_precision=precision))
    sigma = cols["sigma"]
    switches = int((sigma[1:] != sigma[:-1]).sum())
    return {"samples": df.height, "duration": spec.duration, "switches": switches}

"""Read a GAINS.json written by `slpv synth` (schemas/gains.schema.json) for a config."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.config import Config, validate_against_schema
from slpv_cli.errors import ConfigError


def load_gains(path: Path, cfg: Config) -> tuple[npt.NDArray[np.float64], dict[str, Any]]:
    """Gains in the config's mode order, shape (q, n), and the document."""
    if not path.exists():
        raise ConfigError(f"{path}: no such gains file (make one with `slpv synth`)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not a JSON gains file: {err}") from err
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: not a JSON gains file (expected an object)")
    return gains_from_document(doc, cfg, str(path)), doc


def gains_from_document(doc: dict[str, Any], cfg: Config, path: str) -> npt.NDArray[np.float64]:
    """The (q, n) gains of a GAINS.json document (named `path` in messages) for a config."""
    validate_against_schema(doc, "gains.schema.json", path)
    if doc["n"] != cfg.n or doc["m"] != cfg.m:
        raise ConfigError(
            f"{path}: gains for n = {doc['n']}, m = {doc['m']}; {cfg.path} has n = {cfg.n}, "
            f"m = {cfg.m}"
        )
    by_name = {m["name"]: m for m in doc["modes"]}
    missing = [b.name for b in cfg.modes if b.name not in by_name]
    if missing:
        raise ConfigError(
            f"{path}: modes: no gain for mode(s) {', '.join(missing)} of {cfg.path} "
            f"(the file has {', '.join(by_name)})"
        )
    rows = []
    for b in cfg.modes:
        L = by_name[b.name]["L"]
        if len(L) != cfg.n:
            raise ConfigError(f"{path}: modes '{b.name}'.L: {len(L)} values, n = {cfg.n} expected")
        box = by_name[b.name].get("box")
        if box is not None:
            for i, p in enumerate(cfg.names[: cfg.n]):
                want = [float(b.lo[i]), float(b.hi[i])]
                if p not in box or not np.allclose(box[p], want, rtol=1e-12, atol=0):
                    raise ConfigError(
                        f"{path}: mode '{b.name}' was designed for {p} in {box.get(p)}, but "
                        f"{cfg.path} has {want}: run `slpv synth` again for this config"
                    )
        rows.append(L)
    return np.array(rows, dtype=np.float64)

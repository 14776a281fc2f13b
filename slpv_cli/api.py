"""The Python API: what the `slpv` commands do, returning values instead of printing.

    import slpv_cli as slpv
    r = slpv.analyze("run.mcap", config="run.toml")
    r.timeseries, r.segments, r.summary; r.write("out/")
    slpv.inspect("run.mcap"); slpv.synth(config="run.toml")
    slpv.analyze_many(logs, config="run.toml", out="out/", workers=2)

Every user error raises an `SlpvError` subclass (slpv_cli.errors) with the one-line message the
CLI prints; nothing exits the interpreter. Heavy modules are imported on first use.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from slpv_cli.config import Config
    from slpv_cli.report.progress import Stage
    from slpv_cli.result import Result

PathLike = str | os.PathLike[str]
ConfigLike = PathLike | Mapping[str, Any]  # a TOML file, or its tables as a dict
GainsLike = PathLike | Mapping[str, Any]  # a GAINS.json file, or the dict `synth` returns

CONFIG_DICT = "(config dict)"  # how a config given as a dict is named in messages and summaries
GAINS_DICT = "(gains dict)"


def plain(x: Any) -> Any:
    """Mappings → dicts, tuples → lists (the JSON Schema sees arrays), deep-copied."""
    if isinstance(x, Mapping):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain(v) for v in x]
    return copy.copy(x)


def config_document(config: ConfigLike) -> tuple[dict[str, Any], Path | None, str]:
    """(the TOML's tables, the file or None, the name used in messages) of a config."""
    from slpv_cli.config import read_toml

    if isinstance(config, Mapping):
        return plain(config), None, CONFIG_DICT
    path = Path(config)
    return read_toml(path), path, str(path)


def load_config(config: ConfigLike) -> Config:
    """A validated Config from a TOML path or a dict of its tables (raises ConfigError)."""
    from slpv_cli.config import parse_config

    doc, _, name = config_document(config)
    return parse_config(doc, Path(name))


def load_gains(gains: GainsLike, cfg: Config) -> npt.NDArray[np.float64]:
    """The (q, n) observer gains of a GAINS.json path or document, in the config's mode order."""
    from slpv_cli.observer import gains_file

    if isinstance(gains, Mapping):
        return gains_file.gains_from_document(plain(gains), cfg, GAINS_DICT)
    return gains_file.load_gains(Path(gains), cfg)[0]


def analyze(
    log: PathLike,
    config: ConfigLike,
    *,
    gains: GainsLike | None = None,
    report: bool = True,
    annotate: bool | None = None,
    offline: bool = True,
    stage: Stage | None = None,
) -> Result:
    """Analyze one log (CSV, MCAP, ROS 1 .bag, ROS 2 bag folder) in memory.

    `config`: a TOML path or its tables as a dict. `gains`: GAINS.json (path or the dict of
    `synth`) to also run the hybrid observer. `report` / `annotate` choose the files `write`
    produces (annotate None: for message logs); `offline`: also the whole-log estimate;
    `stage(name)` wraps each stage (progress).
    """
    from slpv_cli.analyze_run import analyze_loaded

    log = Path(log)
    cfg = load_config(config)
    inputs = [log] + ([Path(config)] if not isinstance(config, Mapping) else [])
    arr = None
    if gains is not None:
        arr = load_gains(gains, cfg)
        if not isinstance(gains, Mapping):
            inputs.append(Path(gains))
    return analyze_loaded(log, cfg, arr, report, annotate, stage, inputs=inputs, offline=offline)


def inspect(log: PathLike) -> dict[str, Any]:
    """What a log holds (format, duration, topics or columns, rates, field paths): the dict of
    `slpv inspect --json` (schemas/inspect.schema.json)."""
    from slpv_cli.io.read_log import inspect_log
    from slpv_cli.report.inspect_view import info_dict

    return info_dict(inspect_log(Path(log)))


def synth(
    config: ConfigLike,
    *,
    design: str | None = None,
    out: PathLike | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """The verified observer gains of every mode, as the GAINS.json document.

    `design`: "paper" (LMI 24) or "decay" (default: observer.design, else paper). With `out`,
    also writes the file (atomically; OutputError if it exists and not `overwrite`). Raises
    InfeasibleError naming every infeasible mode.
    """
    import json

    from slpv_cli.errors import ConfigError
    from slpv_cli.io.atomic import check_writable, write_text
    from slpv_cli.synth_run import gains_document, synthesize

    if design is not None and design not in ("paper", "decay"):
        raise ConfigError(f"design: '{design}' is not one of 'paper', 'decay'")
    cfg = load_config(config)
    target = Path(out) if out is not None else None
    if target is not None:
        if target.suffix.lower() != ".json":
            raise ConfigError(f"{target}: slpv synth writes a JSON gains file (.json)")
        given = [] if isinstance(config, Mapping) else [Path(config)]
        check_writable([target], overwrite, given)
    doc = gains_document(cfg, *synthesize(cfg, design))
    if target is not None:
        write_text(target, json.dumps(doc, indent=2) + "\n")
    return doc


def analyze_many(
    logs: Sequence[PathLike],
    config: ConfigLike,
    out: PathLike,
    *,
    gains: GainsLike | None = None,
    report: bool = True,
    annotate: bool | None = None,
    overwrite: bool = False,
    offline: bool = True,
    scheduler: Any = None,
    workers: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Analyze each log into out/<name>/ and write out/index.json + out/index.html; returns the
    index (index.json's content). A failing log is recorded with its error, the others go on.

    Runs in this process by default; `workers=N` starts a local Dask cluster of N processes
    (127.0.0.1 only), `scheduler` is an existing cluster's address ("tcp://host:8786") or a
    `distributed.Client`: each log is one task that reads its log and writes its folder, so the
    workers must see both paths. `progress`: a bar counting logs on stderr.
    """
    from slpv_cli.batch import run_batch

    return run_batch(
        [Path(p) for p in logs],
        config,
        Path(out),
        gains=gains,
        report=report,
        annotate=annotate,
        overwrite=overwrite,
        offline=offline,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
    )

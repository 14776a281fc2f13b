"""Several logs: one `Job` per log (picklable, so a Dask worker can run it), each writing its own
folder out/<name>/, then out/index.json + out/index.html comparing them.

A job carries the config's tables and the gains, read once here, and the log's absolute path
(workers need not share our working folder); summaries and messages name the log, the config
and the gains as the user gave them, so a run on a cluster equals a run in this process.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli import __version__
from slpv_cli.errors import ConfigError, SlpvError
from slpv_cli.io.atomic import write_text
from slpv_cli.report.progress import Stage, silent

OnDone = Callable[[dict[str, Any]], None]


@dataclass(frozen=True)
class Job:
    """One log to analyze into one folder."""

    log: str  # as the user gave it (summary, messages)
    read_path: str  # absolute
    folder: str  # the folder's name under out/
    out: str  # the folder, absolute
    out_given: str  # the folder as the user named it (messages)
    config_doc: dict[str, Any]
    config_name: str
    gains: npt.NDArray[np.float64] | None
    inputs: tuple[str, ...]  # absolute paths never to write over
    report: bool
    annotate: bool | None
    offline: bool = True
    version: str = __version__


def folder_names(logs: list[Path]) -> list[str]:
    """One distinct output folder name per log (its name, made unique)."""
    names: list[str] = []
    for p in logs:
        base = p.name.replace(".", "_") or "log"
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


def failed(job: Job, message: str, seconds: float = 0.0) -> dict[str, Any]:
    return {"log": job.log, "folder": job.folder, "ok": False, "error": message,
            "seconds": seconds}  # fmt: skip


def run_job(job: Job, stage: Stage = silent) -> dict[str, Any]:
    """Analyze one log into its folder; an SlpvError becomes a failed entry (its one line, the
    log named as given). Runs in this process or on a Dask worker."""
    from slpv_cli.analyze_run import analyze_loaded
    from slpv_cli.config import parse_config

    start = time.perf_counter()
    if job.version != __version__:
        return failed(job, f"the worker runs slpv {__version__}, this client {job.version}")
    try:
        cfg = parse_config(job.config_doc, Path(job.config_name))
        result = analyze_loaded(
            Path(job.read_path), cfg, job.gains, job.report, job.annotate, stage,
            inputs=[Path(p) for p in job.inputs], label=job.log, offline=job.offline,
        )  # fmt: skip
        result.write(Path(job.out), overwrite=True)  # a fresh folder in the run's staging folder
    except SlpvError as err:
        message = str(err).replace(job.read_path, job.log).replace(job.out, job.out_given)
        return failed(job, message, time.perf_counter() - start)
    return {"log": job.log, "folder": job.folder, "ok": True, "summary": result.summary,
            "seconds": time.perf_counter() - start}  # fmt: skip


def make_jobs(
    logs: list[Path],
    config: Any,
    out: Path,
    stage_dir: Path,
    gains: Any,
    report: bool,
    annotate: bool | None,
    offline: bool,
) -> list[Job]:
    """The jobs (each writing stage_dir/<name>, named out/<name> in messages); config and gains
    are read (and checked) here, once."""
    jobs_inputs, doc, config_name, arr = _read_inputs(logs, config, gains)
    return [
        Job(
            log=str(log),
            read_path=str(log.resolve()),
            folder=name,
            out=str((stage_dir / name).resolve()),
            out_given=str(out / name),
            config_doc=doc,
            config_name=config_name,
            gains=arr,
            inputs=jobs_inputs,
            report=report,
            annotate=annotate,
            offline=offline,
        )
        for log, name in zip(logs, folder_names(logs), strict=True)
    ]


def _read_inputs(
    logs: list[Path], config: Any, gains: Any
) -> tuple[tuple[str, ...], dict[str, Any], str, npt.NDArray[np.float64] | None]:
    from slpv_cli import api
    from slpv_cli.config import parse_config

    doc, config_path, config_name = api.config_document(config)
    cfg = parse_config(api.plain(doc), Path(config_name))
    arr = api.load_gains(gains, cfg) if gains is not None else None
    given = [p for p in (config_path, None if isinstance(gains, Mapping) else gains) if p]
    inputs = tuple(str(Path(p).resolve()) for p in [*logs, *given])
    return inputs, doc, config_name, arr


def run_batch(
    logs: list[Path],
    config: Any,
    out: Path,
    *,
    gains: Any = None,
    report: bool = True,
    annotate: bool | None = None,
    overwrite: bool = False,
    offline: bool = True,
    scheduler: Any = None,
    workers: int | None = None,
    progress: bool = False,
    on_done: OnDone | None = None,
) -> dict[str, Any]:
    """Analyze every log (here, or on Dask) into a staging folder beside `out`, write
    index.json and index.html there, then move it all into `out` (io/result_folder)."""
    from slpv_cli.io.result_folder import check_result_folder, staged_folder
    from slpv_cli.report.index import index_document, render_index
    from slpv_cli.report.progress import log_counter

    if not logs:
        raise ConfigError("no log given")
    if workers is not None and scheduler is not None:
        raise ConfigError("give either workers (a local cluster) or scheduler (an existing one)")
    inputs, _, config_name, _ = _read_inputs(logs, config, gains)
    check_result_folder(out, overwrite, [Path(p) for p in inputs])
    with staged_folder(out) as stage_dir:
        jobs = make_jobs(logs, config, out, stage_dir, gains, report, annotate, offline)
        with log_counter(len(jobs), progress, on_done) as done:
            if scheduler is None and workers is None:
                entries = []
                for job in jobs:
                    entries.append(run_job(job))
                    done(entries[-1])
            else:
                from slpv_cli.cluster import run_on_dask

                entries = run_on_dask(jobs, run_job, scheduler, workers, done)
        doc = index_document(entries, config_name)
        write_text(stage_dir / "index.json", json.dumps(doc, indent=2) + "\n")
        write_text(stage_dir / "index.html", render_index(doc))
    return doc

"""Jobs on Dask (`distributed`, the optional extra `slpv[dask]`): a local cluster of N processes
on 127.0.0.1, or an existing cluster by its scheduler's address (or a `distributed.Client`).

Each job is one task; its result is the small index entry (the files are written by the worker).
A task that dies with its worker (out of memory, killed) is recorded like a failing log.
"""

from __future__ import annotations

import contextlib
import logging
import os
import uuid
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from slpv_cli.errors import ClusterError, ConfigError

if TYPE_CHECKING:
    from distributed import Client

    from slpv_cli.batch import Job

CONNECT_TIMEOUT = "20s"
INSTALL_HINT = "pip install 'slpv[dask]'"


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ClusterError(
            f"running on Dask needs the distributed package; {INSTALL_HINT}"
        ) from None
    return distributed


def worker_env(workers: int) -> dict[str, str]:
    """Environment of each local worker: the cores shared out, so N processes × the threads of
    numba and polars do not oversubscribe the machine (Dask's nanny already sets BLAS and
    OpenMP to one thread; numba's compile cache is shared on disk)."""
    share = str(max(1, (os.cpu_count() or 1) // workers))
    return {
        "NUMBA_NUM_THREADS": share,
        "POLARS_MAX_THREADS": share,
    }


# A local cluster lives for one batch and has no dashboard: no statistical profiler (it takes the
# GIL every 10 ms for a profile only a dashboard shows), and Dask's housekeeping at a slower pace
# (event-loop health every 20 ms, system and memory monitors every 0.5 s and 0.1 s): idle, the
# scheduler with its nannies and two workers then use ≈ 0.02 of a core instead of ≈ 0.1. The
# memory monitor still stops a worker past its memory limit, within a second.
LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.disk": False,
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    # Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which fixes glibc's mmap
    # threshold at 128 KiB: every temporary array of the offline estimate is then mapped and
    # unmapped, page by page, and a log costs ≈ 1.7× the CPU (most of it in the kernel) of a run
    # in one process. Unset: glibc's default, as in a sequential run.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}


@contextlib.contextmanager
def dask_client(scheduler: Any, workers: int | None) -> Iterator[Client]:
    """A client of a new local cluster (`workers` processes) or of the given scheduler."""
    dd = _distributed()
    if scheduler is not None and isinstance(scheduler, dd.Client):
        yield scheduler  # the caller's client: left open
        return
    if scheduler is not None:
        address = str(scheduler)
        try:
            client = dd.Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as err:
            raise ClusterError(
                f"{address}: cannot reach a Dask scheduler ({type(err).__name__}: {err})"
            ) from None
        with client:
            yield client
        return
    if workers is None or workers < 1:
        raise ConfigError(f"workers: {workers} — give a number of worker processes ≥ 1")
    import dask

    # each nanny writes its workers' settings (OMP/MKL/OPENBLAS_NUM_THREADS=1, PYTHONHASHSEED,
    # …) into this process's environment before it spawns them, and leaves them there: the
    # caller's environment is given back once they run (a restarted worker gets them again)
    saved = dict(os.environ)
    try:
        try:
            with dask.config.set(LOCAL_CONFIG):  # the nannies hand the config to their workers
                cluster = dd.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    # no dashboard; the scheduler's own HTTP endpoint (health) on a loopback port
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    silence_logs=logging.ERROR,
                    env=worker_env(workers),
                )
        except (OSError, TimeoutError) as err:
            raise ClusterError(f"cannot start a local Dask cluster: {err}") from None
        _restore_environ(saved)  # the workers run: the caller's environment back for the batch
        with cluster, dd.Client(cluster) as client:
            yield client
            # reached only when the batch ended normally (every result in, every folder written)
            client.run(_exit_without_teardown, on_error="ignore")
    finally:  # and after it (or a failed start), whatever a restarted worker's nanny wrote
        _restore_environ(saved)


def _restore_environ(saved: dict[str, str]) -> None:
    """os.environ as it was (`saved`): keys added since removed, changed ones reset."""
    for key in [k for k in os.environ if k not in saved]:
        del os.environ[key]
    for key, value in saved.items():
        if os.environ.get(key) != value:
            os.environ[key] = value


def _exit_without_teardown() -> None:
    """On a local worker, just before the cluster closes: end the process at exit without the
    interpreter's teardown (a spawned worker otherwise spends ≈ 0.5–2 s freeing the modules and
    memory of the analysis while the command waits for it), and say nothing more: the batch is
    over, and Dask's shutdown races (a heartbeat in flight when the scheduler closes its end,
    logged as an error with a traceback — seen once in a run of four logs) are not the user's."""
    import atexit
    import sys

    logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)

    def leave() -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)

    atexit.register(leave)


def run_on_dask(
    jobs: list[Job],
    task: Callable[[Job], dict[str, Any]],
    scheduler: Any,
    workers: int | None,
    done: Callable[[dict[str, Any]], None],
) -> list[dict[str, Any]]:
    """Run `task(job)` for every job on Dask; entries in the jobs' order, `done` as each ends."""
    from slpv_cli.batch import failed

    dd = _distributed()
    with dask_client(scheduler, workers) as client:
        tag = uuid.uuid4().hex[:8]
        futures = {
            client.submit(task, job, key=f"slpv-{job.folder}-{tag}", pure=False): i
            for i, job in enumerate(jobs)
        }
        entries: list[dict[str, Any] | None] = [None] * len(jobs)
        for fut in dd.as_completed(futures):
            i = futures[fut]
            try:
                entry = fut.result()
            except Exception as err:  # the task died with its worker, or could not run there
                entry = failed(jobs[i], _one_line(err))
            entries[i] = entry
            done(entry)
            fut.release()
    return [e for e in entries if e is not None]


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or "no message"
    return f"the task failed on the cluster: {type(err).__name__}: {text}"

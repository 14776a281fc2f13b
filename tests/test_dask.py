"""Several logs on Dask (issue 10): a real cluster on 127.0.0.1 — a scheduler and two workers
started with Dask's own `dask scheduler` / `dask worker` commands, in another working folder —
and `--workers N` (a local cluster). Each run must equal the sequential run file by file; a
failing log is recorded in index.json with its one line and does not stop the others."""

from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import polars as pl
import pytest
from conftest import paper_sim_table, sim_columns, write_toml
from typer.testing import CliRunner, Result

from slpv_cli import api, cluster
from slpv_cli.batch import folder_names
from slpv_cli.cli import app
from slpv_cli.errors import ClusterError, OutputError

distributed = pytest.importorskip("distributed")

DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT = 60.0


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory, paper_doc_base: dict[str, Any]) -> Path:
    """Six 20 s paper logs (seeds 1–6, a switch at 10 s), a broken one, and the config."""
    folder = tmp_path_factory.mktemp("batch")
    doc = copy.deepcopy(paper_doc_base)
    write_toml(folder / "paper.toml", doc)
    for seed in range(1, 7):
        doc["simulation"] = paper_sim_table(
            paper_doc_base, duration=20.0, seed=seed,
            schedule=[{"start": 0.0, "mode": "1"}, {"start": 10.0, "mode": "2"}],
        )  # fmt: skip
        cols = sim_columns(doc)
        keep = ["t", "u", "y", "sigma"]
        pl.DataFrame({k: cols[k] for k in keep}).write_csv(
            folder / f"run{seed}.csv", float_precision=9
        )
    (folder / "broken.csv").write_text("t,u,y,sigma\n", encoding="utf-8")  # no rows
    return folder


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in reversed(procs):  # workers first, then the scheduler
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in reversed(procs):
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1 (torn down after)."""
    home = tmp_path_factory.mktemp("cluster")  # the workers' own working folder
    info = home / "scheduler.json"
    env = dict(os.environ)
    procs: list[subprocess.Popen[bytes]] = []
    log = (home / "cluster.log").open("wb")
    try:
        procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--dashboard-address", "127.0.0.1:0",
             "--scheduler-file", info, "--idle-timeout", "300"],
            cwd=home, env=env, stdout=log, stderr=subprocess.STDOUT,
        ))  # fmt: skip
        deadline = time.monotonic() + START_TIMEOUT
        while not info.exists():
            assert procs[0].poll() is None, (home / "cluster.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        for k in range(2):
            procs.append(subprocess.Popen(
                [DASK, "worker", "--scheduler-file", info, "--host", "127.0.0.1",
                 "--nthreads", "1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                 "--death-timeout", "30",
                 "--local-directory", home / f"w{k}", "--name", f"w{k}"],
                cwd=home, env=env, stdout=log, stderr=subprocess.STDOUT,
            ))  # fmt: skip
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        with distributed.Client(address, timeout="20s") as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT)
            hosts = {w["host"] for w in client.scheduler_info()["workers"].values()}
            assert hosts == {"127.0.0.1"}
        yield address
    finally:
        _stop(procs)
        log.close()


def assert_same_results(a: Path, b: Path, logs: list[str]) -> None:
    """Two runs of the same logs wrote the same files (the parquet tables compared as tables)."""
    assert json.loads((a / "index.json").read_text()) == json.loads((b / "index.json").read_text())
    for name in folder_names([Path(p) for p in logs]):
        if not (b / name / "summary.json").exists():
            assert not (a / name / "summary.json").exists()
            continue
        for f in ("summary.json", "segments.csv", "report.html"):
            assert (a / name / f).read_bytes() == (b / name / f).read_bytes(), f"{name}/{f}"
        ta = pl.read_parquet(a / name / "timeseries.parquet")
        assert ta.equals(pl.read_parquet(b / name / "timeseries.parquet"), null_equal=True)


def test_six_logs_on_a_dask_scheduler_equal_the_sequential_run(
    batch: Path, scheduler: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(batch)  # relative paths here; the workers run in another folder
    logs = [f"run{k}.csv" for k in range(1, 7)]
    res = invoke("analyze", *logs, "--config", "paper.toml", "--out", "seq", "--quiet")
    assert res.exit_code == 0, res.output
    res = invoke(
        "analyze", *logs, "--config", "paper.toml", "--out", "dask", "--scheduler", scheduler,
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "[6/6]" in res.output  # the count of finished logs (plain lines: not a terminal)
    index = json.loads(Path("dask/index.json").read_text())
    assert [r["ok"] for r in index["logs"]] == [True] * 6
    assert [r["log"] for r in index["logs"]] == logs  # named as given, in the given order
    for r in index["logs"]:
        summary = json.loads((Path("dask") / r["folder"] / "summary.json").read_text())
        assert summary["log"]["path"] == r["log"]
        assert summary["config"] == "paper.toml"
        assert r["switch_count"] == summary["switch_count"] == 1
        assert r["accuracy"] >= 0.99
    # the seeds differ, so equal results are not a coincidence of equal inputs
    medians = {json.loads((Path("dask") / r["folder"] / "summary.json").read_text())["window"][
        "eta1_median"] for r in index["logs"]}  # fmt: skip
    assert len(medians) == 6
    assert_same_results(Path("dask"), Path("seq"), logs)


def test_a_failing_log_is_recorded_and_the_others_go_on(
    batch: Path, scheduler: str, tmp_path: Path
) -> None:
    logs = [batch / "run1.csv", batch / "broken.csv", batch / "run2.csv"]
    doc = api.analyze_many(logs, batch / "paper.toml", tmp_path / "dask", scheduler=scheduler)
    assert [r["ok"] for r in doc["logs"]] == [True, False, True]
    assert doc["failed"] == 1
    error = doc["logs"][1]["error"]
    assert error.startswith(str(batch / "broken.csv")) and "no rows" in error
    assert "\n" not in error
    seq = api.analyze_many(logs, batch / "paper.toml", tmp_path / "seq")
    assert seq == doc
    assert_same_results(tmp_path / "dask", tmp_path / "seq", [str(p) for p in logs])
    # the index is never overwritten without asking
    with pytest.raises(OutputError, match="exists; pass --force"):
        api.analyze_many(logs, batch / "paper.toml", tmp_path / "dask", scheduler=scheduler)


def test_workers_start_a_local_cluster(batch: Path, tmp_path: Path) -> None:
    logs = [batch / "run3.csv", batch / "broken.csv", batch / "run4.csv"]
    res = invoke(
        "analyze", *logs, "--config", batch / "paper.toml", "--out", tmp_path / "w",
        "--workers", "2", "--no-report",
    )  # fmt: skip
    assert res.exit_code == 2, res.output
    assert "1 of 3 logs failed" in res.output
    index = json.loads((tmp_path / "w" / "index.json").read_text())
    assert [r["ok"] for r in index["logs"]] == [True, False, True]
    res = invoke(
        "analyze", *logs, "--config", batch / "paper.toml", "--out", tmp_path / "s",
        "--no-report", "--quiet",
    )  # fmt: skip
    assert res.exit_code == 2
    for name in ("run3_csv", "run4_csv"):
        for f in ("summary.json", "segments.csv"):
            assert (tmp_path / "w" / name / f).read_bytes() == (
                tmp_path / "s" / name / f
            ).read_bytes()
    assert json.loads((tmp_path / "s" / "index.json").read_text()) == index


def test_cluster_user_errors(batch: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "1s")
    logs = [batch / "run1.csv", batch / "run2.csv"]
    base = ["analyze", *logs, "--config", batch / "paper.toml", "--out", tmp_path / "o"]
    res = invoke(*base, "--scheduler", "tcp://127.0.0.1:9")  # nothing listens on port 9
    assert res.exit_code == 2
    assert "tcp://127.0.0.1:9: cannot reach a Dask scheduler" in res.output
    assert "Traceback" not in res.output
    res = invoke(*base, "--workers", "2", "--scheduler", "tcp://127.0.0.1:9")
    assert res.exit_code == 2 and "either workers" in res.output
    res = invoke(*base, "--workers", "0")
    assert res.exit_code == 2
    with pytest.raises(ClusterError):
        api.analyze_many(logs, batch / "paper.toml", tmp_path / "o", scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "o").exists()


def test_the_client_of_a_cluster_run_loads_no_analysis(batch: Path, tmp_path: Path) -> None:
    """The workers analyze; `slpv analyze LOGS… --scheduler` only reads its arguments, the config
    and the gains before it submits (loading the pipeline would cost seconds before the cluster
    even starts). Run in a fresh interpreter; the scheduler's address is one nothing listens on."""
    probe = f"""
import sys
from slpv_cli import cluster
from slpv_cli.cli import app
cluster.CONNECT_TIMEOUT = "1s"
try:
    app(["analyze", {str(batch / "run1.csv")!r}, {str(batch / "run2.csv")!r},
         "--config", {str(batch / "paper.toml")!r}, "--out", {str(tmp_path / "o")!r},
         "--scheduler", "tcp://127.0.0.1:9"])
except SystemExit as end:
    print("exit", end.code)
print(sorted(m for m in ("slpv_cli.pipeline", "slpv_cli.offline", "numba") if m in sys.modules))
"""
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert "cannot reach a Dask scheduler" in res.stderr + res.stdout
    assert res.stdout.splitlines()[-2:] == ["exit 2", "[]"]


def test_local_cluster_listens_on_loopback_only_and_a_client_can_be_given(
    batch: Path, tmp_path: Path
) -> None:
    env = dict(os.environ)
    with cluster.dask_client(None, 1) as client:
        assert dict(os.environ) == env  # the nannies' settings are the workers', not ours
        info = client.scheduler_info()
        assert info["address"].startswith("tcp://127.0.0.1:")
        assert [w.split(":")[1] for w in info["workers"]] == ["//127.0.0.1"]
        state = list(client.run(_worker_state).values())
        assert state == [{
            "numba": str(os.cpu_count() or 1),  # one worker: all the cores
            "malloc_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),  # not Dask's 65536
            "profile": False,
            "tick": "500ms",
            "blas": "1",  # Dask's one BLAS thread per worker still reaches them
        }]  # fmt: skip
        doc = api.analyze_many(
            [batch / "run5.csv"], batch / "paper.toml", tmp_path, scheduler=client
        )
        assert doc["logs"][0]["ok"] and client.status == "running"  # the caller's client stays
    assert client.status == "closed"
    assert dict(os.environ) == env


def test_a_local_worker_says_nothing_once_the_batch_is_over(
    capfd: pytest.CaptureFixture[str],
) -> None:
    """Dask's shutdown can race (a worker's heartbeat in flight when the scheduler closes logs
    an error with a traceback): what a worker logs while the cluster closes after a finished
    batch is not shown. Here a worker thread logs an error as soon as its worker is closing."""
    with cluster.dask_client(None, 1) as client:
        client.run(_log_when_closing)
    err = capfd.readouterr().err
    assert "late noise" not in err and "Traceback" not in err


def _log_when_closing(dask_worker: Any) -> None:
    import logging
    import threading

    from distributed.core import Status

    def noise() -> None:
        while dask_worker.status == Status.running:
            time.sleep(0.002)
        for _ in range(50):
            logging.getLogger("distributed.worker").error("late noise", exc_info=True)
            time.sleep(0.002)

    threading.Thread(target=noise, daemon=True).start()


def _worker_state() -> dict[str, Any]:
    import dask

    return {
        "numba": os.environ["NUMBA_NUM_THREADS"],
        "malloc_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
        "profile": dask.config.get("distributed.worker.profile.enabled"),
        "tick": dask.config.get("distributed.admin.tick.interval"),
        "blas": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def test_the_analysis_runs_on_one_blas_thread_whatever_the_process(
    batch: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The BLAS thread count changes the last digits of the offline estimate's standard errors,
    so every process (this one, a Dask worker) analyzes on one thread; the caller's own count
    is left as it was."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from slpv_cli import analyze_run

    def counts() -> list[int]:
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    seen: list[list[int]] = []
    inner = analyze_run.analyze

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(counts())
        return inner(*args, **kwargs)

    monkeypatch.setattr(analyze_run, "analyze", spy)
    with threadpool_limits(limits=2, user_api="blas"):  # as on a 2-core machine
        before = counts()
        if 2 not in before:  # (a BLAS loaded by another test may be capped at one)
            pytest.skip(f"no BLAS here can run two threads: {before}")
        api.analyze(batch / "run1.csv", config=batch / "paper.toml")
        assert counts() == before
    assert seen and seen[0] and set(seen[0]) == {1}


def test_without_dask_the_error_says_what_to_install(
    batch: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    with pytest.raises(ClusterError, match=r"pip install 'slpv\[dask\]'"):
        api.analyze_many([batch / "run1.csv"], batch / "paper.toml", tmp_path / "o", workers=2)


def test_the_bar_counts_logs_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from rich.console import Console

    from slpv_cli.report import progress

    buf = io.StringIO()
    term = Console(file=buf, force_terminal=True, width=100)
    monkeypatch.setattr(progress, "Console", lambda **_: term)
    seen: list[str] = []
    with progress.log_counter(3, True, lambda e: seen.append(e["log"])) as done:
        done({"log": "a.csv", "ok": True, "seconds": 1.0})
        done({"log": "b.csv", "ok": False, "error": "b.csv: the table has no rows"})
        done({"log": "c.csv", "ok": True, "seconds": 1.0})
    assert seen == ["a.csv", "b.csv", "c.csv"]
    text = buf.getvalue()
    assert "\x1b[" in text and "3/3" in text  # a live bar, drawn to the end
    assert "[2/3] b.csv: failed: b.csv: the table has no rows" in text  # failures stay printed

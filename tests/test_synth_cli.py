"""`slpv synth` and `slpv analyze --gains` end to end (typer CliRunner).

On the bundled sample (sample_logs/paper_example.{csv,toml}) and on a simulated n = 2, m = 1,
q = 3 system. RMSE oracles: the paper's own L(1), L(2) on the same log, and method.md §6
(RMSE of [y, y', y''] ≈ [0.014, 0.19, 0.59]).
"""

from __future__ import annotations

import copy
import itertools
import json
import re
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import polars as pl
import pytest
from conftest import PAPER_TOML, ROOT, SCHEMA_DIR, write_toml
from typer.testing import CliRunner, Result

from slpv_cli.cli import app

SAMPLE_CSV = ROOT / "sample_logs" / "paper_example.csv"
PAPER_L = {"1": [161.1886, 312.2134, -86.8298], "2": [115.1206, 212.3914, -103.4344]}
METHOD_RMSE = np.array([0.014, 0.19, 0.59])  # method.md §6, paper's L on the example


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_user_error(res: Result, *needles: str) -> str:
    """Exit 2, one line, no traceback; the line contains every needle."""
    out = res.output
    assert res.exit_code == 2, f"exit {res.exit_code}: {out}\n{res.exception!r}"
    assert "Traceback" not in out
    lines = [ln for ln in out.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line, got:\n{out}"
    print(lines[0])
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in: {lines[0]}"
    return lines[0]


def schema(name: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((SCHEMA_DIR / name).read_text(encoding="utf-8"))
    return doc


def box_corners(box: dict[str, list[float]], n: int) -> list[np.ndarray]:
    """Independent of slpv_cli.lmi: companion matrices at the 2^n corners of the a-box."""
    out = []
    for a in itertools.product(*[box[f"a{i}"] for i in range(n)]):
        A = np.diag(np.ones(n - 1), 1)
        A[-1, :] = a
        out.append(A)
    return out


def assert_gains_document(path: Path, doc_cfg: dict[str, Any], design: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator(schema("gains.schema.json")).validate(doc)
    n = int(doc_cfg["model"]["n"])
    assert doc["n"] == n and doc["m"] == doc_cfg["model"]["m"] and doc["design"] == design
    assert [md["name"] for md in doc["modes"]] == [b["name"] for b in doc_cfg["modes"]]
    C = np.eye(n)[0]
    for md, box in zip(doc["modes"], doc_cfg["modes"], strict=True):
        L = np.array(md["L"])
        corners = box_corners(box, n)
        assert len(corners) == 2**n
        worst = max(np.linalg.eigvals(A - np.outer(L, C)).real.max() for A in corners)
        assert worst < 0, f"mode {md['name']}: A_i - L C not Hurwitz (max Re {worst})"
        assert md["closed_loop_max_real"] == pytest.approx(worst, rel=1e-6, abs=1e-9)
        assert md["design"] == design and "verified" in md["status"]
    return doc


def analyze_with(
    out: Path, gains: Path, csv: Path = SAMPLE_CSV, config: Path = PAPER_TOML
) -> dict[str, Any]:
    res = invoke("analyze", csv, "--config", config, "--out", out, "--gains", gains)
    assert res.exit_code == 0, res.output
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return summary


def check_timeseries(out: Path, n: int) -> pl.DataFrame:
    """x_hat_* null exactly before the first decided sigma_hat, given from there on."""
    ts = pl.read_parquet(out / "timeseries.parquet")
    cols = [f"x_hat_{i}" for i in range(n)]
    assert set(cols) <= set(ts.columns)
    assert f"x_hat_{n}" not in ts.columns
    first = int(ts["sigma_hat"].is_not_null().arg_max())  # type: ignore[arg-type]
    assert ts["sigma_hat"][first] is not None and first > 0
    for c in cols:
        assert ts[c][:first].null_count() == first, c
        assert ts[c][first:].null_count() == 0, c
        assert ts[c][first:].is_finite().all(), c
    return ts


# --------------------------------------------------------------------------- the sample log


@pytest.fixture(scope="module")
def paper_doc() -> dict[str, Any]:
    import tomllib

    return tomllib.loads(PAPER_TOML.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def sample_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """synth (paper, decay) on the sample config, and analyze --gains with each and with the
    paper's own L."""
    folder = tmp_path_factory.mktemp("synth_sample")
    runs: dict[str, Any] = {"folder": folder}
    for design in ("paper", "decay"):
        path = folder / f"gains_{design}.json"
        args: list[str | Path] = ["synth", "--config", PAPER_TOML, "--out", path]
        if design == "decay":
            args += ["--design", "decay"]
        res = invoke(*args)
        assert res.exit_code == 0, res.output
        assert str(path) in res.output
        runs[f"gains_{design}"] = path
    # the paper's L in a gains file (the rest of the document from the paper design)
    doc = json.loads(runs["gains_paper"].read_text(encoding="utf-8"))
    for md in doc["modes"]:
        md["L"] = PAPER_L[md["name"]]
    runs["gains_paperL"] = folder / "gains_paperL.json"
    runs["gains_paperL"].write_text(json.dumps(doc), encoding="utf-8")
    for key in ("paper", "decay", "paperL"):
        out = folder / f"out_{key}"
        runs[f"out_{key}"] = out
        runs[f"summary_{key}"] = analyze_with(out, runs[f"gains_{key}"])
    return runs


def test_synth_paper_design_writes_a_valid_verified_gains_file(
    sample_runs: dict[str, Any], paper_doc: dict[str, Any]
) -> None:
    doc = assert_gains_document(sample_runs["gains_paper"], paper_doc, "paper")
    assert doc["delta_A"] == pytest.approx(0.3)
    for md in doc["modes"]:
        assert md["delta_A"] == pytest.approx(0.3)
        assert md["varpi"] is not None and md["varpi"] > 0
        assert md["Q"] is not None
        P = np.array(md["P"])
        assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0


def test_synth_decay_design_writes_a_valid_verified_gains_file(
    sample_runs: dict[str, Any], paper_doc: dict[str, Any]
) -> None:
    doc = assert_gains_document(sample_runs["gains_decay"], paper_doc, "decay")
    for md in doc["modes"]:
        assert md["decay_rate"] is not None and md["decay_rate"] > 0
        assert md["closed_loop_max_real"] <= -md["decay_rate"] + 1e-9


@pytest.mark.parametrize("key", ["paper", "decay", "paperL"])
def test_analyze_gains_writes_x_hat(sample_runs: dict[str, Any], key: str) -> None:
    out = sample_runs[f"out_{key}"]
    ts = check_timeseries(out, 3)
    summary = sample_runs[f"summary_{key}"]
    jsonschema.Draft202012Validator(schema("summary.schema.json")).validate(summary)
    obs = summary["observer"]
    first = int(ts["sigma_hat"].is_not_null().arg_max())  # type: ignore[arg-type]
    assert obs["start"] == pytest.approx(float(ts["t"][first]))
    assert len(obs["rmse"]) == 3 and len(obs["state_rms"]) == 3
    assert all(np.isfinite(obs["rmse"])) and min(obs["rmse"]) > 0
    gains_doc = json.loads(sample_runs[f"gains_{key}"].read_text(encoding="utf-8"))
    for md in gains_doc["modes"]:
        np.testing.assert_allclose(obs["gains"][md["name"]], md["L"], rtol=1e-12)
    # the summary's RMSE is the one of the written x̂ against the log's true states
    truth = pl.read_csv(SAMPLE_CSV).select(["x0", "x1", "x2"]).to_numpy()
    x_hat = ts.select([f"x_hat_{i}" for i in range(3)]).to_numpy()
    err = np.sqrt(np.mean((x_hat[first:] - truth[first:]) ** 2, axis=0))
    np.testing.assert_allclose(obs["rmse"], err, rtol=1e-9)


@pytest.mark.parametrize("key", ["paper", "decay"])
def test_rmse_is_of_the_order_of_the_papers_gain(sample_runs: dict[str, Any], key: str) -> None:
    ours = np.array(sample_runs[f"summary_{key}"]["observer"]["rmse"])
    theirs = np.array(sample_runs["summary_paperL"]["observer"]["rmse"])
    print(f"RMSE {key}: {ours}; paper's L: {theirs}; method.md: {METHOD_RMSE}")
    ratio = ours / theirs
    # y' and y'' within a factor 3 of the paper's L. y: the paper design is within 3 too; the
    # decay design's much smaller gains (‖L‖ ≈ 60 vs ≈ 350) track y less tightly (measured
    # 0.015 vs 0.0032, ratio 4.8), while still of the order of method.md's 0.014.
    assert np.all(ratio[1:] < 3) and np.all(ratio[1:] > 1 / 3), ratio
    y_factor = 3.0 if key == "paper" else 6.0
    assert 1 / y_factor < ratio[0] < y_factor, ratio
    # both of the order of method.md §6
    assert np.all(ours < 3 * METHOD_RMSE), ours
    assert np.all(theirs < 3 * METHOD_RMSE), theirs


# --------------------------------------------------------------------------- synth user errors


@pytest.fixture
def paper_variant(tmp_path: Path, paper_doc: dict[str, Any]) -> Any:
    def make(**observer: Any) -> Path:
        doc = copy.deepcopy(paper_doc)
        if observer.get("drop"):
            doc.pop("observer", None)
        else:
            doc["observer"] = observer
        return write_toml(tmp_path / "variant.toml", doc)

    return make


def test_synth_infeasible_delta_a(tmp_path: Path, paper_variant: Any) -> None:
    config = paper_variant(delta_A=3.1)
    out = tmp_path / "gains.json"
    line = assert_user_error(invoke("synth", "--config", config, "--out", out), "mode '", "3.1")
    numbers = [float(x) for x in re.findall(r"\d+\.\d+", line)]
    assert any(0.39 <= x <= 0.41 for x in numbers), line
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [config]  # no temporary file either
    # with --force, a failing synth leaves an existing file as it was
    out.write_text("old\n", encoding="utf-8")
    assert_user_error(invoke("synth", "--config", config, "--out", out, "--force"), "mode '")
    assert out.read_text(encoding="utf-8") == "old\n"


def test_synth_paper_design_needs_delta_a(tmp_path: Path, paper_variant: Any) -> None:
    config = paper_variant(drop=True)
    out = tmp_path / "gains.json"
    assert_user_error(invoke("synth", "--config", config, "--out", out), "observer.delta_A")
    assert not out.exists()


def test_synth_refuses_to_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "gains.json"
    out.write_text("precious\n", encoding="utf-8")
    assert_user_error(invoke("synth", "--config", PAPER_TOML, "--out", out), str(out))
    assert out.read_text(encoding="utf-8") == "precious\n"
    res = invoke("synth", "--config", PAPER_TOML, "--out", out, "--force")
    assert res.exit_code == 0, res.output
    json.loads(out.read_text(encoding="utf-8"))


def test_synth_bogus_design(tmp_path: Path) -> None:
    out = tmp_path / "gains.json"
    cmd: list[str | Path] = ["synth", "--config", PAPER_TOML, "--out", out, "--design", "bogus"]
    assert_user_error(invoke(*cmd), "bogus")
    assert not out.exists()


# --------------------------------------------------------------------------- analyze --gains errors


def analyze_error(tmp_path: Path, gains: Path, *needles: str) -> None:
    out = tmp_path / "out"
    res = invoke("analyze", SAMPLE_CSV, "--config", PAPER_TOML, "--out", out, "--gains", gains)
    assert_user_error(res, *needles)
    assert not (out / "summary.json").exists()


def test_analyze_gains_for_another_n(tmp_path: Path, sample_runs: dict[str, Any]) -> None:
    doc = json.loads(sample_runs["gains_paper"].read_text(encoding="utf-8"))
    doc["n"] = 2
    for md in doc["modes"]:
        md["L"] = md["L"][:2]
        md["P"] = [row[:2] for row in md["P"][:2]]
    gains = tmp_path / "n2.json"
    gains.write_text(json.dumps(doc), encoding="utf-8")
    analyze_error(tmp_path, gains, str(gains), "n = 2", "n = 3")


def test_analyze_gains_missing_a_mode(tmp_path: Path, sample_runs: dict[str, Any]) -> None:
    doc = json.loads(sample_runs["gains_paper"].read_text(encoding="utf-8"))
    doc["modes"] = [md for md in doc["modes"] if md["name"] == "1"]
    gains = tmp_path / "one_mode.json"
    gains.write_text(json.dumps(doc), encoding="utf-8")
    analyze_error(tmp_path, gains, str(gains), "mode(s) 2")


def test_analyze_gains_designed_for_another_box(
    tmp_path: Path, sample_runs: dict[str, Any]
) -> None:
    """Stale gains (synthesized for other boxes) are refused, not used silently."""
    doc = json.loads(sample_runs["gains_paper"].read_text(encoding="utf-8"))
    doc["modes"][1]["box"]["a2"] = [-30.0, -14.0]
    gains = tmp_path / "stale.json"
    gains.write_text(json.dumps(doc), encoding="utf-8")
    analyze_error(tmp_path, gains, str(gains), "mode '2'", "a2", "slpv synth")


def test_analyze_gains_for_another_m(tmp_path: Path, sample_runs: dict[str, Any]) -> None:
    doc = json.loads(sample_runs["gains_paper"].read_text(encoding="utf-8"))
    doc["m"] = 1
    gains = tmp_path / "m1.json"
    gains.write_text(json.dumps(doc), encoding="utf-8")
    analyze_error(tmp_path, gains, str(gains), "m = 1", "m = 0")


def test_synth_infeasible_names_every_mode(tmp_path: Path) -> None:
    """δA = 3.1: both paper modes are infeasible; the message gives each one's largest δA."""
    toml = tmp_path / "paper31.toml"
    toml.write_text(
        Path(PAPER_TOML).read_text(encoding="utf-8").replace("delta_A = 0.3", "delta_A = 3.1"),
        encoding="utf-8",
    )
    out = tmp_path / "gains.json"
    res = invoke("synth", "--config", toml, "--out", out)
    assert_user_error(res, "mode '1'", "mode '2'", "0.399", "0.405")
    assert not out.exists()


def test_analyze_gains_not_json(tmp_path: Path) -> None:
    gains = tmp_path / "gains.json"
    gains.write_text("L = [1, 2, 3]\n", encoding="utf-8")
    analyze_error(tmp_path, gains, str(gains), "JSON")


def test_analyze_gains_missing_file(tmp_path: Path) -> None:
    gains = tmp_path / "nowhere.json"
    analyze_error(tmp_path, gains, str(gains))


# --------------------------------------------------------------------------- n = 2, m = 1, q = 3


def test_three_mode_n2_m1_end_to_end(
    tmp_path: Path, three_mode_doc: dict[str, Any], three_mode_run: Any
) -> None:
    cols, _ = three_mode_run
    doc = copy.deepcopy(three_mode_doc)
    doc["signals"]["truth_states"] = ["x0", "x1"]
    config = write_toml(tmp_path / "three.toml", doc)
    csv = tmp_path / "three.csv"
    pl.DataFrame({k: v for k, v in cols.items() if k != "sigma_index"}).write_csv(
        csv, float_precision=9
    )
    gains = tmp_path / "gains.json"
    res = invoke("synth", "--config", config, "--out", gains, "--design", "decay")
    assert res.exit_code == 0, res.output
    assert_gains_document(gains, doc, "decay")
    out = tmp_path / "out"
    summary = analyze_with(out, gains, csv=csv, config=config)
    ts = check_timeseries(out, 2)
    obs = summary["observer"]
    rmse, rms = np.array(obs["rmse"]), np.array(obs["state_rms"])
    print("n=2 m=1 q=3: RMSE", rmse, "state RMS", rms, "relative", rmse / rms)
    assert rmse[1] < 0.2 * rms[1]
    assert rmse[0] < 0.05 * rms[0]
    # converged: after the first decision + 3 s, and away from the switches, much better
    t = ts["t"].to_numpy()
    x_hat = ts.select(["x_hat_0", "x_hat_1"]).to_numpy()
    truth = np.column_stack([cols["x0"], cols["x1"]])
    ok = (t > obs["start"] + 3.0) & ~((t % 13.0) < 2.0)
    late = np.sqrt(np.mean((x_hat[ok] - truth[ok]) ** 2, axis=0))
    print("settled RMSE", late)
    assert late[1] < 0.1 * rms[1]

"""Hostile config values: every number finite and in its key's range, one line naming key,
value and range (issue 12); ranges that depend on the log (Nyquist, span, memory) too."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
from conftest import dump_toml
from test_cli import assert_user_error, invoke

from slpv_cli.config import load_config
from slpv_cli.errors import ConfigError

SENTINEL = "@@RAW@@"


def config_text(base: dict[str, Any], where: tuple[str | int, ...], raw: str) -> str:
    """`base` as TOML with the key at `where` set to the TOML literal `raw` (nan, inf, 1e400 …)."""
    doc = copy.deepcopy(base)
    node: Any = doc
    for part in where[:-1]:
        node = node.setdefault(part, {}) if isinstance(part, str) else node[part]
    node[where[-1]] = SENTINEL
    return dump_toml(doc).replace(f'"{SENTINEL}"', raw)


def config_message(tmp_path: Path, text: str) -> str:
    path = tmp_path / "hostile.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    return msg


@pytest.fixture
def base(paper_doc_base: dict[str, Any]) -> dict[str, Any]:
    return copy.deepcopy(paper_doc_base)


def _fixed(doc: dict[str, Any]) -> dict[str, Any]:
    doc["bound"] = {"method": "fixed", "delta": 0.1}
    return doc


def _separable(doc: dict[str, Any]) -> dict[str, Any]:
    doc["bound"] = {"method": "separable"}
    return doc


def _lambdas(doc: dict[str, Any]) -> dict[str, Any]:
    doc["filter"] = {"lambdas": [0.2, 0.02, 0.001]}
    return doc


NON_FINITE = ["nan", "inf", "-inf", "1e400"]

# (key path, literal, adjust the base doc, needles in the message)
CASES: list[tuple[tuple[str | int, ...], str, Any, tuple[str, ...]]] = [
    *[(("identification", "window"), v, None, ("not a finite number",)) for v in NON_FINITE],
    (("identification", "window"), "1e300", None, ("outside the range", "1e+09]")),
    (("identification", "window"), "-5.0", None, ("outside the range", "(0, 1e+09]")),
    (("identification", "transient"), "nan", None, ("not a finite number",)),
    *[(("filter", "cutoff"), v, None, ("not a finite number",)) for v in ["nan", "inf"]],
    (("filter", "cutoff"), "1e300", None, ("1e+300", "outside the range [1e-06, 1e+10]")),
    (("filter", "cutoff"), "1e-300", None, ("1e-300", "outside the range [1e-06, 1e+10]")),
    (("filter", "lambdas", 0), "nan", _lambdas, ("not a finite number",)),
    (("filter", "lambdas", 1), "-0.02", _lambdas, ("outside the range (0, 1e+12]",)),
    (("signals", "sample_time"), "1e-12", None, ("1e-12", "outside the range [1e-09, 1e+06]")),
    (("signals", "sample_time"), "inf", None, ("not a finite number",)),
    (("signals", "max_gap"), "nan", None, ("not a finite number",)),
    (("identification", "max_condition"), "inf", None, ("not a finite number",)),
    (("identification", "min_excitation"), "nan", None, ("not a finite number",)),
    (("classification", "confirm_samples"), "1e30", None, ("1e+30", "range [1, 1e+06]")),
    (("classification", "confirm_samples"), "2.5", None, ("is not of type 'integer'",)),
    (("bound", "delta"), "nan", _fixed, ("not a finite number",)),
    (("bound", "eps_plus"), "nan", None, ("not a finite number",)),
    (("bound", "eps_theta"), "inf", None, ("not a finite number",)),
    (("bound", "phi_plus"), "nan", None, ("not a finite number",)),
    (("bound", "fraction"), "nan", _separable, ("not a finite number",)),
    (("bound", "fraction"), "1.5", _separable, ("outside the range (0, 1)",)),
    (("modes", 0, "a0"), "[-1e308, 1e308]", None, ("outside the range [-1e+15, 1e+15]",)),
    (("modes", 1, "b0"), "[nan, 1.0]", None, ("not a finite number",)),
    (("observer", "delta_A"), "nan", None, ("not a finite number",)),
    (("observer", "delta_A"), "inf", None, ("not a finite number",)),
    (("observer", "mu"), "nan", None, ("not a finite number",)),
    (("observer", "kappa"), "1e300", None, ("outside the range (1, 1e+12]",)),
    (("simulation", "duration"), "nan", None, ("not a finite number",)),
    (("simulation", "duration"), "1e10", None, ("outside the range (0, 1e+09]",)),
    (("simulation", "sample_time"), "1e-12", None, ("outside the range [1e-09, 1e+06]",)),
    (("simulation", "substeps"), "100000", None, ("outside the range [1, 1000]",)),
    (("simulation", "seed"), "-1", None, ("outside the range [0, inf)",)),
    (("simulation", "rho", "omega"), "nan", None, ("not a finite number",)),
    (("simulation", "input", "omegas"), "[inf]", None, ("not a finite number",)),
    (("simulation", "jitter_std"), "1e300", None, ("outside the range [0, 1e+12]",)),
]


def _key(where: tuple[str | int, ...]) -> str:
    out = ""
    for part in where:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


@pytest.mark.parametrize(("where", "raw", "adjust", "needles"), CASES, ids=lambda v: str(v))
def test_number_refused_with_key_value_and_range(
    tmp_path: Path,
    base: dict[str, Any],
    where: tuple[str | int, ...],
    raw: str,
    adjust: Any,
    needles: tuple[str, ...],
) -> None:
    doc = adjust(base) if adjust else base
    msg = config_message(tmp_path, config_text(doc, where, raw))
    assert f"{_key(where)}: " in msg or f"{_key(where)}[" in msg, msg
    for needle in needles:
        assert needle in msg, msg


def test_deeply_nested_toml_array(tmp_path: Path) -> None:
    text = "x = " + "[" * 500 + "]" * 500 + "\n"
    msg = config_message(tmp_path, text)
    assert "nested too deeply" in msg


# ----------------------------------------------------------------- ranges that need the log


def _analyze(cli_files: dict[str, Path], tmp_path: Path, where: tuple[str | int, ...], raw: str):
    import tomllib

    doc = tomllib.loads(cli_files["config"].read_text(encoding="utf-8"))
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(config_text(doc, where, raw), encoding="utf-8")
    return invoke("analyze", cli_files["csv"], "--config", cfg, "--out", tmp_path / "out")


@pytest.mark.parametrize(
    ("where", "raw", "needles"),
    [
        (("signals", "sample_time"), "100.0", ("signals.sample_time = 100 s", "longer than")),
        (("signals", "sample_time"), "1e-8", ("signals.sample_time = 1e-08 s", "fit in memory")),
        (("filter", "cutoff"), "5000.0", ("filter.cutoff = 5000 rad/s", "Nyquist", "3142")),
        (("filter", "lambdas"), "[4e-4, 8e-8, 8e-12]", ("filter.lambdas", "Nyquist")),
        (("classification", "confirm_samples"), "500000", ("confirm_samples = 500000", "[1,")),
    ],
    ids=lambda v: str(v),
)
def test_range_against_the_log(
    cli_files: dict[str, Path],
    tmp_path: Path,
    where: tuple[str | int, ...],
    raw: str,
    needles: tuple[str, ...],
) -> None:
    if where[:2] == ("filter", "lambdas"):
        import tomllib

        doc = tomllib.loads(cli_files["config"].read_text(encoding="utf-8"))
        doc["filter"] = {"lambdas": [1.0, 1.0, 1.0]}
        cfg = tmp_path / "cfg.toml"
        cfg.write_text(config_text(doc, where, raw), encoding="utf-8")
        res = invoke("analyze", cli_files["csv"], "--config", cfg, "--out", tmp_path / "out")
    else:
        res = _analyze(cli_files, tmp_path, where, raw)
    assert_user_error(res, *needles)
    assert not (tmp_path / "out").exists()


def test_simulate_duration_beyond_memory(cli_files: dict[str, Path], tmp_path: Path) -> None:
    import tomllib

    doc = tomllib.loads(cli_files["config"].read_text(encoding="utf-8"))
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(config_text(doc, ("simulation", "duration"), "1e9"), encoding="utf-8")
    res = invoke("simulate", cfg, "--out", tmp_path / "log.csv")
    assert_user_error(res, "simulation.duration: 1e+09 s", "fit in memory", "range: (0,")
    assert not (tmp_path / "log.csv").exists()


@pytest.mark.parametrize(("key", "raw"), [("delta_A", "nan"), ("delta_A", "inf"), ("mu", "nan")])
def test_synth_non_finite(cli_files: dict[str, Path], tmp_path: Path, key: str, raw: str) -> None:
    import tomllib

    doc = tomllib.loads(cli_files["config"].read_text(encoding="utf-8"))
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(config_text(doc, ("observer", key), raw), encoding="utf-8")
    res = invoke("synth", "--config", cfg, "--out", tmp_path / "gains.json")
    assert_user_error(res, f"observer.{key}", "not a finite number")

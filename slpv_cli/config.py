"""The experiment config: TOML, validated against ``schemas/config.schema.json``, then checked for
consistency (boxes, parameter names, window vs. filter transient)."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any, Literal

import numpy as np

from slpv_cli.errors import ConfigError
from slpv_cli.filter_design import filter_lambdas, filter_poles, transient_time
from slpv_cli.sim.spec import SimSpec, spec_from_config
from slpv_cli.types import ModeBox, param_names

Discretization = Literal["auto", "euler", "zoh", "foh"]
BoundMethod = Literal["theorem", "fixed", "separable"]
ObserverDesign = Literal["paper", "decay"]
SegmentTheta = Literal["box", "least_squares"]


@dataclass(frozen=True)
class SignalsConfig:
    u: str
    y: str
    time: str | None
    sample_time: float | None
    max_gap: float | None
    truth: str | None
    truth_states: tuple[str, ...]
    u_interpolation: str | None = None  # "hold" | "linear"; None: by log format
    time_unit: str | None = None  # CSV: "s" | "ms" | "us" | "ns"; None: from the name/values


@dataclass(frozen=True)
class FilterConfig:
    cutoff: float | None
    lambdas: tuple[float, ...] | None  # as given
    discretization: Discretization
    order: int  # p = max(n, m + 1)


@dataclass(frozen=True)
class BoundConfig:
    method: BoundMethod
    delta: float | None
    eps_theta: float | None
    eps_plus: float | None
    phi_plus: float | None
    fraction: float


@dataclass(frozen=True)
class ObserverConfig:
    """[observer]: the gain design of `slpv synth` (the defaults of a missing key are here)."""

    design: ObserverDesign = "paper"  # paper: LMI (24); decay: the decay-rate design
    delta_a: float | None = None  # observer.delta_A: bound on ‖A - Â‖ (Assumption 7), LMI (24)
    kappa: float = 100.0  # decay design: bound on cond(P)
    mu: float = 1000.0  # decay design: bound on ‖P L‖


def _parse_observer(table: dict[str, Any]) -> ObserverConfig:
    """The [observer] table (schema-checked): the keys given, the dataclass defaults else."""
    names = {"delta_A": "delta_a", "kappa": "kappa", "mu": "mu"}
    given: dict[str, Any] = {names[k]: float(v) for k, v in table.items() if k in names}
    if "design" in table:
        given["design"] = table["design"]
    return ObserverConfig(**given)


@dataclass(frozen=True)
class Config:
    """The experiment config, validated: every table of the TOML as typed values."""

    path: Path
    n: int
    m: int
    signals: SignalsConfig
    filter: FilterConfig
    window: float
    transient: float | None
    min_excitation: float
    max_condition: float
    bound: BoundConfig
    confirm_samples: int
    modes: tuple[ModeBox, ...]
    observer: ObserverConfig = ObserverConfig()
    segment_theta: SegmentTheta = "box"  # the offline segments' θ (offline/box_prior.py)
    simulation: SimSpec | None = None  # the [simulation] table (`slpv simulate`), if given

    @property
    def names(self) -> list[str]:
        return param_names(self.n, self.m)

    @property
    def r(self) -> int:
        return self.n + self.m + 1

    @property
    def p(self) -> int:
        """Filter order, eq. (4): p = max(n, m + 1)."""
        return max(self.n, self.m + 1)


def load_schema(name: str) -> dict[str, Any]:
    with (files("slpv_cli") / "schemas" / name).open(encoding="utf-8") as fh:
        schema: dict[str, Any] = json.load(fh)
    return schema


def _key_path(parts: Any) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _is_finite_number(_checker: Any, value: object) -> bool:
    """JSON Schema's "number", finite: TOML writes nan and inf (and 1e400 overflows to inf),
    which compare false against every minimum and maximum."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    return isinstance(value, int) or math.isfinite(value)


def _range_text(schema: dict[str, Any]) -> str:
    lo = schema.get("minimum", schema.get("exclusiveMinimum"))
    hi = schema.get("maximum", schema.get("exclusiveMaximum"))
    left = "(-inf" if lo is None else ("(" if "exclusiveMinimum" in schema else "[") + f"{lo:g}"
    right = "inf)" if hi is None else f"{hi:g}" + (")" if "exclusiveMaximum" in schema else "]")
    return f"{left}, {right}"


def _validator(schema: dict[str, Any]) -> Any:
    import jsonschema

    checker = jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("number", _is_finite_number)
    cls = jsonschema.validators.extend(jsonschema.Draft202012Validator, type_checker=checker)
    return cls(schema)


_RANGE = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")


def validate_against_schema(doc: dict[str, Any], schema_name: str, source: str) -> None:
    """Raise ConfigError naming the offending key and what the schema expects (every number
    finite and inside the range the schema gives its key)."""
    import jsonschema

    validator = _validator(load_schema(schema_name))
    errors = sorted(validator.iter_errors(doc), key=lambda e: (len(e.path), list(e.path)))
    if not errors:
        return
    err = errors[0]
    best = jsonschema.exceptions.best_match(errors) or err
    key = _key_path(best.absolute_path)
    message = best.message
    value = best.instance
    if isinstance(value, float) and not math.isfinite(value) and best.validator == "type":
        message = f"{value!r} is not a finite number (NaN and inf, or a value beyond ±1.8e308)"
    elif best.validator in _RANGE and isinstance(best.schema, dict):
        message = f"{value!r} is outside the range {_range_text(best.schema)}"
    elif best.validator == "additionalProperties":
        message = f"unknown key: {message}"
    elif best.validator == "minItems" and key == "modes":
        message = f"at least 2 modes are needed, {len(best.instance)} given"
    elif best.validator == "oneOf" and key.endswith("filter"):
        message = "give exactly one of 'cutoff' (rad/s) or 'lambdas'"
    raise ConfigError(f"{source}: {key}: {message}")


def read_toml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a TOML config file")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text file (TOML expected)") from err
    except RecursionError as err:
        raise ConfigError(f"{path}: not valid TOML: arrays or tables nested too deeply") from err
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the config: {err.strerror or err}") from err


def _parse_modes(doc: dict[str, Any], n: int, m: int, source: str) -> tuple[ModeBox, ...]:
    names = param_names(n, m)
    boxes: list[ModeBox] = []
    seen: set[str] = set()
    for k, mode in enumerate(doc["modes"]):
        name = str(mode["name"])
        where = f"{source}: modes[{k}] (name '{name}')"
        if name in seen:
            raise ConfigError(f"{where}: duplicate mode name")
        seen.add(name)
        missing = [p for p in names if p not in mode]
        if missing:
            raise ConfigError(
                f"{where}: missing parameter interval(s) {', '.join(missing)} "
                f"(n = {n}, m = {m} needs {', '.join(names)})"
            )
        extra = [key for key in mode if key != "name" and key not in names]
        if extra:
            raise ConfigError(
                f"{where}: parameter(s) {', '.join(extra)} do not exist for n = {n}, m = {m} "
                f"(expected {', '.join(names)})"
            )
        lo = np.array([float(mode[p][0]) for p in names])
        hi = np.array([float(mode[p][1]) for p in names])
        bad = [names[i] for i in range(len(names)) if lo[i] > hi[i]]
        if bad:
            raise ConfigError(
                f"{where}.{bad[0]}: lower bound {lo[names.index(bad[0])]} > upper "
                f"bound {hi[names.index(bad[0])]}"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError(f"{where}: interval bounds must be finite numbers")
        boxes.append(ModeBox(name=name, lo=lo, hi=hi))
    return tuple(boxes)


def simulation_spec(doc: dict[str, Any], source: str) -> SimSpec | None:
    """The [simulation] table of a schema-checked document as a SimSpec (None without one);
    a ConfigError names the file and the key."""
    if "simulation" not in doc:
        return None
    n, m = int(doc["model"]["n"]), int(doc["model"]["m"])
    try:
        return spec_from_config(doc["simulation"], n, m)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from err


def parse_config(doc: dict[str, Any], path: Path) -> Config:
    """Validate a parsed TOML document and build the Config (schema first, then consistency)."""
    source = str(path)
    validate_against_schema(doc, "config.schema.json", source)
    n = int(doc["model"]["n"])
    m = int(doc["model"]["m"])
    if m >= n:
        raise ConfigError(
            f"{source}: model.m: m = {m} must be smaller than n = {n} (proper system)"
        )
    sig = doc["signals"]
    if "time" not in sig and "sample_time" not in sig:
        raise ConfigError(
            f"{source}: signals: give 'time' (the time column) or 'sample_time' "
            "(rows are then sample_time apart)"
        )
    signals = SignalsConfig(
        u=sig["u"],
        y=sig["y"],
        time=sig.get("time"),
        sample_time=sig.get("sample_time"),
        max_gap=sig.get("max_gap"),
        truth=sig.get("truth"),
        truth_states=tuple(sig.get("truth_states", ())),
        u_interpolation=sig.get("u_interpolation"),
        time_unit=sig.get("time_unit"),
    )
    if signals.time_unit is not None and signals.time is None:
        raise ConfigError(
            f"{source}: signals.time_unit = '{signals.time_unit}' needs signals.time (the "
            "column it is the unit of)"
        )
    if signals.truth_states and len(signals.truth_states) != n:
        raise ConfigError(
            f"{source}: signals.truth_states: {len(signals.truth_states)} columns given, "
            f"n = {n} expected (y, y', ..., y^(n-1))"
        )
    flt = doc["filter"]
    p = max(n, m + 1)
    lambdas = tuple(float(v) for v in flt["lambdas"]) if "lambdas" in flt else None
    if lambdas is not None:
        if len(lambdas) != p:
            raise ConfigError(
                f"{source}: filter.lambdas: {len(lambdas)} values given, the filter order is "
                f"p = max(n, m + 1) = {p}"
            )
        if lambdas[-1] <= 0:
            raise ConfigError(f"{source}: filter.lambdas: lambda_p must be > 0")
    ident = doc["identification"]
    filt = FilterConfig(
        cutoff=flt.get("cutoff"),
        lambdas=lambdas,
        discretization=flt.get("discretization", "auto"),
        order=p,
    )
    lam = filter_lambdas(filt)
    if np.any(filter_poles(lam).real >= 0):
        raise ConfigError(f"{source}: filter.lambdas: 1/(1 + λ1 s + … + λp s^p) is not stable")
    xi = float(ident["transient"]) if "transient" in ident else transient_time(lam)
    if "transient" in ident:
        xi_from = f"identification.transient = {ident['transient']:g} s"
    elif filt.cutoff is not None:
        xi_from = f"from filter.cutoff = {filt.cutoff:g} rad/s"
    else:
        xi_from = "from filter.lambdas"
    if float(ident["window"]) <= xi:
        raise ConfigError(
            f"{source}: identification.window = {ident['window']:g} s is not longer than the "
            f"filter transient ξ = {xi:.4g} s ({xi_from}); use a longer identification.window "
            "or a higher filter.cutoff"
        )
    bnd = doc["bound"]
    bound = BoundConfig(
        method=bnd["method"],
        delta=bnd.get("delta"),
        eps_theta=bnd.get("eps_theta"),
        eps_plus=bnd.get("eps_plus"),
        phi_plus=bnd.get("phi_plus"),
        fraction=float(bnd.get("fraction", 0.5)),
    )
    modes = _parse_modes(doc, n, m, source)
    return Config(
        path=path,
        n=n,
        m=m,
        signals=signals,
        filter=filt,
        window=float(ident["window"]),
        transient=ident.get("transient"),
        min_excitation=float(ident.get("min_excitation", 0.0)),
        max_condition=float(ident.get("max_condition", 1e8)),
        segment_theta="least_squares" if ident.get("segment_theta") == "least_squares" else "box",
        bound=bound,
        confirm_samples=int(doc.get("classification", {}).get("confirm_samples", 2)),
        modes=modes,
        observer=_parse_observer(doc.get("observer", {})),
        simulation=simulation_spec(doc, source),
    )


def load_config(path: Path) -> Config:
    return parse_config(read_toml(path), path)


def check_sampling(cfg: Config, h: float, samples: int) -> None:
    """The config against the log's grid: the filter below the Nyquist rate π/h, and
    confirm_samples within the log (the ranges that depend on the data, beside the schema's)."""
    nyquist = math.pi / h
    if cfg.filter.cutoff is not None and cfg.filter.cutoff >= nyquist:
        raise ConfigError(
            f"{cfg.path}: filter.cutoff = {cfg.filter.cutoff:g} rad/s is not below the Nyquist "
            f"rate π/h = {nyquist:.4g} rad/s of the sample time h = {h:g} s (range: (0, "
            f"{nyquist:.4g}) rad/s)"
        )
    if cfg.filter.lambdas is not None:
        fastest = float(np.max(np.abs(filter_poles(filter_lambdas(cfg.filter)))))
        if fastest >= nyquist:
            raise ConfigError(
                f"{cfg.path}: filter.lambdas: the fastest pole of F, |s| = {fastest:.4g} rad/s, "
                f"is not below the Nyquist rate π/h = {nyquist:.4g} rad/s of the sample time "
                f"h = {h:g} s"
            )
    if cfg.confirm_samples > samples:
        raise ConfigError(
            f"{cfg.path}: classification.confirm_samples = {cfg.confirm_samples} is more than "
            f"the log's {samples} samples (range: [1, {samples}])"
        )

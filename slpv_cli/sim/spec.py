"""The ``[simulation]`` table → :class:`SimSpec`, what :func:`slpv_cli.sim.simulate.simulate`
needs (numpy only: the config parses it without loading the simulator's compiled kernel).

Configuration (TOML ``[simulation]`` table; the contract of :func:`spec_from_config`)
-----------------------------------------------------------------------------------
::

    [simulation]
    duration = 60.0               # s (required)
    sample_time = 0.001           # s, h (required)
    substeps = 10                 # RK4 steps per sample (optional, default 10)
    seed = 1                      # int >= 0 (optional, default 0)
    a_delta = [0.2, 0.2, 0.2]     # n values (optional, default zeros)
    input_noise_std = 0.0548      # ν1 std (optional, default 0); sqrt(0.003) in the paper
    output_noise_std = 0.0548     # ν2 std (optional, default 0)
    jitter_std = 0.0              # s (optional, default 0, at most 0.25 * sample_time)
    drop_fraction = 0.0           # in [0, 1) (optional, default 0)
    gaps = [[20.0, 21.5]]         # [start, end) spans in s removed from the log (optional)
    [simulation.rho]               # optional: without it ρ ≡ 0
    amplitude = 1.0               # required in the table
    omega = 0.1047                # rad/s, required in the table
    phase = 0.0                   # rad, optional, default 0
    [simulation.input]
    amplitudes = [3, 3, 3, 3]     # required, at least one
    omegas = [10, 1, 0.1, 0.01]   # rad/s, required, same length
    phases = [0, 0, 0, 0]         # rad, optional, default zeros
    [[simulation.modes]]
    name = "1"                    # a string, unique
    a0 = [-5, 2]                  # [nominal, gain on rho]: a0 = -5 + 2 rho
    a1 = [-2, 1]
    a2 = [-9, 3]
    b0 = [4, 1]                   # every a0..a{n-1}, b0..b{m} is required, no other key
    [[simulation.schedule]]
    start = 0.0                   # s; the first entry must start at 0
    mode = "1"                    # a name of simulation.modes
    [[simulation.schedule]]
    start = 15.0
    mode = "2"

Unknown keys are errors (they are usually typos). Errors name the key, with 0-based indices into
the arrays of tables, e.g. ``simulation.schedule[2].mode: 'x' is not a mode of simulation.modes``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slpv_cli.errors import ConfigError
from slpv_cli.limits import max_samples
from slpv_cli.types import param_names as parameter_names

__all__ = ["SimMode", "SimSpec", "parameter_names", "spec_from_config"]

_JITTER_MAX = 0.25  # jitter_std <= _JITTER_MAX * sample_time


def _frozen_vector(value: Any, what: str) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{what}: expected a list of numbers") from err
    if arr.ndim != 1:
        raise ConfigError(f"{what}: expected a 1-D list of numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what}: all values must be finite")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class SimMode:
    """One discrete mode σ: θ_σ(ρ) = nominal + rho_gain·ρ.

    Attributes
    ----------
    name : the mode's name, as logged in ``sigma``.
    nominal : (r,) c0_σ, order [a0 … a_{n-1}, b0 … b_m] (plus sign convention).
    rho_gain : (r,) c1_σ, same order.
    """

    name: str
    nominal: NDArray[np.float64]
    rho_gain: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"mode name {self.name!r}: must be a non-empty string")
        nominal = _frozen_vector(self.nominal, f"mode {self.name!r}: nominal")
        gain = _frozen_vector(self.rho_gain, f"mode {self.name!r}: rho_gain")
        if nominal.shape != gain.shape:
            raise ConfigError(
                f"mode {self.name!r}: nominal has {nominal.size} values, rho_gain {gain.size}"
            )
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "rho_gain", gain)

    def theta(self, rho: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """θ_σ(ρ), shape ``np.shape(rho) + (r,)``."""
        rho_arr = np.asarray(rho, dtype=np.float64)[..., None]
        return np.asarray(self.nominal + self.rho_gain * rho_arr, dtype=np.float64)


@dataclass(frozen=True)
class SimSpec:
    """Everything :func:`simulate` needs; see the module docstring for the semantics.

    Validated on construction (:class:`~slpv_cli.errors.ConfigError`, messages name the TOML keys
    of :func:`spec_from_config`). Times in s, angular frequencies in rad/s.
    """

    n: int
    m: int
    duration: float
    sample_time: float
    substeps: int
    seed: int
    modes: tuple[SimMode, ...]
    schedule: tuple[tuple[float, str], ...]
    rho_amplitude: float
    rho_omega: float
    rho_phase: float
    input_amplitudes: tuple[float, ...]
    input_omegas: tuple[float, ...]
    input_phases: tuple[float, ...]
    input_noise_std: float
    output_noise_std: float
    a_delta: NDArray[np.float64]
    jitter_std: float = 0.0
    drop_fraction: float = 0.0
    gaps: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        n, m = self.n, self.m
        if not _is_int(n) or n < 1:
            raise ConfigError(f"model order n = {n!r}: must be an integer >= 1")
        if not _is_int(m) or m < 0:
            raise ConfigError(f"input order m = {m!r}: must be an integer >= 0")
        for key in ("duration", "sample_time"):
            value = getattr(self, key)
            if not _is_real(value) or not value > 0:
                raise ConfigError(f"simulation.{key}: must be a finite number > 0, got {value!r}")
        if self.num_samples < 2:
            raise ConfigError(
                f"simulation.duration: {self.duration} s holds fewer than two samples of "
                f"simulation.sample_time = {self.sample_time} s"
            )
        if not _is_int(self.substeps) or self.substeps < 1:
            raise ConfigError(
                f"simulation.substeps: must be an integer >= 1, got {self.substeps!r}"
            )
        if not _is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"simulation.seed: must be an integer >= 0, got {self.seed!r}")

        if not self.modes:
            raise ConfigError("simulation.modes: at least one mode is required")
        r = n + m + 1
        names: set[str] = set()
        for i, mode in enumerate(self.modes):
            if not isinstance(mode, SimMode):
                raise ConfigError(f"simulation.modes[{i}]: expected a SimMode")
            if mode.name in names:
                raise ConfigError(f"simulation.modes[{i}].name: duplicate mode name {mode.name!r}")
            names.add(mode.name)
            if mode.nominal.size != r:
                raise ConfigError(
                    f"simulation.modes[{i}]: mode {mode.name!r} has {mode.nominal.size} "
                    f"parameters, the model (n = {n}, m = {m}) has {r}: {parameter_names(n, m)}"
                )

        if not self.schedule:
            raise ConfigError("simulation.schedule: at least one entry is required")
        last = -1
        for i, entry in enumerate(self.schedule):
            start, name = entry
            if not _is_real(start) or start < 0:
                raise ConfigError(
                    f"simulation.schedule[{i}].start: must be a finite number >= 0, got {start!r}"
                )
            if name not in names:
                known = ", ".join(repr(x) for x in sorted(names))
                raise ConfigError(
                    f"simulation.schedule[{i}].mode: {name!r} is not a mode of simulation.modes "
                    f"({known})"
                )
            k = self._sample_of(start)
            if i == 0 and k != 0:
                raise ConfigError(
                    f"simulation.schedule[0].start: the first entry must start at 0, got {start}"
                )
            if i > 0 and k <= last:
                raise ConfigError(
                    f"simulation.schedule[{i}].start: {start} s is not after the previous entry "
                    f"on the sample grid (h = {self.sample_time} s); sort the schedule and keep "
                    f"entries at least one sample apart"
                )
            if k >= self.num_samples:
                raise ConfigError(
                    f"simulation.schedule[{i}].start: {start} s is after the last sample "
                    f"({(self.num_samples - 1) * self.sample_time} s)"
                )
            last = k

        for key in ("amplitude", "omega", "phase"):
            value = getattr(self, f"rho_{key}")
            if not _is_real(value):
                raise ConfigError(f"simulation.rho.{key}: must be a finite number, got {value!r}")
        lengths = {len(self.input_amplitudes), len(self.input_omegas), len(self.input_phases)}
        if len(lengths) != 1:
            raise ConfigError(
                "simulation.input: amplitudes, omegas and phases must have the same length, got "
                f"{len(self.input_amplitudes)}, {len(self.input_omegas)}, {len(self.input_phases)}"
            )
        for key in ("amplitudes", "omegas", "phases"):
            values = getattr(self, f"input_{key}")
            if not all(_is_real(v) for v in values):
                raise ConfigError(f"simulation.input.{key}: all values must be finite numbers")
        for key in ("input_noise_std", "output_noise_std", "jitter_std"):
            value = getattr(self, key)
            if not _is_real(value) or value < 0:
                raise ConfigError(f"simulation.{key}: must be a finite number >= 0, got {value!r}")
        if self.jitter_std > _JITTER_MAX * self.sample_time:
            raise ConfigError(
                f"simulation.jitter_std: {self.jitter_std} s is more than {_JITTER_MAX} * "
                f"simulation.sample_time ({_JITTER_MAX * self.sample_time} s); the samples would "
                "reorder"
            )
        a_delta = _frozen_vector(self.a_delta, "simulation.a_delta")
        if a_delta.shape != (n,):
            raise ConfigError(f"simulation.a_delta: expected n = {n} values, got {a_delta.size}")
        object.__setattr__(self, "a_delta", a_delta)
        if not _is_real(self.drop_fraction) or not 0 <= self.drop_fraction < 1:
            raise ConfigError(
                f"simulation.drop_fraction: must be in [0, 1), got {self.drop_fraction!r}"
            )
        for i, gap in enumerate(self.gaps):
            if len(gap) != 2 or not all(_is_real(v) for v in gap) or not gap[0] < gap[1]:
                raise ConfigError(
                    f"simulation.gaps[{i}]: expected [start, end] with start < end, got {gap!r}"
                )

    def check_memory(self) -> None:
        """ConfigError when the simulated log would not fit in memory (checked before
        simulating, not when the config is read: analyzing a log never runs the simulation)."""
        n, m = self.n, self.m
        fits = max_samples(64 * (8 + 3 * n + m + 1))  # the columns, their copies, the writer's
        if self.num_samples > fits:
            raise ConfigError(
                f"simulation.duration: {self.duration:g} s at simulation.sample_time = "
                f"{self.sample_time:g} s is {self.num_samples:.4g} samples; about {fits:.3g} fit "
                f"in memory (range: (0, {fits * self.sample_time:.4g}] s at this sample time)"
            )

    @property
    def num_samples(self) -> int:
        """N = ⌊duration / sample_time⌋ (samples at k·h, k < N)."""
        return math.floor(self.duration / self.sample_time + 1e-9)

    @property
    def param_names(self) -> list[str]:
        """``["a0", …, "b{m}"]``."""
        return parameter_names(self.n, self.m)

    def _sample_of(self, start: float) -> int:
        return math.floor(start / self.sample_time + 0.5)

    def switch_samples(self) -> list[int]:
        """Sample index at which each schedule entry takes effect."""
        return [self._sample_of(start) for start, _ in self.schedule]


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _is_real(value: object) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    return math.isfinite(float(value))


# --------------------------------------------------------------------------- config parsing


def _require_table(value: object, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key}: expected a table, got {type(value).__name__}")
    return value


def _check_keys(table: Mapping[str, Any], key: str, required: set[str], optional: set[str]) -> None:
    for k in table:
        if k not in required and k not in optional:
            known = ", ".join(sorted(required | optional))
            raise ConfigError(f"{key}.{k}: unknown key (known keys: {known})")
    for k in sorted(required):
        if k not in table:
            raise ConfigError(f"{key}.{k}: missing (required)")


def _number(value: object, key: str) -> float:
    if not _is_real(value):
        raise ConfigError(f"{key}: expected a finite number, got {value!r}")
    assert isinstance(value, int | float | np.integer | np.floating)
    return float(value)


def _integer(value: object, key: str) -> int:
    if not _is_int(value):
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    assert isinstance(value, int | np.integer)
    return int(value)


def _numbers(value: object, key: str, length: int | None = None) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ConfigError(f"{key}: expected a list of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise ConfigError(f"{key}: expected {length} values, got {len(value)}")
    return tuple(_number(v, f"{key}[{i}]") for i, v in enumerate(value))


def _tables(value: object, key: str) -> list[Mapping[str, Any]]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ConfigError(f"{key}: expected an array of tables ([[{key}]])")
    return [_require_table(v, f"{key}[{i}]") for i, v in enumerate(value)]


def spec_from_config(cfg: Mapping[str, Any], n: int, m: int) -> SimSpec:
    """Build a :class:`SimSpec` from the parsed TOML ``[simulation]`` table.

    Parameters
    ----------
    cfg : the ``[simulation]`` table itself (e.g. ``tomllib.load(f)["simulation"]``).
    n, m : model orders (from the model section of the configuration).

    Raises
    ------
    ConfigError
        naming the offending key (0-based indices into arrays of tables) on any problem.
    """
    sim = _require_table(cfg, "simulation")
    _check_keys(
        sim,
        "simulation",
        required={"duration", "sample_time", "input", "modes", "schedule"},
        optional={
            "seed",
            "rho",
            "substeps",
            "a_delta",
            "input_noise_std",
            "output_noise_std",
            "jitter_std",
            "drop_fraction",
            "gaps",
        },
    )
    if "rho" in sim:
        rho = _require_table(sim["rho"], "simulation.rho")
        _check_keys(rho, "simulation.rho", {"amplitude", "omega"}, {"phase"})
    else:
        rho = {"amplitude": 0.0, "omega": 0.0}  # no scheduling variable: ρ ≡ 0
    inp = _require_table(sim["input"], "simulation.input")
    _check_keys(inp, "simulation.input", {"amplitudes", "omegas"}, {"phases"})
    amplitudes = _numbers(inp["amplitudes"], "simulation.input.amplitudes")
    if not amplitudes:
        raise ConfigError("simulation.input.amplitudes: at least one sine is required")
    omegas = _numbers(inp["omegas"], "simulation.input.omegas", len(amplitudes))
    if "phases" in inp:
        phases = _numbers(inp["phases"], "simulation.input.phases", len(amplitudes))
    else:
        phases = (0.0,) * len(amplitudes)

    pnames = parameter_names(n, m)
    modes: list[SimMode] = []
    for i, table in enumerate(_tables(sim["modes"], "simulation.modes")):
        key = f"simulation.modes[{i}]"
        for k in table:
            if k != "name" and k not in pnames:
                raise ConfigError(
                    f"{key}.{k}: not a parameter of the model (n = {n}, m = {m}: "
                    f"{', '.join(pnames)})"
                )
        for k in ["name", *pnames]:
            if k not in table:
                raise ConfigError(
                    f"{key}.{k}: missing (every mode needs name and {', '.join(pnames)})"
                )
        name = table["name"]
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{key}.name: expected a non-empty string, got {name!r}")
        pairs = [_numbers(table[p], f"{key}.{p}", 2) for p in pnames]
        modes.append(
            SimMode(
                name=name,
                nominal=np.array([c0 for c0, _ in pairs]),
                rho_gain=np.array([c1 for _, c1 in pairs]),
            )
        )

    schedule: list[tuple[float, str]] = []
    for i, table in enumerate(_tables(sim["schedule"], "simulation.schedule")):
        key = f"simulation.schedule[{i}]"
        _check_keys(table, key, {"start", "mode"}, set())
        mode_name = table["mode"]
        if not isinstance(mode_name, str):
            raise ConfigError(f"{key}.mode: expected a mode name (string), got {mode_name!r}")
        schedule.append((_number(table["start"], f"{key}.start"), mode_name))

    gaps: list[tuple[float, float]] = []
    if "gaps" in sim:
        raw_gaps = sim["gaps"]
        if isinstance(raw_gaps, str | bytes) or not isinstance(raw_gaps, Sequence):
            raise ConfigError("simulation.gaps: expected a list of [start, end] pairs")
        for i, gap in enumerate(raw_gaps):
            t0, t1 = _numbers(gap, f"simulation.gaps[{i}]", 2)
            gaps.append((t0, t1))

    a_delta = _numbers(sim["a_delta"], "simulation.a_delta", n) if "a_delta" in sim else (0.0,) * n
    return SimSpec(
        n=n,
        m=m,
        duration=_number(sim["duration"], "simulation.duration"),
        sample_time=_number(sim["sample_time"], "simulation.sample_time"),
        substeps=_integer(sim.get("substeps", 10), "simulation.substeps"),
        seed=_integer(sim.get("seed", 0), "simulation.seed"),
        modes=tuple(modes),
        schedule=tuple(schedule),
        rho_amplitude=_number(rho["amplitude"], "simulation.rho.amplitude"),
        rho_omega=_number(rho["omega"], "simulation.rho.omega"),
        rho_phase=_number(rho.get("phase", 0.0), "simulation.rho.phase"),
        input_amplitudes=amplitudes,
        input_omegas=omegas,
        input_phases=phases,
        input_noise_std=_number(sim.get("input_noise_std", 0.0), "simulation.input_noise_std"),
        output_noise_std=_number(sim.get("output_noise_std", 0.0), "simulation.output_noise_std"),
        a_delta=np.array(a_delta),
        jitter_std=_number(sim.get("jitter_std", 0.0), "simulation.jitter_std"),
        drop_fraction=_number(sim.get("drop_fraction", 0.0), "simulation.drop_fraction"),
        gaps=tuple(gaps),
    )

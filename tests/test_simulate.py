"""Tests of the switched-LPV simulator (slpv_cli.sim.simulate); plus sign, method.md §1."""

from __future__ import annotations

import copy
import re
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from slpv_cli.errors import ConfigError
from slpv_cli.sim.simulate import SimMode, SimSpec, simulate, spec_from_config

PAPER_MODES: list[dict[str, Any]] = [
    {"name": "1", "a0": [-5, 2], "a1": [-2, 1], "a2": [-9, 3], "b0": [4, 1]},
    {"name": "2", "a0": [-11, 2], "a1": [-6, 1], "a2": [-17, 3], "b0": [14, 1]},
]
# Ω1, Ω2 of the paper's Section 5, rows a0, a1, a2, b0: [lo, hi]
PAPER_BOXES = {
    "1": np.array([[-7, -3], [-3, -1], [-12, -6], [3, 5]], dtype=float),
    "2": np.array([[-13, -9], [-7, -5], [-20, -14], [13, 15]], dtype=float),
}


def paper_cfg(**overrides: Any) -> dict[str, Any]:
    """The paper's Section 5 example as a [simulation] table, switching every duration / 4."""
    duration = float(overrides.get("duration", 60.0))
    cfg: dict[str, Any] = {
        "duration": duration,
        "sample_time": 0.001,
        "substeps": 10,
        "seed": 1,
        "a_delta": [0.2, 0.2, 0.2],
        "input_noise_std": float(np.sqrt(0.003)),
        "output_noise_std": float(np.sqrt(0.003)),
        "rho": {"amplitude": 1.0, "omega": 0.1047, "phase": 0.0},
        "input": {"amplitudes": [3, 3, 3, 3], "omegas": [10, 1, 0.1, 0.01]},
        "modes": copy.deepcopy(PAPER_MODES),
        "schedule": [{"start": i * duration / 4, "mode": "12"[i % 2]} for i in range(4)],
    }
    cfg.update(overrides)
    return cfg


def state(out: dict[str, NDArray[Any]], n: int) -> NDArray[np.float64]:
    return np.stack([out[f"x{i}"] for i in range(n)])


def max_rel(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """max over components of max|a - b| / max|b| (rows are components)."""
    return float(np.max(np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)))


def ode_rhs(spec: SimSpec, mode: SimMode) -> Any:
    """Right-hand side of the noise-free plant in one mode, written independently of the kernel."""
    n, m = spec.n, spec.m
    amp = np.array(spec.input_amplitudes)
    om = np.array(spec.input_omegas)
    ph = np.array(spec.input_phases)

    def u_deriv(t: float, j: int) -> float:
        return float(np.sum(amp * om**j * np.sin(om * t + ph + j * np.pi / 2)))

    def rhs(t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        rho = spec.rho_amplitude * np.sin(spec.rho_omega * t + spec.rho_phase)
        theta = mode.nominal + mode.rho_gain * rho
        a = theta[:n] + spec.a_delta
        b = theta[n:]
        dx = np.empty(n)
        dx[:-1] = x[1:]
        dx[-1] = a @ x + sum(b[j] * u_deriv(t, j) for j in range(m + 1))
        return dx

    return rhs


# --------------------------------------------------------------------------- accuracy


def test_accuracy_against_solve_ivp_one_mode() -> None:
    """Noise-free paper mode 1 with ρ varying: RK4 at h = 1 ms vs DOP853.

    The requirement is 1e-7 relative; DOP853 at rtol 1e-10 is itself only good to ~2e-8 here, so
    the reference runs at rtol 1e-12 (error ~1e-10; at rtol 1e-13 the gap drops to ~1e-12).
    """
    cfg = paper_cfg(
        duration=10.0,
        input_noise_std=0.0,
        output_noise_std=0.0,
        schedule=[{"start": 0.0, "mode": "1"}],
        rho={"amplitude": 1.0, "omega": 0.5, "phase": 0.3},  # faster ρ than the paper's
    )
    spec = spec_from_config(cfg, 3, 0)
    out10 = simulate(spec)
    out40 = simulate(spec_from_config({**cfg, "substeps": 40}, 3, 0))
    t = out10["t"]
    sol = solve_ivp(
        ode_rhs(spec, spec.modes[0]),
        (0.0, t[-1]),
        np.zeros(3),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=t,
    )
    assert sol.success
    assert max_rel(state(out10, 3), sol.y) < 1e-9
    assert max_rel(state(out40, 3), sol.y) < 1e-9
    # self-convergence: RK4 with 10 substeps is already at round-off (measured ~4e-14)
    assert max_rel(state(out10, 3), state(out40, 3)) < 1e-11


def test_accuracy_substeps_with_noise_and_switches() -> None:
    """Actuator noise and switches sit on step boundaries: 10 vs 40 substeps still agree."""
    cfg = paper_cfg(
        duration=4.0,
        schedule=[{"start": 0.0, "mode": "1"}, {"start": 1.0, "mode": "2"}],
    )
    out10 = simulate(spec_from_config(cfg, 3, 0))
    out40 = simulate(spec_from_config({**cfg, "substeps": 40}, 3, 0))
    assert max_rel(state(out10, 3), state(out40, 3)) < 1e-10


def test_higher_input_derivatives_against_solve_ivp() -> None:
    """n = 3, m = 2 (u, u', u'' analytic in the forcing) with phases and aδ, vs solve_ivp."""
    modes = [
        {
            "name": "a",
            "a0": [-6, 0.5],
            "a1": [-11, 1],
            "a2": [-6, 0.3],
            "b0": [2, 0.5],
            "b1": [1, -0.2],
            "b2": [0.5, 0.1],
        }
    ]
    cfg = {
        "duration": 5.0,
        "sample_time": 0.002,
        "seed": 3,
        "a_delta": [0.1, -0.1, 0.05],
        "rho": {"amplitude": 0.8, "omega": 0.7, "phase": 0.2},
        "input": {"amplitudes": [1.0, 0.5], "omegas": [2.0, 7.0], "phases": [0.3, 1.1]},
        "modes": modes,
        "schedule": [{"start": 0.0, "mode": "a"}],
    }
    spec = spec_from_config(cfg, 3, 2)
    out = simulate(spec)
    sol = solve_ivp(
        ode_rhs(spec, spec.modes[0]),
        (0.0, out["t"][-1]),
        np.zeros(3),
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        t_eval=out["t"],
    )
    assert max_rel(state(out, 3), sol.y) < 1e-8


def test_n2_m1_reproduces_the_ode() -> None:
    """x1 is the derivative of x0, and y'' = Σ (a_i + aδ_i) y^(i) + b0 u + b1 u' holds."""
    h = 0.001
    cfg = {
        "duration": 8.0,
        "sample_time": h,
        "seed": 0,
        "a_delta": [0.1, -0.2],
        "rho": {"amplitude": 1.0, "omega": 0.8},
        "input": {"amplitudes": [2.0, 1.0], "omegas": [1.0, 3.0], "phases": [0.0, 0.5]},
        "modes": [
            {"name": "p", "a0": [-4, 1], "a1": [-3, 0.5], "b0": [2, 0.5], "b1": [1, 0.2]},
            {"name": "q", "a0": [-9, 1], "a1": [-2, 0.5], "b0": [5, 0.5], "b1": [-1, 0.2]},
        ],
        "schedule": [{"start": 0.0, "mode": "p"}, {"start": 4.0, "mode": "q"}],
    }
    spec = spec_from_config(cfg, 2, 1)
    out = simulate(spec)
    t, x0, x1, u = out["t"], out["x0"], out["x1"], out["u"]
    np.testing.assert_array_equal(out["y"], x0)  # no output noise requested
    # u is the clean analytic input
    u_ref = 2.0 * np.sin(t) + np.sin(3.0 * t + 0.5)
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-12)
    du = 2.0 * np.cos(t) + 3.0 * np.cos(3.0 * t + 0.5)

    # central differences, away from the switch (y'' jumps there)
    k = np.arange(1, t.size - 1)
    k = k[np.abs(t[k] - 4.0) > 2 * h]
    dx0 = (x0[k + 1] - x0[k - 1]) / (2 * h)
    dx1 = (x1[k + 1] - x1[k - 1]) / (2 * h)
    scale1 = np.abs(x1).max()
    assert np.abs(dx0 - x1[k]).max() < 1e-5 * scale1

    a0 = out["theta_a0"][k] + 0.1
    a1 = out["theta_a1"][k] - 0.2
    rhs = a0 * x0[k] + a1 * x1[k] + out["theta_b0"][k] * u[k] + out["theta_b1"][k] * du[k]
    assert np.abs(dx1 - rhs).max() < 1e-4 * np.abs(rhs).max()


# --------------------------------------------------------------------------- schedule


def test_switches_happen_at_the_right_samples() -> None:
    h = 0.01
    cfg = paper_cfg(
        duration=1.0,
        sample_time=h,
        input_noise_std=0.0,
        output_noise_std=0.0,
        schedule=[
            {"start": 0.0, "mode": "1"},
            {"start": 0.234, "mode": "2"},  # rounds to sample 23
            {"start": 0.5, "mode": "1"},
            {"start": 0.7049, "mode": "2"},  # rounds to sample 70
        ],
    )
    spec = spec_from_config(cfg, 3, 0)
    assert spec.switch_samples() == [0, 23, 50, 70]
    out = simulate(spec)
    assert out["t"].size == 100
    np.testing.assert_allclose(out["t"], np.arange(100) * h, rtol=0, atol=1e-15)
    expected = np.array(["1"] * 23 + ["2"] * 27 + ["1"] * 20 + ["2"] * 30)
    np.testing.assert_array_equal(out["sigma"], expected)
    np.testing.assert_array_equal(out["sigma_index"], (expected == "2").astype(np.int64))
    # θ jumps exactly where σ does: b0 goes 4 + ρ -> 14 + ρ
    jumps = np.flatnonzero(np.abs(np.diff(out["theta_b0"])) > 5) + 1
    np.testing.assert_array_equal(jumps, [23, 50, 70])
    # the state is continuous across a switch (no jump in y, y', y'')
    for i in range(3):
        d = np.abs(np.diff(out[f"x{i}"]))
        assert d[22] < 10 * np.median(d) + 1e-12


def test_mode_change_is_applied_from_the_switch_sample() -> None:
    """The interval [t_k, t_k+1) uses σ_k: the first step after a switch uses the new mode."""
    base = paper_cfg(duration=0.05, input_noise_std=0.0, output_noise_std=0.0)
    one = simulate(spec_from_config({**base, "schedule": [{"start": 0.0, "mode": "1"}]}, 3, 0))
    sw = simulate(
        spec_from_config(
            {**base, "schedule": [{"start": 0.0, "mode": "1"}, {"start": 0.02, "mode": "2"}]},
            3,
            0,
        )
    )
    for i in range(3):
        np.testing.assert_array_equal(sw[f"x{i}"][:21], one[f"x{i}"][:21])
        assert sw[f"x{i}"][21] != one[f"x{i}"][21]


# --------------------------------------------------------------------------- configuration


def _without(table: dict[str, Any], key: str) -> dict[str, Any]:
    return {k: v for k, v in table.items() if k != key}


def _bad_configs() -> list[tuple[str, dict[str, Any], str]]:
    c = paper_cfg
    modes_missing_b0 = copy.deepcopy(PAPER_MODES)
    del modes_missing_b0[1]["b0"]
    modes_extra = copy.deepcopy(PAPER_MODES)
    modes_extra[0]["a3"] = [1, 0]
    modes_triple = copy.deepcopy(PAPER_MODES)
    modes_triple[1]["a1"] = [1, 2, 3]
    modes_dup = copy.deepcopy(PAPER_MODES)
    modes_dup[1]["name"] = "1"
    modes_intname = copy.deepcopy(PAPER_MODES)
    modes_intname[0]["name"] = 1
    modes_nan = copy.deepcopy(PAPER_MODES)
    modes_nan[0]["a2"] = [float("nan"), 3]
    sched = c()["schedule"]
    return [
        (
            "unknown schedule mode",
            c(schedule=[*sched[:2], {"start": 30.0, "mode": "x"}]),
            "simulation.schedule[2].mode: 'x' is not a mode of simulation.modes",
        ),
        ("missing parameter", c(modes=modes_missing_b0), "simulation.modes[1].b0: missing"),
        ("extra parameter", c(modes=modes_extra), "simulation.modes[0].a3: not a parameter"),
        ("pair expected", c(modes=modes_triple), "simulation.modes[1].a1: expected 2 values"),
        ("duplicate name", c(modes=modes_dup), "simulation.modes[1].name: duplicate"),
        ("name not a string", c(modes=modes_intname), "simulation.modes[0].name"),
        ("nan parameter", c(modes=modes_nan), "simulation.modes[0].a2[0]"),
        ("missing key", _without(c(), "sample_time"), "simulation.sample_time: missing"),
        ("typo key", {**c(), "sample_tim": 0.001}, "simulation.sample_tim: unknown key"),
        ("negative duration", c(duration=-1.0), "simulation.duration"),
        ("string number", c(duration="60"), "simulation.duration"),
        ("too short", c(duration=0.0015), "simulation.duration"),
        ("bool substeps", c(substeps=True), "simulation.substeps"),
        ("zero substeps", c(substeps=0), "simulation.substeps"),
        ("float seed", c(seed=1.5), "simulation.seed"),
        ("negative seed", c(seed=-1), "simulation.seed"),
        ("a_delta length", c(a_delta=[0.2, 0.2]), "simulation.a_delta"),
        ("negative noise", c(output_noise_std=-0.1), "simulation.output_noise_std"),
        ("rho typo", c(rho={"amplitude": 1.0, "omgea": 0.1}), "simulation.rho.omgea"),
        ("rho missing omega", c(rho={"amplitude": 1.0}), "simulation.rho.omega: missing"),
        (
            "input lengths",
            c(input={"amplitudes": [1, 2], "omegas": [1.0]}),
            "simulation.input.omegas: expected 2 values",
        ),
        ("no input", c(input={"amplitudes": [], "omegas": []}), "simulation.input.amplitudes"),
        (
            "first start",
            c(schedule=[{"start": 1.0, "mode": "1"}]),
            "simulation.schedule[0].start",
        ),
        (
            "unsorted",
            c(schedule=[sched[0], sched[2], sched[1]]),
            "simulation.schedule[2].start",
        ),
        (
            "same sample",
            c(schedule=[sched[0], {"start": 0.0004, "mode": "2"}]),
            "simulation.schedule[1].start",
        ),
        (
            "after the end",
            c(schedule=[sched[0], {"start": 61.0, "mode": "2"}]),
            "simulation.schedule[1].start",
        ),
        ("schedule typo", c(schedule=[{"start": 0.0, "mdoe": "1"}]), "simulation.schedule[0]"),
        ("jitter", c(jitter_std=0.001), "simulation.jitter_std"),
        ("drop", c(drop_fraction=1.0), "simulation.drop_fraction"),
        ("gap order", c(gaps=[[10.0, 12.0], [5.0, 4.0]]), "simulation.gaps[1]"),
        ("gap shape", c(gaps=[[10.0]]), "simulation.gaps[0]"),
        ("modes not tables", c(modes="1"), "simulation.modes"),
    ]


@pytest.mark.parametrize(
    ("cfg", "key"), [c[1:] for c in _bad_configs()], ids=[c[0] for c in _bad_configs()]
)
def test_bad_config_names_the_key(cfg: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(key)):
        spec_from_config(cfg, 3, 0)


def test_config_not_a_table() -> None:
    with pytest.raises(ConfigError, match="simulation: expected a table"):
        spec_from_config([1, 2], 3, 0)  # type: ignore[arg-type]


def test_config_defaults() -> None:
    cfg = paper_cfg()
    for key in ("substeps", "seed", "a_delta", "input_noise_std", "output_noise_std", "rho"):
        del cfg[key]
    spec = spec_from_config(cfg, 3, 0)
    assert spec.substeps == 10
    assert spec.seed == 0
    assert spec.input_phases == (0.0, 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(spec.a_delta, np.zeros(3))
    assert (spec.rho_amplitude, spec.input_noise_std, spec.jitter_std, spec.gaps) == (0, 0, 0, ())
    assert spec.num_samples == 60000
    np.testing.assert_array_equal(spec.modes[1].nominal, [-11, -6, -17, 14])
    np.testing.assert_array_equal(spec.modes[1].rho_gain, [2, 1, 3, 1])


def test_unstable_plant_raises() -> None:
    cfg = {
        "duration": 2.0,
        "sample_time": 0.001,
        "input": {"amplitudes": [1.0], "omegas": [1.0]},
        "modes": [{"name": "bad", "a0": [1000.0, 0.0], "b0": [1.0, 0.0]}],
        "schedule": [{"start": 0.0, "mode": "bad"}],
    }
    with pytest.raises(ConfigError, match="diverged"):
        simulate(spec_from_config(cfg, 1, 0))


# --------------------------------------------------------------------------- noise and seeds


def test_same_seed_same_output_and_noise_std() -> None:
    std = float(np.sqrt(0.003))
    cfg = paper_cfg(duration=20.0)
    a = simulate(spec_from_config(cfg, 3, 0))
    b = simulate(spec_from_config(cfg, 3, 0))
    columns = ["t", "u", "y", "sigma", "sigma_index", "rho", "x0", "x1", "x2"]
    assert list(a) == [*columns, "theta_a0", "theta_a1", "theta_a2", "theta_b0"]
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    c = simulate(spec_from_config({**cfg, "seed": 2}, 3, 0))
    assert not np.array_equal(a["y"], c["y"])

    # ν2: added to y only
    nu2 = a["y"] - a["x0"]
    assert abs(nu2.std() / std - 1) < 0.03
    assert abs(nu2.mean()) < 5 * std / np.sqrt(nu2.size)

    # ν1: enters the plant as b0 ν1, held over a sample. The difference D of two runs with and
    # without ν1 solves D' = A D + e_n b0 ν1, so its last component steps by ≈ h b0 ν1_k.
    quiet = simulate(spec_from_config({**cfg, "input_noise_std": 0.0}, 3, 0))
    np.testing.assert_array_equal(quiet["u"], a["u"])  # ν1 is not in the logged u
    # independent streams: the same ν2 with and without ν1 (up to rounding of y - x0)
    np.testing.assert_allclose(quiet["y"] - quiet["x0"], nu2, rtol=0, atol=1e-13)
    h = cfg["sample_time"]
    d2 = a["x2"] - quiet["x2"]
    nu1_est = np.diff(d2) / (h * a["theta_b0"][:-1])
    assert abs(nu1_est.std() / std - 1) < 0.03
    assert abs(nu1_est.mean()) < 5 * std / np.sqrt(nu1_est.size)
    # white: no correlation between neighbours
    assert abs(np.corrcoef(nu1_est[1:], nu1_est[:-1])[0, 1]) < 0.03


# --------------------------------------------------------------------------- the paper's example


def test_paper_system_stays_in_its_boxes_and_bounded() -> None:
    out = simulate(spec_from_config(paper_cfg(), 3, 0))
    assert out["t"].size == 60000
    assert np.abs(out["y"]).max() < 100
    assert np.all(np.isfinite(state(out, 3)))
    theta = np.stack([out[f"theta_{p}"] for p in ("a0", "a1", "a2", "b0")], axis=1)
    for name, box in PAPER_BOXES.items():
        rows = out["sigma"] == name
        assert rows.sum() == 30000
        inside = (theta[rows] >= box[:, 0]) & (theta[rows] <= box[:, 1])
        assert inside.all(), name
    # θ excludes aδ: mode 1 at t = 0 (ρ = 0) is exactly the nominal
    np.testing.assert_allclose(theta[0], [-5, -2, -9, 4])
    np.testing.assert_allclose(out["rho"], np.sin(0.1047 * out["t"]), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- log imperfections


def test_jitter_keeps_rows_consistent() -> None:
    h = 0.001
    cfg = paper_cfg(
        duration=3.0,
        jitter_std=0.2 * h,
        input_noise_std=0.0,
        output_noise_std=0.0,
        schedule=[{"start": 0.0, "mode": "2"}],
    )
    spec = spec_from_config(cfg, 3, 0)
    out = simulate(spec)
    t = out["t"]
    e = t - np.arange(t.size) * h
    assert t[0] == 0.0
    assert np.all(np.diff(t) > 0)
    assert np.abs(e).max() <= 0.45 * h + 1e-15
    assert abs(e[1:].std() / (0.2 * h) - 1) < 0.05
    # every column is evaluated at the logged (jittered) time
    u_ref = sum(3 * np.sin(w * t) for w in (10, 1, 0.1, 0.01))
    np.testing.assert_allclose(out["u"], u_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["rho"], np.sin(0.1047 * t), rtol=0, atol=1e-12)
    sol = solve_ivp(
        ode_rhs(spec, spec.modes[1]),
        (0.0, t[-1]),
        np.zeros(3),
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        t_eval=t,
    )
    assert max_rel(state(out, 3), sol.y) < 1e-8


def test_drops_and_gaps_remove_rows_only() -> None:
    h = 0.001
    cfg = paper_cfg(duration=5.0)
    full = simulate(spec_from_config(cfg, 3, 0))
    holey = simulate(
        spec_from_config({**cfg, "drop_fraction": 0.02, "gaps": [[1.0, 1.5], [4.9, 9.0]]}, 3, 0)
    )
    k = np.rint(holey["t"] / h).astype(np.int64)
    assert np.all(np.diff(k) > 0)
    # gap rows are gone, the plant kept running underneath: every other row is unchanged
    assert not np.any((holey["t"] >= 1.0) & (holey["t"] < 1.5))
    assert holey["t"].max() < 4.9
    for key in full:
        np.testing.assert_array_equal(holey[key], full[key][k], err_msg=key)
    in_gaps = int(np.sum((full["t"] >= 1.0) & (full["t"] < 1.5)) + np.sum(full["t"] >= 4.9))
    n_drop = round(0.02 * 5000)
    assert 5000 - in_gaps - n_drop <= holey["t"].size <= 5000 - in_gaps

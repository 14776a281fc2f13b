"""The hybrid observer (16)-(17): realization, compiled kernel, convergence, A-stability.

Oracles are independent of the product's formulas:
- β of the input-derivative realization z₁ = y, z_{k+1} = z_k' − β_k u is derived here as the
  solution of a triangular linear system and checked against the model's transfer function
  (Σ b_j s^j)/(sⁿ − Σ a_i sⁱ) at complex s;
- the observer recursion is re-implemented as a plain Python loop (np.linalg.solve per step);
- convergence uses the simulator's true θ and true state [y, y', …].
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import scipy.signal
from conftest import THREE_MODE_BOXES, paper_sim_table, settle_mask

from slpv_cli.lmi import design_decay
from slpv_cli.observer.hybrid import forward_fill_index, rmse, run_observer, u_derivatives
from slpv_cli.observer.kernels import observe
from slpv_cli.observer.realization import betas, output_derivatives
from slpv_cli.sim.simulate import simulate, spec_from_config

F64 = npt.NDArray[np.float64]

# ------------------------------------------------------------------------ independent reference


def ref_companion(a: F64) -> F64:
    n = a.size
    A = np.diag(np.ones(n - 1), 1)
    A[-1, :] = a
    return A


def ref_beta(theta: F64, n: int, m: int) -> F64:
    """β₁ … βₙ of z₁ = y, z_{k+1} = z_k' − β_k u, z' = A z + β u.

    Then y⁽ᵏ⁾ = z_{k+1} + Σ_{j=1}^{k} β_j u⁽ᵏ⁻ʲ⁾ (k < n) and
    y⁽ⁿ⁾ = Σ_i a_i z_{i+1} + βₙ u + Σ_{j<n} β_j u⁽ⁿ⁻ʲ⁾. Substituting z_{i+1} and matching the
    coefficient of u⁽ᵖ⁾ with b_p gives, for p = 0 … n−1, the linear equations
    β_{n−p} − Σ_{i=p+1}^{n−1} a_i β_{i−p} = b_p (b_p = 0 for p > m): solved here as one system.
    """
    a = theta[:n]
    b = np.zeros(n)
    b[: m + 1] = theta[n : n + m + 1]
    T = np.zeros((n, n))  # T[p, k-1] multiplies β_k
    for p in range(n):
        T[p, n - p - 1] += 1.0
        for i in range(p + 1, n):
            T[p, i - p - 1] -= a[i]
    return np.linalg.solve(T, b)


def model_tf(theta: F64, n: int, m: int, s: complex) -> complex:
    a, b = theta[:n], theta[n : n + m + 1]
    num = sum(b[j] * s**j for j in range(m + 1))
    den = s**n - sum(a[i] * s**i for i in range(n))
    return complex(num / den)


def state_tf(A: F64, beta: F64, s: complex) -> complex:
    n = A.shape[0]
    return complex(np.linalg.solve(s * np.eye(n) - A, beta.astype(complex))[0])


def ref_observe(
    theta: F64,
    gain_idx: npt.NDArray[np.integer],
    gains: F64,
    u: F64,
    ybar: F64,
    h: float,
    n: int,
    m: int,
    method: str = "trapezoid",
    blowup: float = np.inf,
) -> F64:
    """Slow per-sample observer: trapezoidal (or forward-Euler) steps of
    z' = (A(θ) − L C) z + β(θ) u + L ȳ; restart at [ȳ, 0 … 0]; NaN where gain_idx < 0."""
    N = u.size
    eye = np.eye(n)
    C = np.zeros(n)
    C[0] = 1.0
    z = np.full((N, n), np.nan)
    zk: F64 | None = None
    F_prev = g_prev = beta_prev = L_prev = None
    for k in range(N):
        if gain_idx[k] < 0:
            zk = None
            continue
        L = gains[gain_idx[k]]
        F = ref_companion(theta[k, :n]) - np.outer(L, C)
        beta = ref_beta(theta[k], n, m)
        g = beta * u[k] + L * ybar[k]
        if zk is None:
            zk = np.zeros(n)
            zk[0] = ybar[k]
        else:
            assert F_prev is not None and g_prev is not None
            if m > 0:
                # keep y^(i) = z_{i+1} + sum_j beta_j u^(i-j) continuous when beta moves (only
                # the u^(0) terms: this reference has no input derivatives)
                assert beta_prev is not None and L_prev is not None
                for i in range(1, n):
                    zk[i] += (beta_prev[i - 1] - beta[i - 1]) * u[k - 1]
                g_prev = beta * u[k - 1] + L_prev * ybar[k - 1]
            if method == "trapezoid":
                rhs = (eye + 0.5 * h * F_prev) @ zk + 0.5 * h * (g_prev + g)
                zk = np.linalg.solve(eye - 0.5 * h * F, rhs)
            else:  # forward Euler
                zk = zk + h * (F_prev @ zk + g_prev)
        z[k] = zk
        F_prev, g_prev, beta_prev, L_prev = F, g, beta, L
        if not np.all(np.abs(zk) < blowup):
            break
    return z


def place(a: F64, poles: list[complex]) -> F64:
    """L with eig(A(a) − L C) = poles (duality: place A' − C' L')."""
    n = a.size
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    res = scipy.signal.place_poles(ref_companion(a).T, C.T, np.asarray(poles))
    return np.asarray(res.gain_matrix, dtype=np.float64).T.ravel()


# poles of stable nominal systems by order
NOMINAL_POLES = {
    2: [-1.0, -2.5],
    3: [-1.0, -2.0, -3.0],
    4: [-0.8, -1.5, -2.2, -3.0],
}


def nominal_a(n: int) -> F64:
    """a with sⁿ − Σ aᵢ sⁱ = Π (s − p)."""
    c = np.poly(NOMINAL_POLES[n])  # [1, c_{n-1}, …, c_0]
    return np.asarray(-c[1:][::-1], dtype=np.float64)


# ------------------------------------------------------------------------ 2. realization


REALIZATION_CASES = [(1, 0), (2, 0), (2, 1), (3, 0), (3, 1), (3, 2), (4, 2), (4, 3), (5, 2)]
S_POINTS = [0.3 + 1.0j, -2.0 + 0.5j, 3.0j, 1.7 + 0.0j, -0.4 - 2.2j]


@pytest.mark.parametrize(("n", "m"), REALIZATION_CASES)
def test_betas_match_the_transfer_function(n: int, m: int) -> None:
    rng = np.random.default_rng(100 * n + m)
    thetas = rng.uniform(-4.0, 4.0, size=(6, n + m + 1))
    got = betas(thetas, n, m)
    assert got.shape == (6, n)
    for theta, beta in zip(thetas, got, strict=True):
        mine = ref_beta(theta, n, m)
        # my derivation reproduces the model's transfer function …
        A = ref_companion(theta[:n])
        for s in S_POINTS:
            assert state_tf(A, mine, s) == pytest.approx(model_tf(theta, n, m, s), rel=1e-10)
            # … and so does the product's β
            assert state_tf(A, beta, s) == pytest.approx(model_tf(theta, n, m, s), rel=1e-10)
        np.testing.assert_allclose(beta, mine, rtol=1e-12, atol=1e-12)
        # β_j = 0 for j < n − m (relative degree n − m)
        assert np.all(beta[: n - m - 1] == 0.0)
    # batched shapes (..., r) → (..., n)
    assert betas(thetas.reshape(2, 3, -1), n, m).shape == (2, 3, n)
    np.testing.assert_allclose(betas(thetas[2], n, m), got[2], rtol=0, atol=0)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_betas_for_m0_are_the_papers_b_hat(n: int) -> None:
    rng = np.random.default_rng(n)
    theta = rng.uniform(-5.0, 5.0, size=(4, n + 1))
    expected = np.zeros((4, n))
    expected[:, -1] = theta[:, n]
    np.testing.assert_array_equal(betas(theta, n, 0), expected)


@pytest.mark.parametrize(("n", "m"), [(2, 0), (2, 1), (3, 0), (3, 2), (4, 2), (4, 3)])
def test_output_derivatives_in_sinusoidal_steady_state(n: int, m: int) -> None:
    """For u = Re e^{iωt} and frozen θ, z = Re((iωI − A)⁻¹β e^{iωt}) and
    y⁽ᵏ⁾ = Re((iω)^k G(iω) e^{iωt}), G the model's transfer function."""
    rng = np.random.default_rng(7 * n + m)
    theta = np.concatenate([nominal_a(n), rng.uniform(0.5, 3.0, m + 1)])
    A = ref_companion(theta[:n])
    beta = ref_beta(theta, n, m)
    t = np.linspace(0.0, 6.0, 257)
    x = np.zeros((t.size, n))
    z = np.zeros((t.size, n))
    u_derivs = np.zeros((t.size, max(m, 1)))
    for w in (0.7, 2.3):
        s = 1j * w
        e = np.exp(s * t)
        zc = np.linalg.solve(s * np.eye(n) - A, beta.astype(complex))
        z += np.real(np.outer(e, zc))
        G = model_tf(theta, n, m, s)
        for k in range(n):
            x[:, k] += np.real(s**k * G * e)
        for d in range(u_derivs.shape[1]):
            u_derivs[:, d] += np.real(s**d * e)
    thetas = np.tile(theta, (t.size, 1))
    got = output_derivatives(z, thetas, u_derivs, n, m)
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-10 * np.abs(x).max())
    np.testing.assert_array_equal(got[:, 0], z[:, 0])  # y = z₁


# ------------------------------------------------------------------------ 1. kernel vs reference


def random_case(n: int, m: int, seed: int, N: int = 3000) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 0.005
    a0 = nominal_a(n)
    theta = np.empty((N, n + m + 1))
    for i in range(n):  # smooth variation ±15 % plus a little jitter
        phase = rng.uniform(0, 2 * np.pi)
        theta[:, i] = a0[i] * (1 + 0.15 * np.sin(0.9 * t + phase))
        theta[:, i] += 0.02 * rng.normal(size=N)
    for j in range(m + 1):
        theta[:, n + j] = rng.uniform(0.5, 2.0) + 0.3 * np.sin(1.3 * t + j)
    gains = np.stack(
        [
            place(a0, [p * f for p in NOMINAL_POLES[n]])
            for f in (3.0, 8.0, 20.0)  # three modes' gains
        ]
    )
    # segments: [-1 stretch], runs with switching gains, one-sample run, gaps, trailing gap
    pattern = [(-1, 7), (0, 400), (1, 350), (2, 300), (-1, 1), (1, 500), (-1, 60), (2, 1)]
    pattern += [(-1, 3), (0, 200), (2, 250)]
    idx: list[int] = []
    for g, length in pattern:
        idx += [g] * length
    rest = N - len(idx) - 20
    idx += list(rng.integers(-1, 3, size=rest // 25).repeat(25))
    idx += [-1] * (N - len(idx))
    gain_idx = np.array(idx[:N], dtype=np.int16)
    u = 2 * np.sin(3.1 * t) + np.sin(0.7 * t) + 0.1 * rng.normal(size=N)
    ybar = 1.5 * np.sin(1.1 * t + 0.3) + 0.05 * rng.normal(size=N)
    return {
        "theta": theta,
        "gain_idx": gain_idx,
        "gains": gains,
        "u": u,
        "ybar": ybar,
        "h": 0.005,
        "n": n,
        "m": m,
    }


@pytest.mark.parametrize(("n", "m"), [(3, 0), (2, 1), (4, 2)])
def test_compiled_observer_matches_slow_reference(n: int, m: int) -> None:
    case = random_case(n, m, seed=10 * n + m)
    got = observe(**case)
    ref = ref_observe(**case)
    off = case["gain_idx"] < 0
    assert off.any() and (~off).any()
    np.testing.assert_array_equal(np.isnan(got).any(axis=1), off)
    assert np.isnan(got[off]).all()
    assert np.isfinite(got[~off]).all()
    scale = np.abs(ref[~off]).max()
    err = np.abs(got[~off] - ref[~off]).max()
    assert err <= 1e-9 * scale, f"max error {err:.3g} vs scale {scale:.3g}"
    # every run restarts at [ȳ, 0 … 0]
    starts = np.flatnonzero(~off & np.concatenate([[True], off[:-1]]))
    assert starts.size >= 5  # incl. a one-sample run and runs in the random tail
    for k in starts:
        expected = np.zeros(n)
        expected[0] = case["ybar"][k]
        np.testing.assert_array_equal(got[k], expected)


def test_restart_forgets_the_past() -> None:
    """After a -1 stretch the estimate only depends on the data after it."""
    case = random_case(3, 0, seed=5)
    got = observe(**case)
    k0 = 400 + 350 + 300 + 7 + 1  # start of the run after the one-sample gap
    assert case["gain_idx"][k0 - 1] == -1 and case["gain_idx"][k0] >= 0
    tail = {
        k: (v[k0:] if isinstance(v, np.ndarray) and k != "gains" else v) for k, v in case.items()
    }
    np.testing.assert_allclose(observe(**tail), got[k0:], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------ 3. convergence, true θ


def box_bounds(box: dict[str, list[float]], n: int) -> tuple[list[float], list[float]]:
    return [box[f"a{i}"][0] for i in range(n)], [box[f"a{i}"][1] for i in range(n)]


def true_run(
    sim_table: dict[str, Any], n: int, m: int, gains: F64, start: float = 0.0
) -> tuple[dict[str, F64], Any, F64]:
    """run_observer with the true θ (always valid), the true σ from `start` on."""
    cols = simulate(spec_from_config(sim_table, n, m))
    names = [f"theta_a{i}" for i in range(n)] + [f"theta_b{j}" for j in range(m + 1)]
    theta = np.column_stack([cols[c] for c in names])
    N = theta.shape[0]
    sigma = np.where(cols["t"] >= start, cols["sigma_index"], -1).astype(np.int16)
    run = run_observer(
        theta,
        np.ones(N, dtype=bool),
        sigma,
        np.zeros(N, dtype=bool),
        cols["u"],
        cols["y"],
        float(sim_table["sample_time"]),
        gains,
        n,
        m,
    )
    truth = np.column_stack([cols[f"x{i}"] for i in range(n)])
    return cols, run, truth


def rel_rmse(x_hat: F64, truth: F64, mask: npt.NDArray[np.bool_]) -> F64:
    err = np.sqrt(np.mean((x_hat[mask] - truth[mask]) ** 2, axis=0))
    return np.asarray(err / np.sqrt(np.mean(truth[mask] ** 2, axis=0)))


@pytest.fixture(scope="module")
def paper_decay_gains(paper_doc_base: dict[str, Any]) -> F64:
    return np.stack(
        [
            np.asarray(design_decay(b["name"], *box_bounds(b, 3)).L, dtype=np.float64)
            for b in paper_doc_base["modes"]
        ]
    )


def test_converges_with_true_theta_paper_system(
    paper_doc_base: dict[str, Any], paper_decay_gains: F64
) -> None:
    # the paper's noise; aδ = 0 so that theta_* is the plant's true θ
    sim = paper_sim_table(
        paper_doc_base,
        duration=20.0,
        a_delta=[0.0, 0.0, 0.0],
        schedule=[{"start": 0.0, "mode": "1"}, {"start": 10.0, "mode": "2"}],
    )
    # start at 2 s, from [ȳ, 0, 0], far from the true [y, y', y'']
    cols, run, truth = true_run(sim, 3, 0, paper_decay_gains, start=2.0)
    t = cols["t"]
    assert run.start_index == 2000 and run.running[2000:].all() and not run.running[:2000].any()
    assert np.isnan(run.x_hat[:2000]).all()
    rel = rel_rmse(run.x_hat, truth, t >= 5.0)
    print("paper, true theta, relative RMSE 3 s after the start:", rel)
    assert rel[0] < 0.01
    assert rel[1] < 0.05 and rel[2] < 0.05
    # in fact much better than the 5 %: measured ≈ [1.5e-4, 9e-4, 1e-3]
    assert rel[1] < 0.01 and rel[2] < 0.01
    # and the error at the start ([ȳ, 0, 0] vs the truth) has decayed
    early = rel_rmse(run.x_hat, truth, (t >= 2.0) & (t < 2.5))
    print("first 0.5 s:", early)
    assert early[1] > 10 * rel[1] and early[2] > 10 * rel[2]


def test_converges_with_true_theta_n2_m1(three_mode_doc: dict[str, Any]) -> None:
    boxes: dict[str, dict[str, list[float]]] = THREE_MODE_BOXES  # type: ignore[assignment]
    gains = np.stack(
        [
            np.asarray(design_decay(name, *box_bounds(box, 2)).L, dtype=np.float64)
            for name, box in boxes.items()
        ]
    )
    sim = copy.deepcopy(three_mode_doc["simulation"])
    sim["duration"] = 20.0
    switches = [7.0, 14.0]
    sim["schedule"] = [
        {"start": 0.0, "mode": "slow"},
        {"start": switches[0], "mode": "mid"},
        {"start": switches[1], "mode": "fast"},
    ]
    cols, run, truth = true_run(sim, 2, 1, gains)
    t = cols["t"]
    # β₁ = b₁ jumps at a switch, so z₂ = y' − β₁ u jumps while ẑ is continuous: the observer
    # re-converges after each switch. Judge it outside 1.5 s after the start and the switches.
    settled = (t >= 3.0) & ~settle_mask(t, switches, 1.5)
    rel = rel_rmse(run.x_hat, truth, settled)
    print("n=2 m=1, true theta, relative RMSE (settled):", rel)
    assert rel[0] < 0.01
    assert rel[1] < 0.05
    # the switch transients do decay: the last second before the next switch is as good
    for a, b in [(6.0, 7.0), (13.0, 14.0), (19.0, 20.0)]:
        assert rel_rmse(run.x_hat, truth, (t >= a) & (t < b))[1] < 0.05


def test_large_gains_stay_bounded_where_forward_euler_diverges(
    paper_doc_base: dict[str, Any],
) -> None:
    h = 0.002
    sim = paper_sim_table(
        paper_doc_base,
        duration=8.0,
        sample_time=h,
        a_delta=[0.0, 0.0, 0.0],
        input_noise_std=0.0,
        output_noise_std=0.0,
        schedule=[{"start": 0.0, "mode": "1"}, {"start": 4.0, "mode": "2"}],
    )
    poles = [-30 + 400j, -30 - 400j, -200.0]
    gains = np.stack(
        [
            place(np.array([md[f"a{i}"][0] for i in range(3)]), poles)
            for md in paper_doc_base["simulation"]["modes"]
        ]
    )
    cols, run, truth = true_run(sim, 3, 0, gains)
    # the error dynamics along the run: |eig| in the hundreds, stable
    theta = np.column_stack([cols[f"theta_a{i}"] for i in range(3)])
    C = np.eye(3)[0]
    eigs = np.concatenate(
        [
            np.linalg.eigvals(ref_companion(theta[k]) - np.outer(gains[cols["sigma_index"][k]], C))
            for k in range(0, theta.shape[0], 200)
        ]
    )
    assert eigs.real.max() < -20
    assert np.abs(eigs).min() > 150 and np.abs(eigs).max() < 1000
    # forward Euler's stability region misses these poles: |1 + hλ| > 1
    assert np.abs(1 + h * eigs).max() > 1.1
    # product (trapezoid): bounded and accurate
    assert np.isfinite(run.x_hat).all()
    assert np.abs(run.x_hat).max() < 1.5 * np.abs(truth).max()
    rel = rel_rmse(run.x_hat, truth, cols["t"] >= 1.0)
    print("large gains, trapezoid relative RMSE after 1 s:", rel)
    assert (rel < 0.01).all()

    args: dict[str, Any] = {
        "theta": np.column_stack([theta, cols["theta_b0"]]),
        "gain_idx": cols["sigma_index"].astype(np.int16),
        "gains": gains,
        "u": cols["u"],
        "ybar": cols["y"],
        "h": h,
        "n": 3,
        "m": 0,
    }
    trap = ref_observe(**args)
    np.testing.assert_allclose(trap, run.x_hat, rtol=0, atol=1e-9 * np.abs(trap).max())
    with np.errstate(over="ignore", invalid="ignore"):
        euler = ref_observe(**args, method="euler", blowup=1e12)
    reached = np.flatnonzero(np.isfinite(euler).all(axis=1))
    assert np.abs(euler[reached[-1]]).max() >= 1e12, "forward Euler should diverge"
    print(f"forward Euler passed 1e12 at t = {cols['t'][reached[-1]]:.3f} s")


def test_place_helper_places_the_poles() -> None:
    a = nominal_a(3)
    poles = [-30 + 400j, -30 - 400j, -200.0]
    L = place(a, poles)
    got = np.sort_complex(np.linalg.eigvals(ref_companion(a) - np.outer(L, np.eye(3)[0])))
    np.testing.assert_allclose(got, np.sort_complex(np.array(poles)), rtol=1e-9)


# ------------------------------------------------------------------ blocks: the same as one pass


@pytest.mark.parametrize("m", [0, 1, 2])
@pytest.mark.parametrize("block", [1, 2, 3, 7, 64, 1000])
def test_run_observer_in_blocks_is_the_whole_log_pass(m: int, block: int) -> None:
    """x̂ block by block (state, last valid θ̂ and last mode carried; u's derivatives with a
    halo) equals, bit for bit, the observer run once over the whole log with the last valid θ̂
    and the last mode forward-filled over all of it — across invalid θ̂, undecided σ̂ and a
    gap, each straddling block edges."""
    rng = np.random.default_rng(100 * m + block)
    n, N = 3, 500
    a = np.array([-6.0, -11.0, -6.0]) + 0.3 * rng.standard_normal((N, n))
    b = np.array([2.0, 0.5, 0.1][: m + 1]) + 0.1 * rng.standard_normal((N, m + 1))
    theta = np.concatenate([a, b], axis=1)
    valid = rng.random(N) > 0.1
    valid[:20] = False  # no valid θ̂ yet
    valid[100:140] = False
    sigma = np.repeat(rng.integers(0, 2, N // 50), 50).astype(np.int16)
    sigma[:35] = -1  # before the first decision
    sigma[200:230] = -1  # undecided: the last mode's gain held
    missing = np.zeros(N, dtype=bool)
    missing[300:311] = True  # a gap: the observer restarts after it
    t = np.arange(N) * 1e-3
    u = np.sin(7.0 * t) + 0.1 * rng.standard_normal(N)
    y = np.cos(3.0 * t) + 0.1 * rng.standard_normal(N)
    gains = np.array([[30.0, 300.0, 1000.0], [20.0, 150.0, 400.0]])
    got = run_observer(theta, valid, sigma, missing, u, y, 1e-3, gains, n, m, block=block)
    # the reference: the whole-log formulation, in one call of the kernel
    last_theta = forward_fill_index(valid)
    last_mode = forward_fill_index(sigma >= 0)
    gain_idx = np.where(last_mode >= 0, sigma[np.maximum(last_mode, 0)], -1).astype(np.int16)
    gain_idx[(last_theta < 0) | missing] = -1
    want = observe(
        theta, gain_idx, gains, u, y, 1e-3, n, m,
        theta_idx=np.maximum(last_theta, 0), u_derivs=u_derivatives(u, 1e-3, m),
    )  # fmt: skip
    np.testing.assert_array_equal(got.x_hat, want)  # NaN where it does not run
    assert np.array_equal(got.running, gain_idx >= 0)
    assert got.start_index == int(np.argmax(gain_idx >= 0))
    assert np.isfinite(want[got.running]).all() and np.isnan(want[~got.running]).all()
    truth = want + 0.01 * rng.standard_normal(want.shape)
    truth[~got.running] = 0.0
    err, ref = rmse(got.x_hat, truth, got.running, block=block)
    on = got.running
    np.testing.assert_allclose(
        err, np.sqrt(np.mean((want[on] - truth[on]) ** 2, axis=0)), rtol=1e-12
    )
    np.testing.assert_allclose(ref, np.sqrt(np.mean(truth[on] ** 2, axis=0)), rtol=1e-12)

"""Is "each segment's θ within 3.0 of the true average" (issue 8) achievable at all? The
Cramér–Rao bound (CRB) of each offline segment's average θ, against slpv's refit errors. Not a
test.

    python bench/theta_crb.py [--seeds 10] [--first-seed 0] [--cases paper,jitter] [--segments]
    python bench/theta_crb.py --validate      # the Monte Carlo check of the bound

For each log of offline_accuracy.case() it runs slpv's analysis as offline_accuracy.run does and,
per offline segment [a, b) (grid samples), bounds the average θ̄ = mean_k θ(t_k) (+ aδ) given the
segment's data, u known, on the simulator's own plant (sim/simulate.py, integrated by RK4 at h,
agreeing with the simulator to 2e-12 noise-free), not slpv's filter:

    y_k = μ_k(δ, x_a) + w_k,  μ: the noise-free output of x' = A(θ(t)) x + e_n Σ_j b_j u^(j),
    θ(t) = θ_true(t) + Σ_{j≤d} δ_j τ(t)^j   (d = 0 constant, 1 linear, 2 quadratic drift; τ the
    refit's centred, scaled time), unknowns δ (r (d + 1)) and the state x_a at the start,
    w = (response to b0 ν1, ν1 white held per sample, var input_noise_std², from a zero state at
    a) + ν2 (white, var output_noise_std²).

Fisher information F = Sᵀ Σ_w⁻¹ S, S = ∂μ/∂(δ, x_a) by central differences of μ; Σ_w⁻¹ by the
Kalman filter of w's state-space model (exact ZOH discretization of ν1's path), i.e. the
innovations likelihood's mean term. CRB of θ̄ = L F⁻¹ Lᵀ with L = [mean τ⁰ … mean τ^d] ⊗ I
(x_a eliminated as a nuisance). The information in Σ_w's own dependence on θ is estimated by
Whittle's formula (noise_shape_info) and printed: it is negligible. Since a model of order d
cannot follow the true, sinusoidal drift of θ with ρ, each order's linearized bias
L F_d⁻¹ Sᵀ Σ_w⁻¹ (μ_true − μ(θ_true's LS polynomial of degree d)) is printed too, and the
failure probability P(max over segments × parameters |e| > 3.0) is given for e ~ N(0, CRB) and
e ~ N(bias, CRB), segments independent.

Caveats: the grid's non-missing samples count as observations (the jittered log's 0.2 ms stamp
jitter and its 0.5 % interpolated drops are ignored); the whole segment [a, b) is used (the
refit leaves out its switch intervals), and the state at a is unknown even at t = 0. The
linearized bias is accurate when small (the quadratic order's; `--validate` compares it with the
iterated fit) and only indicative when large (the constant and linear orders').
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy.linalg import expm

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from offline_accuracy import case, simulated, true_theta  # noqa: E402

from slpv_cli.sim.simulate import SimSpec, simulate, spec_from_config  # noqa: E402

F64 = npt.NDArray[np.float64]


def analysed(kind: str, seed: int) -> dict[str, Any]:
    """slpv's offline segments of one log (as offline_accuracy.run: the same log, config, δ and
    `analyze(..., offline=True)`), with the truth the bound needs (≈ 3 s a log)."""
    sim_ = simulated(kind, seed)
    cols, sig, cfg, a = sim_.cols, sim_.sig, sim_.cfg, sim_.a
    assert a.offline is not None
    n, names = cfg.n, cfg.names
    tt, rows, a_delta = true_theta(sim_)  # the truth on the grid, as offline_accuracy.run
    mode_names = [md.name for md in cfg.modes]
    segs = []
    for s in a.offline.segments:
        if s.theta is None:
            continue
        true = tt[s.start : s.end].mean(axis=0) + a_delta
        segs.append(
            {
                "mode": mode_names[s.mode],
                "start": int(s.start),
                "end": int(s.end),
                "theta": [float(v) for v in s.theta],
                "stderr": [float(v) for v in s.stderr] if s.stderr is not None else None,
                "true": [float(v) for v in true],
                "names": list(names),
                "x_start": [float(cols[f"x{i}"][rows[s.start]]) for i in range(n)],
            }
        )
    return {
        "kind": kind,
        "seed": seed,
        "names": list(names),
        "t0": float(sig.t[0]),
        "h": float(sig.h),
        "N": int(sig.t.size),
        "missing": np.flatnonzero(sig.missing).tolist(),
        "segments": segs,
    }


# ---------------------------------------------------------------------------------------------
# The model the bound is computed on: the simulator's true plant (slpv_cli/sim/simulate.py),
#   x' = A(θ(t)) x + e_n (Σ_j b_j(t) u^(j)(t) + b0(t) ν1),   y_k = x0(t_k) + ν2_k,
# θ(t) = nominal_σ + gain_σ ρ(t) + [aδ, 0] + Σ_j δ_j τ(t)^j, with the unknowns δ_0 … δ_d (the
# segment's average is δ_0 + Σ_j mean(τ^j) δ_j away from the truth) and x(t_start) (nuisance).
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _theta_at(base: F64, Dp: F64, tau: float, out: F64) -> None:  # pragma: no cover
    """out[c] = base[c] + Σ_j Dp[j, c] τ^j: θ at one RK4 stage (its drift polynomial at τ)."""
    for c in range(base.size):
        acc = base[c]
        tp = 1.0
        for j in range(Dp.shape[0]):
            acc += Dp[j, c] * tp
            tp *= tau
        out[c] = acc


@njit(cache=True)
def _deriv(x: F64, th: F64, uu: F64, n: int, m: int, out: F64) -> None:  # pragma: no cover
    for i in range(n - 1):
        out[i] = x[i + 1]
    acc = 0.0
    for i in range(n):
        acc += th[i] * x[i]
    for j in range(m + 1):
        acc += th[n + j] * uu[j]
    out[n - 1] = acc


@njit(cache=True)
def _outputs(
    ths: F64, us: F64, taus: F64, D: F64, X0: F64, n: int, h: float
) -> F64:  # pragma: no cover - compiled
    """x0(t_k) of the noise-free plant for P runs: run p has θ = ths[k, s] + Σ_j D[p, j] τ^j and
    starts at X0[p]. ths, us, taus: (L, 3, ·) at the RK4 stages t_k, t_k + h/2, t_k + h of the
    interval k (with interval k's mode). One classical RK4 step per sample."""
    L = ths.shape[0]
    P, r = D.shape[0], D.shape[2]
    m = us.shape[2] - 1
    Y = np.empty((L, P))
    th = np.empty(r)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xs = np.empty(n)
    for p in range(P):
        x = X0[p].copy()
        for k in range(L):
            Y[k, p] = x[0]
            # stage 1
            _theta_at(ths[k, 0], D[p], taus[k, 0], th)
            _deriv(x, th, us[k, 0], n, m, k1)
            # stages 2, 3 (midpoint)
            _theta_at(ths[k, 1], D[p], taus[k, 1], th)
            for i in range(n):
                xs[i] = x[i] + 0.5 * h * k1[i]
            _deriv(xs, th, us[k, 1], n, m, k2)
            for i in range(n):
                xs[i] = x[i] + 0.5 * h * k2[i]
            _deriv(xs, th, us[k, 1], n, m, k3)
            # stage 4
            _theta_at(ths[k, 2], D[p], taus[k, 2], th)
            for i in range(n):
                xs[i] = x[i] + h * k3[i]
            _deriv(xs, th, us[k, 2], n, m, k4)
            for i in range(n):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return Y


@njit(cache=True)
def _whiten(
    M: F64, obs: npt.NDArray[np.bool_], Phis: F64, Gams: F64, block: int, q1: float, r2: float
) -> F64:  # pragma: no cover - compiled
    """The normalized innovations e_k / √S_k of the columns of M through the Kalman filter of the
    noise w = (plant response to b0 ν1 from a zero state at the segment's start) + ν2:
    x_{k+1} = Φ_k x_k + Γ_k ν1_k, w_k = x0_k + ν2_k, var ν1 = q1, var ν2 = r2 (Φ, Γ per block of
    samples). For y = μ(θ) + w, Σ_w⁻¹ = WᵀW with W this map, so (Wμ_i)ᵀ(Wμ_j) = μ_iᵀ Σ_w⁻¹ μ_j
    (exact, the Kalman filter being the innovations form of the Cholesky factor). Unobserved
    samples (obs False) give zero rows and no update."""
    L, P = M.shape
    n = Phis.shape[1]
    E = np.zeros((L, P))
    X = np.zeros((n, P))
    Pc = np.zeros((n, n))
    for k in range(L):
        Ph = Phis[k // block]
        G = Gams[k // block]
        if obs[k]:
            S = Pc[0, 0] + r2
            rs = 1.0 / np.sqrt(S)
            K = Pc[:, 0] / S
            for p in range(P):
                e = M[k, p] - X[0, p]
                E[k, p] = e * rs
                for i in range(n):
                    X[i, p] += K[i] * e
            row = Pc[0, :].copy()
            for i in range(n):
                for j in range(n):
                    Pc[i, j] -= K[i] * row[j]
        X = Ph @ X
        Pc = Ph @ Pc @ Ph.T + q1 * np.outer(G, G)
    return E


@dataclass(frozen=True)
class Plant:
    """The simulator's truth of one log (its spec), on the sample grid t_k = t0 + k h."""

    spec: SimSpec
    t0: float
    mode_idx: npt.NDArray[np.int64]  # the true mode of the interval [t_k, t_{k+1})

    @property
    def n(self) -> int:
        return self.spec.n

    @property
    def r(self) -> int:
        return self.spec.n + self.spec.m + 1

    @staticmethod
    def of(spec: SimSpec, t0: float = 0.0) -> Plant:
        mode_of = {md.name: i for i, md in enumerate(spec.modes)}
        idx = np.empty(spec.num_samples, dtype=np.int64)
        for k, (_, name) in zip(spec.switch_samples(), spec.schedule, strict=True):
            idx[k:] = mode_of[name]
        return Plant(spec, t0, idx)

    def stages(self, a: int, b: int) -> tuple[F64, F64, F64]:
        """θ (with aδ) and u, u', … at the RK4 stages of the intervals a … b-1, and the times."""
        sp, h = self.spec, self.spec.sample_time
        t = self.t0 + (np.arange(a, b)[:, None] + np.array([0.0, 0.5, 1.0])[None, :]) * h
        nominal = np.stack([md.nominal for md in sp.modes])
        gain = np.stack([md.rho_gain for md in sp.modes])
        rho = sp.rho_amplitude * np.sin(sp.rho_omega * t + sp.rho_phase)
        mi = self.mode_idx[a:b]
        ad = np.zeros(self.r)
        ad[: self.n] = sp.a_delta
        ths = nominal[mi][:, None, :] + gain[mi][:, None, :] * rho[:, :, None] + ad
        us = np.zeros((*t.shape, sp.m + 1))
        for amp, om, ph in zip(sp.input_amplitudes, sp.input_omegas, sp.input_phases, strict=True):
            for j in range(sp.m + 1):
                us[:, :, j] += amp * om**j * np.sin(om * t + ph + j * np.pi / 2)
        return np.ascontiguousarray(ths), np.ascontiguousarray(us), t

    def noise_model(self, ths: F64, block: int) -> tuple[F64, F64]:
        """Φ = e^{A h} and Γ = ∫₀ʰ e^{Aτ} dτ e_n b0 (ν1 held over the interval: exact) per block
        of samples, at the θ of the block's middle sample."""
        n, h = self.n, self.spec.sample_time
        mids = np.arange(block // 2, ths.shape[0] + block - 1, block)
        mids = np.minimum(mids, ths.shape[0] - 1)[: (ths.shape[0] + block - 1) // block]
        Phis = np.empty((mids.size, n, n))
        Gams = np.empty((mids.size, n))
        for i, k in enumerate(mids):
            th = ths[k, 0]
            Mx = np.zeros((n + 1, n + 1))
            Mx[: n - 1, 1:n] = np.eye(n - 1)
            Mx[n - 1, :n] = th[:n]
            Mx[n - 1, n] = th[n]  # b0
            E = expm(Mx * h)
            Phis[i], Gams[i] = E[:n, :n], E[:n, n]
        return Phis, Gams


@dataclass(frozen=True)
class SegmentBound:
    cov: dict[int, F64]  # drift order d -> (r, r) CRB of the segment's average θ (with ν1)
    cov_oe: dict[int, F64]  # the same without ν1 (output noise only)
    bias: dict[int, F64]  # (r,) order d's linearized bias (the true drift it cannot follow)
    samples: int
    J: F64  # the Fisher information of (δ_0 … δ_deg, x(t_a)), with ν1
    mom: F64  # mean(τ^j) over the observed samples, j = 0 … 4
    theta_mean: F64  # (r,) the true θ averaged over the samples (with aδ)


def _tau(a: int, obs: npt.NDArray[np.bool_], t: F64, t0: float, h: float) -> tuple[F64, F64]:
    """slpv's drift time scale (refit._normal): τ = (k − centre) / half over the observed
    samples; τ at the stages (L, 3) and mean(τ^j) over the observed samples, j = 0 … 4."""
    idx = a + np.flatnonzero(obs)
    centre = float(idx.mean())
    half = max(1.0, abs(idx[0] - centre), abs(idx[-1] - centre))
    taus = ((t - t0) / h - centre) / half
    tau_obs = taus[obs, 0]
    return np.ascontiguousarray(taus), np.array([np.mean(tau_obs**j) for j in range(5)])


def sensitivities(
    plant: Plant,
    a: int,
    obs: npt.NDArray[np.bool_],
    x_start: F64,
    deg: int,
    eps: float = 1e-4,
) -> tuple[F64, F64, F64, F64, F64]:
    """∂ŷ/∂(δ_0 … δ_deg, x(t_a)) by central differences of the noise-free output, (L, q + n);
    also the stages' θ, u and τ, and mean(τ^j) (for the noise model and the average)."""
    n, r = plant.n, plant.r
    ths, us, t = plant.stages(a, a + obs.size)
    taus, mom = _tau(a, obs, t, plant.t0, plant.spec.sample_time)
    q = (deg + 1) * r
    P = q + n
    D = np.zeros((2 * P, deg + 1, r))
    X0 = np.tile(x_start, (2 * P, 1))
    for c in range(P):
        for sgn, row in ((1.0, 2 * c), (-1.0, 2 * c + 1)):
            if c < q:
                D[row, c // r, c % r] = sgn * eps
            else:
                X0[row, c - q] += sgn * eps
    Y = _outputs(ths, us, taus, D, X0, n, plant.spec.sample_time)
    S = (Y[:, 0::2] - Y[:, 1::2]) / (2 * eps)
    return np.ascontiguousarray(S), ths, us, taus, mom


def _avg_cov(J: F64, g: F64, r: int, n: int, d: int, deg: int, mom: F64) -> tuple[F64, F64]:
    """The drift-order-d model's CRB of the average (L J_d⁻¹ Lᵀ) and its linearized bias
    L J_d⁻¹ g_d (g: Sᵀ Σ⁻¹ Δμ_d, the fit's response to what the model cannot follow)."""
    q = (d + 1) * r
    idx = np.r_[np.arange(q), (deg + 1) * r + np.arange(n)]
    Jd = J[np.ix_(idx, idx)]
    sc = 1.0 / np.sqrt(np.diag(Jd))
    C = sc[:, None] * np.linalg.inv(sc[:, None] * Jd * sc[None, :]) * sc[None, :]
    Lm = np.kron(mom[None, : d + 1], np.eye(r))
    return np.asarray(Lm @ C[:q, :q] @ Lm.T), np.asarray(Lm @ (C @ g[idx])[:q])


def _poly_fit(ths: F64, taus: F64, obs: npt.NDArray[np.bool_], d: int) -> F64:
    """θ(t) replaced by its least-squares polynomial of degree d in τ over the observed samples
    (what the order-d model can represent), at every stage."""
    V = np.vander(taus[obs, 0], d + 1, increasing=True)
    coef, *_ = np.linalg.lstsq(V, ths[obs, 0], rcond=None)
    out = np.empty_like(ths)
    for st in range(3):
        out[:, st] = np.vander(taus[:, st], d + 1, increasing=True) @ coef
    return np.ascontiguousarray(out)


def segment_bound(
    plant: Plant, a: int, b: int, missing: npt.NDArray[np.bool_], x_start: F64, deg: int = 2
) -> SegmentBound:
    """The CRB of the average θ of the samples [a, b) for the drift orders 0 … deg, from the
    mean's Fisher information μ_θᵀ Σ_w⁻¹ μ_θ (Σ_w: ν1's response and ν2; see _whiten), and
    each order's linearized bias from the true drift it cannot follow."""
    sp = plant.spec
    n, r, h = plant.n, plant.r, sp.sample_time
    obs = ~missing[a:b]
    S, ths, us, taus, mom = sensitivities(plant, a, obs, x_start, deg)
    zero = np.zeros((1, deg + 1, r))
    mu = _outputs(ths, us, taus, zero, x_start[None, :], n, h)[:, 0]
    dmu = [
        mu - _outputs(_poly_fit(ths, taus, obs, d), us, taus, zero, x_start[None, :], n, h)[:, 0]
        for d in range(deg + 1)
    ]
    M = np.ascontiguousarray(np.column_stack([S, *dmu]))
    P = S.shape[1]
    block = 10
    Phis, Gams = plant.noise_model(ths, block)
    out: dict[str, dict[int, F64]] = {"cov": {}, "cov_oe": {}, "bias": {}}
    for key, q1 in (("cov", sp.input_noise_std**2), ("cov_oe", 0.0)):
        E = _whiten(M, obs, Phis, Gams, block, q1, sp.output_noise_std**2)
        J = E[:, :P].T @ E[:, :P]
        if key == "cov":
            J_nu = J
        for d in range(deg + 1):
            cov, bias = _avg_cov(J, E[:, :P].T @ E[:, P + d], r, n, d, deg, mom)
            out[key][d] = cov
            if key == "cov":
                out["bias"][d] = bias
    return SegmentBound(
        out["cov"],
        out["cov_oe"],
        out["bias"],
        int(obs.sum()),
        J_nu,
        mom,
        ths[obs, 0].mean(axis=0),
    )


def noise_shape_info(plant: Plant, theta: F64, samples: int, mom: F64, deg: int) -> F64:
    """What the bound above leaves out: the information in the noise's covariance itself
    (Σ_w depends on θ through ν1's path), ½ tr(Σ⁻¹ Σ_i Σ⁻¹ Σ_j), by Whittle's approximation
    N/(4π) ∫ ∂_i log Φ ∂_j log Φ dω at the segment's average θ (Φ: the spectrum of
    w = G_d ν1 + ν2, G_d the exact discretization). Whittle assumes the record long against the
    noise's correlation time (here ≈ 1/0.07 s for the lightly damped pair of mode 1), so on these
    segments it overstates: an upper estimate. The drift coefficients: Σ_k τ_k^(a+b) f_ij."""
    sp = plant.spec
    n, r, h = plant.n, plant.r, sp.sample_time
    w = h * np.logspace(-4, np.log10(np.pi / h), 8000)
    z = np.exp(1j * w)

    def log_spec(th: F64) -> F64:
        Mx = np.zeros((n + 1, n + 1))
        Mx[: n - 1, 1:n] = np.eye(n - 1)
        Mx[n - 1, :n] = th[:n]
        Mx[n - 1, n] = th[n]
        E = expm(Mx * h)
        Ph, G = E[:n, :n], E[:n, n]
        A = z[:, None, None] * np.eye(n)[None] - Ph[None]
        x = np.linalg.solve(A, np.broadcast_to(G.astype(complex), (w.size, n))[..., None])
        gain = np.abs(x[:, 0, 0]) ** 2
        return np.asarray(np.log(sp.input_noise_std**2 * gain + sp.output_noise_std**2))

    eps = 1e-5
    dlog = np.empty((r, w.size))
    for i in range(r):
        dt = np.zeros(r)
        dt[i] = eps * max(1.0, abs(theta[i]))
        dlog[i] = (log_spec(theta + dt) - log_spec(theta - dt)) / (2 * dt[i])
    prod = dlog[:, None, :] * dlog[None, :, :]
    f = np.sum(0.5 * (prod[..., 1:] + prod[..., :-1]) * np.diff(w), axis=-1) / (2 * np.pi)
    q = (deg + 1) * r
    F2 = np.zeros((q + n, q + n))
    for a_ in range(deg + 1):
        for b_ in range(deg + 1):
            F2[a_ * r : (a_ + 1) * r, b_ * r : (b_ + 1) * r] = samples * mom[a_ + b_] * f
    return F2


TARGET = 3.0
ORDERS = (0, 1, 2)
LABEL = {0: "const", 1: "linear", 2: "quad"}


def p_within(mean: F64, cov: F64, rng: np.random.Generator, draws: int = 20000) -> float:
    """P(max_i |e_i| ≤ TARGET) for e ~ N(mean, cov) (Monte Carlo, the parameters correlated)."""
    w, V = np.linalg.eigh(cov)
    z = rng.standard_normal((draws, w.size)) * np.sqrt(np.maximum(w, 0.0)) @ V.T + mean
    return float(np.mean(np.max(np.abs(z), axis=1) <= TARGET))


def log_rows(kind: str, seed: int, rng: np.random.Generator) -> list[dict[str, Any]]:
    """Per offline segment of one log: slpv's error, the bounds, the biases, the P(within)."""
    res = analysed(kind, seed)
    doc, sim = case(kind, seed)
    spec = spec_from_config(sim, doc["model"]["n"], doc["model"]["m"])
    plant = Plant.of(spec, res["t0"])
    missing = np.zeros(res["N"], dtype=bool)
    missing[res["missing"]] = True
    rows = []
    for sg in res["segments"]:
        b = segment_bound(plant, sg["start"], sg["end"], missing, np.array(sg["x_start"]))
        err = np.array(sg["theta"]) - np.array(sg["true"])
        row: dict[str, Any] = {
            "kind": kind,
            "seed": seed,
            "seg": sg,
            "err": err,
            "samples": b.samples,
        }
        for d in ORDERS:
            row[f"sd{d}"] = np.sqrt(np.diag(b.cov[d]))
            row[f"sd_oe{d}"] = np.sqrt(np.diag(b.cov_oe[d]))
            row[f"bias{d}"] = b.bias[d]
            row[f"p0_{d}"] = p_within(np.zeros(plant.r), b.cov[d], rng)  # efficient, unbiased
            row[f"pb_{d}"] = p_within(b.bias[d], b.cov[d], rng)  # with the order's bias
        F2 = noise_shape_info(plant, b.theta_mean, b.samples, b.mom, 2)
        g0 = np.zeros(b.J.shape[0])
        for d in ORDERS:  # with the noise covariance's own information (Whittle: an over-estimate)
            cw = _avg_cov(b.J + F2, g0, plant.r, plant.n, d, 2, b.mom)[0]
            row[f"sdw{d}"] = np.sqrt(np.diag(cw))
            row[f"pw_{d}"] = p_within(b.bias[d], cw, rng)
        rows.append(row)
    return rows


def _fail(rows: list[dict[str, Any]], key: str) -> float:
    return 1.0 - float(np.prod([r[key] for r in rows]))


def report(rows_by_log: list[list[dict[str, Any]]], names: list[str]) -> None:
    print(
        "\nPer log: slpv's worst |θ̂ − θ̄| (parameter, segment), the CRB sd of that entry per drift"
        " model of the bound (const / linear / quadratic), its z = err / sd, and the\n"
        "probability that an efficient estimator exceeds 3.0 somewhere in the log: unbiased"
        " (P0) and with the order's linearized bias from the drift it cannot follow (Pb);\n"
        "'best' picks per segment the order with the least failure probability."
    )
    hdr = (
        f"{'log':<10s} {'seg':>3s} {'slpv max':>12s} {'sd c/l/q':>17s} {'z l/q':>11s}"
        f" {'bias l/q':>12s} {'max|z|q':>7s} {'P0 c/l/q':>17s} {'Pb c/l/q':>17s} {'best':>5s}"
    )
    print(hdr)
    tot = {f"{p}{d}": 0.0 for p in ("p0_", "pb_") for d in ORDERS}
    tot["best"] = 0.0
    none = dict.fromkeys(tot, 1.0)  # P(no log fails)
    over = 0
    for rows in rows_by_log:
        errs = np.array([r["err"] for r in rows])
        si, pi = np.unravel_index(np.argmax(np.abs(errs)), errs.shape)
        w = rows[si]
        e = float(errs[si, pi])
        over += int(abs(e) > TARGET)
        sds = [float(w[f"sd{d}"][pi]) for d in ORDERS]
        zq = max(float(np.max(np.abs(r["err"] / r["sd2"]))) for r in rows)
        fails = {f"{p}{d}": _fail(rows, f"{p}{d}") for p in ("p0_", "pb_") for d in ORDERS}
        best = 1.0 - float(np.prod([max(r[f"pb_{d}"] for d in ORDERS) for r in rows]))
        for k, v in fails.items():
            tot[k] += v
            none[k] *= 1.0 - v
        tot["best"] += best
        none["best"] *= 1.0 - best
        print(
            f"{w['kind']:<7s}{w['seed']:>3d} {len(rows):>3d} {e:>+6.2f} {names[pi]:>2s} #{si:<2d}"
            f" {sds[0]:>5.2f}/{sds[1]:>4.2f}/{sds[2]:>4.2f}"
            f" {e / sds[1]:>+5.1f}/{e / sds[2]:>+4.1f}"
            f" {w['bias1'][pi]:>+5.2f}/{w['bias2'][pi]:>+5.2f} {zq:>7.1f}"
            f" {fails['p0_0']:>5.3f}/{fails['p0_1']:>5.3f}/{fails['p0_2']:>5.3f}"
            f" {fails['pb_0']:>5.3f}/{fails['pb_1']:>5.3f}/{fails['pb_2']:>5.3f} {best:>5.3f}"
        )
    nlog = len(rows_by_log)
    print(
        f"\nOver {nlog} logs: slpv exceeds 3.0 on {over}. Expected number of logs an efficient"
        " estimator exceeds 3.0 on:\n"
        f"  unbiased, θ constant / linear / quadratic over each segment:"
        f" {tot['p0_0']:.2f} / {tot['p0_1']:.2f} / {tot['p0_2']:.2f}\n"
        f"  with each order's bias from the true drift:"
        f" {tot['pb_0']:.2f} / {tot['pb_1']:.2f} / {tot['pb_2']:.2f};"
        f" the best order per segment: {tot['best']:.2f}\n"
        f"  P(every log within 3.0), unbiased const / linear / quad:"
        f" {none['p0_0']:.3f} / {none['p0_1']:.3f} / {none['p0_2']:.3f};"
        f" with bias: {none['pb_0']:.3f} / {none['pb_1']:.3f} / {none['pb_2']:.3f};"
        f" best order: {none['best']:.3f}"
    )
    allr = [r for rows in rows_by_log for r in rows]
    E = np.array([r["err"] for r in allr])
    se = np.array([r["seg"]["stderr"] or [np.nan] * len(names) for r in allr])
    red = {d: np.max([1.0 - r[f"sdw{d}"] / r[f"sd{d}"] for r in allr], axis=0) for d in ORDERS}
    fw = {d: sum(_fail(rows, f"pw_{d}") for rows in rows_by_log) for d in ORDERS}
    print(
        "\nThe noise covariance's own dependence on θ (ν1's path; Whittle's estimate, an"
        " over-estimate on segments not long against ν1's ≈ 14 s correlation time) would lower"
        " the CRB sd by at most (any segment), per parameter "
        + ", ".join(names)
        + ":\n"
        + "\n".join(
            f"  {LABEL[d]:<6s} " + " ".join(f"{100 * v:5.1f} %" for v in red[d]) for d in ORDERS
        )
        + "\n  expected logs over 3.0 with it (with bias), const / linear / quad:"
        + f" {fw[0]:.2f} / {fw[1]:.2f} / {fw[2]:.2f}"
    )
    print(f"\nPer parameter over {len(allr)} segments (sd: CRB sd with ν1; oe: without ν1):")
    print(
        f"{'par':<4s} {'err mean':>8s} {'err sd':>7s} {'rms':>6s}"
        + "".join(f" {'sd ' + LABEL[d]:>9s}" for d in ORDERS)
        + f" {'ν1 c/q':>9s} {'rms z q':>7s} {'|z q|>3':>7s} {'eff q':>6s} {'se/sd q':>7s}"
        + f" {'|bias| l':>8s} {'corr(e,b l)':>11s}"
    )
    for j, nm in enumerate(names):
        sd = {d: np.array([r[f"sd{d}"][j] for r in allr]) for d in ORDERS}
        b1 = np.array([r["bias1"][j] for r in allr])
        ej = E[:, j]
        corr = float(np.corrcoef(ej, b1)[0, 1])
        print(
            f"{nm:<4s} {ej.mean():>+8.3f} {ej.std():>7.3f} {np.sqrt(np.mean(ej**2)):>6.3f}"
            + "".join(f" {np.median(sd[d]):>9.3f}" for d in ORDERS)
            + f" {np.median(sd[0] / np.array([r['sd_oe0'][j] for r in allr])):>4.2f}"
            + f"/{np.median(sd[2] / np.array([r['sd_oe2'][j] for r in allr])):>4.2f}"
            + f" {np.sqrt(np.mean((ej / sd[2]) ** 2)):>7.2f}"
            + f" {np.mean(np.abs(ej / sd[2]) > 3):>7.2f}"
            + f" {np.mean(sd[2] ** 2) / np.mean(ej**2):>6.2f}"
            + f" {np.median(se[:, j] / sd[2]):>7.2f}"
            + f" {np.median(np.abs(b1)):>8.3f} {corr:>+11.2f}"
        )
    print(
        "(sd columns: medians over segments; ν1 c/q: median sd / sd without ν1, const / quad;"
        " rms z q = √mean((err/sd_quad)²); |z q|>3: fraction of segments; eff q ="
        " mean(sd_quad²)/mean(err²), 1 = efficient; se/sd q: median slpv stderr / sd_quad;"
        " |bias| l: median linear-model bias; corr: slpv's error vs that bias)"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--cases", default="paper,jitter")
    ap.add_argument("--validate", action="store_true", help="only the Monte Carlo validation")
    ap.add_argument("--segments", action="store_true", help="also print every segment")
    args = ap.parse_args()
    if args.validate:
        validate()
        return
    rng = np.random.default_rng(0)
    logs = []
    names: list[str] = []
    for kind in args.cases.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            rows = log_rows(kind, seed, rng)
            names = rows[0]["seg"]["names"]
            logs.append(rows)
            if args.segments:
                for i, r in enumerate(rows):
                    sg = r["seg"]
                    print(
                        f"{kind} {seed} #{i} mode {sg['mode']} [{sg['start']}, {sg['end']})"
                        f" err {np.round(r['err'], 2)} sd c {np.round(r['sd0'], 2)}"
                        f" l {np.round(r['sd1'], 2)} q {np.round(r['sd2'], 2)}"
                        f" bias l {np.round(r['bias1'], 2)} q {np.round(r['bias2'], 2)}",
                        flush=True,
                    )
    report(logs, names)


def _ml_fit(
    plant: Plant,
    a: int,
    y: F64,
    x_start: F64,
    deg: int,
    q1: float,
    iters: int = 4,
    base_order: int | None = None,
) -> F64:
    """The Gauss–Newton minimizer of Σ e_k² / S_k (the innovations of y − μ(δ, x_a) through the
    true noise model): the ML estimate of the order-deg model with the noise covariance known,
    θ(t) = θ_base(t) + Σ_j δ_j τ^j with θ_base the truth, or (`base_order`) the truth's
    least-squares polynomial of that degree (a model that cannot follow the true drift).
    Returns the estimated segment average's offset from the truth, L δ̂."""
    sp = plant.spec
    n, r, h = plant.n, plant.r, sp.sample_time
    obs = np.ones(y.size, dtype=bool)
    ths, us, t = plant.stages(a, a + y.size)
    taus, mom = _tau(a, obs, t, plant.t0, h)
    if base_order is not None:
        ths = _poly_fit(ths, taus, obs, base_order)
    Phis, Gams = plant.noise_model(ths, 10)
    q = (deg + 1) * r
    D = np.zeros((deg + 1, r))
    x0 = x_start.copy()
    eps = 1e-4
    for _ in range(iters):
        base = np.zeros((2 * (q + n) + 1, deg + 1, r)) + D
        X0 = np.tile(x0, (2 * (q + n) + 1, 1))
        for c in range(q + n):
            for sgn, row in ((1.0, 2 * c), (-1.0, 2 * c + 1)):
                if c < q:
                    base[row, c // r, c % r] += sgn * eps
                else:
                    X0[row, c - q] += sgn * eps
        Y = _outputs(ths, us, taus, base, X0, n, h)
        S = (Y[:, 0 : 2 * (q + n) : 2] - Y[:, 1 : 2 * (q + n) : 2]) / (2 * eps)
        M = np.ascontiguousarray(np.column_stack([S, y - Y[:, -1]]))
        E = _whiten(M, obs, Phis, Gams, 10, q1, sp.output_noise_std**2)
        step, *_ = np.linalg.lstsq(E[:, :-1], E[:, -1], rcond=None)
        D = D + step[:q].reshape(deg + 1, r)
        x0 = x0 + step[q:]
    return np.asarray(np.kron(mom[None, : deg + 1], np.eye(r)) @ D.ravel())


def validate(reps: int = 60) -> None:
    """Monte Carlo check of the bound: an 8 s segment ([4, 12) s, mode 1, θ drifting with ρ) of
    the paper's system, simulated by slpv's simulator with new noise `reps` times; the sd of
    the ML estimate (_ml_fit) of the average θ against the CRB, per drift order 0 and 1, with
    output noise only (the exact ML) and with both noises (ML of the mean, Σ known). The four
    parameters' errors are strongly correlated, so the sd ratios move together; the
    Mahalanobis mean(eᵀ C⁻¹ e) / r is ≈ 1 ± √(2 / (r reps)) for an efficient estimator."""
    _, sim0 = case("paper", 0)
    a, b = 4000, 12000
    print(f"Monte Carlo validation: paper system, samples [{a}, {b}), {reps} noise realizations")
    pars = ("a0", "a1", "a2", "b0")
    print(
        f"{'noise':<8s} {'order':<6s} "
        + " ".join(f"{'sd/CRB ' + p:>10s}" for p in pars)
        + f" {'Mahal.':>6s}  CRB sd; MC sd; MC mean"
    )
    for label, s1 in (("ν2 only", 0.0), ("ν1 + ν2", float(sim0["input_noise_std"]))):
        sim = {**sim0, "duration": b / 1000, "schedule": [{"start": 0.0, "mode": "1"}]}
        sim["input_noise_std"] = s1
        base = spec_from_config({**sim, "seed": 0}, 3, 0)
        plant = Plant.of(base)
        quiet = {**sim, "input_noise_std": 0.0, "output_noise_std": 0.0}
        clean = simulate(spec_from_config(quiet, 3, 0))
        x_start = np.array([clean[f"x{i}"][a] for i in range(3)])
        bound = segment_bound(plant, a, b, np.zeros(base.num_samples, dtype=bool), x_start, deg=1)
        est: dict[int, list[F64]] = {0: [], 1: []}
        for rep in range(reps):
            cols = simulate(spec_from_config({**sim, "seed": 700 + rep}, 3, 0))
            for d in (0, 1):
                est[d].append(_ml_fit(plant, a, cols["y"][a:b], x_start, d, s1**2))
        for d in (0, 1):
            arr = np.array(est[d])
            crb = np.sqrt(np.diag(bound.cov[d]))
            sd = arr.std(axis=0, ddof=1)
            mahal = float(np.mean(np.sum(arr @ np.linalg.inv(bound.cov[d]) * arr, axis=1))) / 4
            print(
                f"{label:<8s} {LABEL[d]:<6s} "
                + " ".join(f"{v:>10.2f}" for v in sd / crb)
                + f" {mahal:>6.2f}  {np.round(crb, 4)}; {np.round(sd, 4)};"
                + f" {np.round(arr.mean(0), 4)}"
            )
    print(
        f"(sd/CRB ≈ 1 ± {1 / np.sqrt(2 * (reps - 1)):.2f}, Mahal. ≈ 1 ± "
        f"{np.sqrt(2 / (4 * reps)):.2f} for an efficient unbiased estimator)"
    )
    check_bias()


def check_bias() -> None:
    """The linearized bias of a drift order that cannot follow the true drift, against the
    iterated (nonlinear) fit of that model to the noise-free output, on the paper log's (seed 0)
    third and fourth true dwells."""
    _doc, sim = case("paper", 0)
    spec = spec_from_config(sim, 3, 0)
    plant = Plant.of(spec)
    ks = [*spec.switch_samples(), spec.num_samples]
    clean = simulate(spec_from_config({**sim, "input_noise_std": 0.0}, 3, 0))
    print("\nLinearized bias vs the iterated noise-free fit (paper seed 0, true dwells):")
    for seg in (2, 3):
        a, b = ks[seg], ks[seg + 1]
        x_start = np.array([clean[f"x{i}"][a] for i in range(3)])
        bound = segment_bound(plant, a, b, np.zeros(spec.num_samples, dtype=bool), x_start)
        ths, us, _t = plant.stages(a, b)
        zero = np.zeros((1, 1, plant.r))
        y = _outputs(ths, us, np.zeros((b - a, 3)), zero, x_start[None, :], 3, spec.sample_time)
        for d in ORDERS:
            fit = _ml_fit(plant, a, y[:, 0], x_start, d, spec.input_noise_std**2, 8, d)
            print(
                f"  [{a}, {b}) {LABEL[d]:<6s} linearized {np.round(bound.bias[d], 3)}"
                f"  iterated {np.round(fit, 3)}"
            )


if __name__ == "__main__":
    main()

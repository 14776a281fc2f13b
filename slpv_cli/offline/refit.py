"""θ per segment: eq. (5) fitted by least squares on all the samples between two located
switches, with the filter's free responses (freeresp.py) anchored at the start of every gap-free
piece of the segment, so neither the previous mode nor a gap leaks into θ; optionally with a
linear or quadratic drift of θ over the segment, and plain or bias-compensated.

The nuisance coefficients are eliminated piece by piece (Schur complement), so the normal
matrix of θ is r × r whatever the segment's length. Standard errors: σ̂² κ (Ψᵀ P Ψ)⁻¹, with κ the
residuals' long-run variance factor (the residuals are filtered noise, not white).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.offline import lapack
from slpv_cli.offline.locate import long_run_factor

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SegmentFit:
    theta: F64  # (r,) the segment's average θ
    stderr: F64  # (r,)
    samples: int
    slope: F64 | None = None  # (r,) dθ/dt per sample at the centre, with a trend
    centre: float | None = None  # the centre sample of the trend's time scale
    half: float = 1.0  # the trend's time scale, samples
    coef: F64 | None = None  # (order + 1, r): θ(k) = Σ_j coef[j] ((k - centre) / half)^j
    cov: F64 | None = None  # (r, r) the covariance of `theta` (stderr² on its diagonal)
    normal: F64 | None = None  # ((order + 1) r, (order + 1) r) the normal matrix of `coef`

    def at(self, k: F64) -> F64:
        """θ at the samples k (the fitted drift; the constant θ without one), (len(k), r)."""
        if self.coef is None or self.centre is None:
            return np.broadcast_to(self.theta, (np.size(k), self.theta.size)).copy()
        tau = (np.asarray(k, dtype=np.float64) - self.centre) / self.half
        powers = tau[:, None] ** np.arange(self.coef.shape[0])[None, :]
        return np.asarray(powers @ self.coef, dtype=np.float64)


@dataclass
class _Normal:
    """The normal equations of a segment with the free responses eliminated piece by piece."""

    N_th: F64
    rhs: F64
    parts: list[tuple[F64, F64, F64]]
    idx: F64
    centre: float
    half: float
    deg: int
    r: int
    p: int
    tau_sums: F64  # Σ τ^j over the samples, j = 0 … 2 deg (τ the centred, scaled time)
    cols: npt.NDArray[np.intp] | None = None  # a lower order's columns of `parts` (`_lower`)

    def pieces(self) -> list[tuple[F64, F64, F64]]:
        """`parts` at this order: their X and G⁻¹C restricted to its columns (made only for
        the residuals, i.e. for the fit whose standard errors are wanted)."""
        if self.cols is None:
            return self.parts
        return [(X[:, self.cols], gl, G[:, self.cols]) for X, gl, G in self.parts]


def _normal(Z: F64, g: F64, spans: list[tuple[int, int]], deg: int) -> _Normal | None:
    r = Z.shape[1] - 1
    p = g.shape[1]
    total = sum(b - a for a, b in spans)
    q = (deg + 1) * r
    if total < 4 * (q + p):
        return None
    idx = np.concatenate([np.arange(a, b, dtype=np.float64) for a, b in spans])
    centre = float(idx.mean())
    # the farthest sample from the centre is the spans' first or last (no |idx − c| array)
    held = [(a, b) for a, b in spans if b > a]
    first, last = float(min(a for a, _ in held)), float(max(b for _, b in held) - 1)
    half = max(1.0, abs(first - centre), abs(last - centre))
    tau_all = (idx - centre) / half
    tau_sums = _power_sums(tau_all, 2 * deg)
    N_th = np.zeros((q, q))
    rhs = np.zeros(q)
    parts = []
    for a, b in spans:  # loop over pieces of a segment, not samples
        if deg > 0:  # [Ψ τ⁰, Ψ τ¹, …, Y]
            X = np.empty((b - a, q + 1))
            _drift_columns(*_columns(Z, a, b), a, centre, half, deg, X)
        else:
            X = Z[a:b]
        k = min(b - a, g.shape[0])  # the free responses have decayed beyond g's length
        gl = g[:k]
        Ggg = gl.T @ gl
        C = gl.T @ X[:k]  # (p, q+1)
        S = X.T @ X
        try:
            Ginv_C = lapack.solve(Ggg + 1e-12 * np.trace(Ggg) * np.eye(p), C)
        except np.linalg.LinAlgError:
            return None
        red = S - C.T @ Ginv_C  # the Gram with the free responses projected out
        N_th += red[:q, :q]
        rhs += red[:q, q]
        parts.append((X, gl, Ginv_C))
    return _Normal(N_th, rhs, parts, idx, centre, half, deg, r, p, tau_sums)


def _power_sums(tau: F64, top: int) -> F64:
    """Σ τ^j for j = 0 … top. Up to j = 2 as numpy's τ**j makes them (a count, τ itself, its
    square); beyond, by repeated products (τ**3 goes through pow(), ≈ 20× slower)."""
    sums = np.empty(top + 1)
    sums[0] = float(tau.size)
    power = tau
    for j in range(1, top + 1):
        power = np.square(tau) if j == 2 else tau if j == 1 else power * tau
        sums[j] = float(power.sum())
    return sums


@njit(cache=True, nogil=True)
def _drift_columns(
    psi: F64, Y: F64, a: int, centre: float, half: float, deg: int, X: F64
) -> None:  # pragma: no cover - compiled
    """X = [Ψ τ⁰, Ψ τ¹, …, Ψ τ^deg, Y] for the rows a, a + 1, … (τ = (k − centre) / half), row
    by row in one pass: the same operations per element as the column-block products they
    replace (so the same bits), without their strided passes over X."""
    r = psi.shape[1]
    for i in range(psi.shape[0]):
        tau = (float(a + i) - centre) / half
        for c in range(r):
            X[i, c] = psi[i, c]
        for j in range(1, deg + 1):
            for c in range(r):
                X[i, j * r + c] = X[i, (j - 1) * r + c] * tau
        X[i, (deg + 1) * r] = Y[i]


def _columns(Z: F64, a: int, b: int) -> tuple[F64, F64]:
    """Ψ and Y of rows [a, b) of Z = [Ψ, Y] (an array, or a `stacked.Stacked` view)."""
    if hasattr(Z, "columns"):
        cols: tuple[F64, F64] = Z.columns(a, b)
        return cols
    return Z[a:b, :-1], Z[a:b, -1]


def _solve(
    ne: _Normal,
    noise: tuple[F64, F64] | None,
    max_lag: int,
    kappa: float | None,
    stderr: bool = True,
) -> tuple[SegmentFit, float] | None:
    """The fit from the normal equations (bias-compensated with `noise`), and the residuals'
    long-run variance factor κ (computed unless given). Without `stderr` only θ is made (its
    standard errors NaN): the residuals and κ are not computed."""
    deg, r, p = ne.deg, ne.r, ne.p
    q = (deg + 1) * r
    N_th, rhs = ne.N_th.copy(), ne.rhs.copy()
    w = ne.tau_sums  # Σ τ^j
    if noise is not None:  # bias compensation (ident/noise.py): the noise's share of the Gram
        S_pp, s_py = noise
        for i in range(deg + 1):  # N_th's blocks (i, j) -= Σ τ^(i+j) Σ_ΨΨ (as np.block did)
            for j in range(deg + 1):
                N_th[i * r : (i + 1) * r, j * r : (j + 1) * r] -= w[i + j] * S_pp
        rhs -= np.concatenate([w[i] * s_py for i in range(deg + 1)])
    try:
        coef = lapack.solve(N_th, rhs)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(coef)):
        return None
    mom = w[: deg + 1] / w[0]  # mean τ^j
    C = np.asarray(coef.reshape(deg + 1, r), dtype=np.float64)
    if not stderr:
        return _fit(ne, C, mom, np.full(r, np.nan), int(ne.idx.size), None, N_th), 1.0
    try:
        cov = np.linalg.inv(N_th)  # only for the standard errors
    except np.linalg.LinAlgError:
        return None
    res = []
    for X, gl, Ginv_C in ne.pieces():
        c_free = Ginv_C[:, q] - Ginv_C[:, :q] @ coef
        e_part = X[:, q] - X[:, :q] @ coef
        e_part[: gl.shape[0]] -= gl @ c_free
        res.append(e_part)
    e = np.concatenate(res)
    dof = max(1, e.size - q - p * len(ne.parts))
    var = float(e @ e) / dof
    if kappa is None:
        kappa = long_run_factor(e, max_lag)
    # the segment's average θ = Σ_j mean(τ^j) coef_j (τ centred: the linear term averages out)
    Lmat = np.kron(mom[None, :], np.eye(r))  # (r, q): the average = Lmat @ coef
    avg_cov = Lmat @ cov @ Lmat.T
    se = np.sqrt(np.maximum(np.diag(avg_cov), 0.0) * var * kappa)
    return _fit(ne, C, mom, se, int(e.size), avg_cov * (var * kappa), N_th), kappa


def _fit(
    ne: _Normal,
    C: F64,
    mom: F64,
    se: F64,
    samples: int,
    cov: F64 | None = None,
    normal: F64 | None = None,
) -> SegmentFit:
    deg = ne.deg
    return SegmentFit(
        theta=mom @ C,
        stderr=se,
        samples=samples,
        slope=C[1] / ne.half if deg > 0 else None,
        centre=ne.centre if deg > 0 else None,
        half=ne.half,
        coef=C if deg > 0 else None,
        cov=cov,
        normal=normal,
    )


def _lower(ne: _Normal, deg: int) -> _Normal:
    """The normal equations of drift order `deg` ≤ ne.deg: θ's columns are ordered by the
    power of τ, and projecting out the free responses acts column by column, so they are the
    leading blocks of the higher order's (no second pass over the samples; its pieces' columns
    are taken only when residuals are wanted)."""
    if deg == ne.deg:
        return ne
    r = ne.r
    q, q_full = (deg + 1) * r, (ne.deg + 1) * r
    cols = np.r_[np.arange(q), q_full]
    return _Normal(
        ne.N_th[:q, :q].copy(),
        ne.rhs[:q].copy(),
        ne.parts,
        ne.idx,
        ne.centre,
        ne.half,
        deg,
        r,
        ne.p,
        ne.tau_sums,
        cols if ne.cols is None else ne.cols[cols],
    )


def refit_variants(
    Z: F64,
    g: F64,
    spans: list[tuple[int, int]],
    max_lag: int,
    orders: int | list[int],
    noises: list[tuple[F64, F64] | None],
    stderr: bool = True,
) -> list[SegmentFit]:
    """θ over the gap-free spans [a, b) of a segment (Z = [Ψ, Y]), one fit per drift order of
    `orders` and entry of `noises`: None for plain least squares, (Σ_ΨΨ, Σ_ΨY) for the
    bias-compensated one (ident/noise.py). Empty, or short of a fit, when the spans hold too
    few samples or do not excite every regressor. The normal equations are built once, at the
    highest order (lower orders are their leading blocks); per order κ comes from the first
    fit's residuals (the residual series differ only by the small change of θ). Without
    `stderr`, θ only (the standard errors NaN).

    With order 1, θ(t) = θ̄ + θ' (t - t̄) (t̄ the mean time of the samples used): the
    parameters of an LPV system drift with ρ along a segment, and a constant θ fitted to a
    drifting one can land far outside the range it drifted over (measured: a2 off by 8 on a 20 s
    segment of the paper's system, noise-free); θ̄ is then the segment's average θ. Order 2
    adds a quadratic term (a segment over a good part of ρ's period); 0 is a constant θ."""
    return [fit for fit, _, _ in _variants(Z, g, spans, max_lag, orders, noises, stderr)]


def refit_chosen(
    Z: F64,
    g: F64,
    spans: list[tuple[int, int]],
    max_lag: int,
    orders: list[int],
    noises: list[tuple[F64, F64] | None],
    choose: Callable[[list[SegmentFit]], int],
    stderr: bool = True,
) -> SegmentFit | None:
    """The fit of `refit_variants` that `choose` picks (given them all, θ only), with its
    standard errors (κ from its own residuals) unless not `stderr`: one pass over the samples
    for the normal equations, one for the chosen fit's residuals."""
    cands = _variants(Z, g, spans, max_lag, orders, noises, False)
    if not cands:
        return None
    fit, ne, noise = cands[choose([c[0] for c in cands])]
    if not stderr:
        return fit
    out = _solve(ne, noise, max_lag, None, True)
    return fit if out is None else out[0]


def _variants(
    Z: F64,
    g: F64,
    spans: list[tuple[int, int]],
    max_lag: int,
    orders: int | list[int],
    noises: list[tuple[F64, F64] | None],
    stderr: bool,
) -> list[tuple[SegmentFit, _Normal, tuple[F64, F64] | None]]:
    wanted = [orders] if isinstance(orders, int) else list(orders)
    ne: _Normal | None = None
    for top in sorted(set(wanted), reverse=True):  # too few samples for a high order: lower
        ne = _normal(Z, g, spans, top)
        if ne is not None:
            break
    if ne is None:
        return []
    out: list[tuple[SegmentFit, _Normal, tuple[F64, F64] | None]] = []
    for order in (o for o in wanted if o <= ne.deg):  # a few drift orders
        sub = _lower(ne, order)
        kappa: float | None = None
        for noise in noises:  # plain, bias-compensated
            got = _solve(sub, noise, max_lag, kappa, stderr)
            if got is not None:
                out.append((got[0], sub, noise))
                kappa = got[1]
    return out

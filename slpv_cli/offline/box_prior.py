"""A segment's θ within its mode's box: the posterior of θ given its least-squares estimate.

The method assumes θ(ρ(t)) ∈ Ωσ for every t while mode σ is active (Definition 1, eq. (3)), so a
segment's average θ lies in Ωσ as well. The per-segment least squares (refit.py) gives θ̂ with
covariance Σ; along the directions the segment excites poorly Σ is wide (on the paper's system
a0 and a2 err together, correlation ≈ 0.98) and θ̂ may land far outside Ωσ. With θ uniform on
Ωσ a priori and θ̂ ~ N(θ, Σ), the posterior is N(θ̂, Σ) truncated to the box; its mean is the
segment's θ and its standard deviations the standard errors. Where the box leaves θ̂ free (deep
inside, every face ≥ 6 marginal standard errors away: less than 1e-8 of N(θ̂, Σ) outside) the
posterior is taken as θ̂ and Σ.

The mean has no closed form for a correlated Σ; it is computed by importance sampling over a
fixed set of pseudo-random points (so the same inputs give the same bits), in rounds. The pilot
draws around the most likely point of the box (the Σ⁻¹-projection of θ̂, `box_projection`)
from a mixture of N(·, sΣ) over four scales s; a main round draws three quarters of its points
from a normal fitted to the round before (widened) and a quarter from N(·, Σ) at the same
point, which keeps every weight bounded on the box; it is repeated (at most thrice) while its
effective sample size is small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.offline.estimate import OfflineSegment
from slpv_cli.offline.in_box import box_projection
from slpv_cli.offline.threads import ordered_map

F64 = npt.NDArray[np.float64]

PILOT_POINTS = 2**12  # importance samples of the pilot round
MAIN_POINTS = 2**14  # and of each main round
MAIN_ROUNDS = 3  # at most, until the effective sample size reaches TARGET_ESS
TARGET_ESS = 1000.0
SEED = 20141  # the points' seed: fixed, so results are reproducible
SCALES = np.array([1.0, 1 / 4, 1 / 16, 1 / 64])  # the first proposal's mixture of sΣ
FAR = 6.0  # every face this many marginal standard errors from θ̂: the posterior is N(θ̂, Σ)
# a warning when θ_ls lies farther than OUTSIDE_BOX standard errors from its box and beyond a
# parameter's interval by more than in_box.OUTSIDE_WIDTH of its width. On correct boxes at the
# paper's noise (356 segments of 30 simulated logs) the distance reached 7.5, the standard errors
# being ≈ 2× too small there (README); on precise data it is large whenever θ is a little out:
# the paper's ε term takes its θ up to 0.2 outside the boxes (5–10 % of their widths)
OUTSIDE_BOX = 10.0


@dataclass(frozen=True)
class BoxPosterior:
    mean: F64  # (r,) the posterior mean: the segment's θ
    sd: F64  # (r,) the posterior standard deviations: its standard errors
    distance: float  # the Mahalanobis distance ‖θ̂ − Ωσ‖_Σ⁻¹ (0: θ̂ inside the box)
    ess: float  # the effective sample size of the estimate


@lru_cache(maxsize=16)
def _normals(r: int, points: int) -> F64:
    """Standard normal points in r dimensions from a fixed seed, in antithetic pairs (z, −z)
    within every quarter of the set (the quarters are used apart): the same points in every
    process. (scipy's scrambled Sobol points were about twice as precise, but scipy.stats and
    scipy.optimize cost ≈ 70 MB and 1.2 s of import; an additive-recurrence sequence
    correlated its first two coordinates.)"""
    rng = np.random.default_rng(SEED + r)
    quarter = points // 4
    halves = [rng.standard_normal((quarter // 2, r)) for _ in range(4)]
    return np.concatenate([np.concatenate([h, -h]) for h in halves])


@lru_cache(maxsize=16)
def _mixture(r: int) -> tuple[F64, F64]:
    """The first round's whitened points (a quarter at each scale of SCALES) and the log of
    their mixture density, up to a constant."""
    scale = np.repeat(np.sqrt(SCALES), PILOT_POINTS // SCALES.size)
    z = _normals(r, PILOT_POINTS) * scale[:, None]
    return z, _log_mixture(z, SCALES)


@njit(cache=True, nogil=True)
def _log_mixture(z: F64, scales: F64) -> F64:  # pragma: no cover - compiled
    """log Σ_s N(z; 0, s I) − log len(scales) per point, without the (2π)^(r/2) that every
    density here shares."""
    P, r = z.shape
    k = scales.size
    out = np.empty(P)
    terms = np.empty(k)
    inv = 1.0 / scales
    base = -0.5 * r * np.log(scales) - np.log(k)
    for i in range(P):
        q2 = 0.0
        for c in range(r):
            q2 += z[i, c] * z[i, c]
        top = -np.inf
        for j in range(k):
            terms[j] = -0.5 * q2 * inv[j] + base[j]
            top = max(top, terms[j])
        acc = 0.0
        for j in range(k):
            acc += np.exp(terms[j] - top)
        out[i] = top + np.log(acc)
    return out


@njit(cache=True, nogil=True)
def _moments(
    centre: F64, L: F64, d: F64, z: F64, log_q: F64, lo: F64, hi: F64
) -> tuple[float, F64, F64, float]:  # pragma: no cover - compiled
    """Over the points x = centre + L z inside [lo, hi], with weights N(x; θ̂, Σ) / q(x)
    (whitened: exp(−|z − d|²/2 − log q), scaled so the largest is 1): Σw, Σw x, Σw x xᵀ and
    Σw². Σw = 0 when no point is inside."""
    P, r = z.shape
    lw = np.full(P, -np.inf)
    x = np.empty((P, r))
    top = -np.inf
    for i in range(P):
        ok = True
        for a in range(r):
            v = centre[a]
            for b in range(a + 1):  # L is lower triangular
                v += L[a, b] * z[i, b]
            x[i, a] = v
            if v < lo[a] or v > hi[a]:
                ok = False
        if ok:
            e = 0.0
            for a in range(r):
                e += (z[i, a] - d[a]) ** 2
            lw[i] = -0.5 * e - log_q[i]
            top = max(top, lw[i])
    W = 0.0
    W2 = 0.0
    s1 = np.zeros(r)
    s2 = np.zeros((r, r))
    if top == -np.inf:
        return W, s1, s2, W2
    for i in range(P):
        if lw[i] == -np.inf:
            continue
        w = np.exp(lw[i] - top)
        W += w
        W2 += w * w
        for a in range(r):
            s1[a] += w * x[i, a]
            for b in range(r):
                s2[a, b] += w * x[i, a] * x[i, b]
    return W, s1, s2, W2


@njit(cache=True, nogil=True)
def _main_proposal(
    n: F64, fitted: int, Ls: F64, mu: F64
) -> tuple[F64, F64]:  # pragma: no cover - compiled
    """A main round's whitened points — mu + Ls n for the first `fitted` of the normals n, n
    itself for the rest — and the log density of the mixture ¾ N(mu, Ls Lsᵀ) + ¼ N(0, I) at
    each (without the (2π)^(r/2) every density here shares)."""
    P, r = n.shape
    z = np.empty((P, r))
    log_q = np.empty(P)
    log_det = 0.0
    for a in range(r):
        log_det += np.log(Ls[a, a])
    w = np.empty(r)
    for i in range(P):
        if i < fitted:
            for a in range(r):
                v = mu[a]
                for b in range(a + 1):  # Ls is lower triangular
                    v += Ls[a, b] * n[i, b]
                z[i, a] = v
        else:
            for a in range(r):
                z[i, a] = n[i, a]
        q_wide = 0.0
        q_fit = 0.0
        for a in range(r):  # w = Ls⁻¹ (z − mu), forward substitution
            v = z[i, a] - mu[a]
            for b in range(a):
                v -= Ls[a, b] * w[b]
            w[a] = v / Ls[a, a]
            q_fit += w[a] * w[a]
            q_wide += z[i, a] * z[i, a]
        f = -0.5 * q_fit - log_det + np.log(0.75)
        g = -0.5 * q_wide + np.log(0.25)
        top = max(f, g)
        log_q[i] = top + np.log(np.exp(f - top) + np.exp(g - top))
    return z, log_q


def box_posterior(theta: F64, cov: F64, lo: F64, hi: F64) -> BoxPosterior | None:
    """The mean and standard deviations of N(θ̂ = `theta`, Σ = `cov`) truncated to the box
    [lo, hi] (see the module docstring); None when Σ is not positive definite or no sample
    fell in the box."""
    theta = np.asarray(theta, dtype=np.float64)
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    r = theta.size
    try:
        L: F64 = np.asarray(np.linalg.cholesky(0.5 * (cov + cov.T)), dtype=np.float64)
    except np.linalg.LinAlgError:
        return None
    sd0 = np.sqrt(np.diag(cov))
    if np.all((theta - lo >= FAR * sd0) & (hi - theta >= FAR * sd0)):  # the box is no news
        return BoxPosterior(theta.copy(), sd0, 0.0, math.inf)
    Linv = np.linalg.inv(L)  # whitening: z = L⁻¹ (x − centre)
    if np.all((theta >= lo) & (theta <= hi)):
        centre = theta.copy()
    else:  # the most likely point of the box: min (x − θ̂)ᵀ Σ⁻¹ (x − θ̂) over lo ≤ x ≤ hi
        centre = box_projection(theta, Linv.T @ Linv, lo, hi)
    d = Linv @ (theta - centre)
    z1, log_q1 = _mixture(r)  # the pilot round
    W, s1, s2, W2 = _moments(centre, L, d, z1, log_q1, lo, hi)
    if W <= 0.0:
        return None
    # the main rounds: most points from a normal fitted to the round before (widened), a
    # quarter from N(centre, Σ), whose ratio to the posterior is bounded on the box (there
    # (x − centre)ᵀ Σ⁻¹ (θ̂ − centre) ≤ 0, centre being θ̂'s projection); again, fitted to this
    # one, while the effective sample size is small (θ̂ far outside a corner of the box)
    n2 = _normals(r, MAIN_POINTS)
    fitted = MAIN_POINTS - MAIN_POINTS // 4
    best: tuple[float, float, F64, F64, float] | None = None
    for _ in range(MAIN_ROUNDS):  # a few rounds, each over all its points at once
        m = s1 / W
        C = s2 / W - np.outer(m, m)
        S = 2.0 * (Linv @ C @ Linv.T) + 1e-4 * np.eye(r)  # whitened
        Ls = np.linalg.cholesky(0.5 * (S + S.T))
        mu = Linv @ (m - centre)
        z2, log_q = _main_proposal(n2, fitted, Ls, mu)
        got = _moments(centre, L, d, z2, log_q, lo, hi)
        if got[0] <= 0.0:
            break
        W, s1, s2, W2 = got
        ess = W * W / W2
        if best is None or ess > best[0]:
            best = (ess, W, s1, s2, W2)
        if ess >= TARGET_ESS:
            break
    if best is not None:
        ess, W, s1, s2, W2 = best
    else:
        ess = W * W / W2
    mean = s1 / W
    var = np.diag(s2) / W - mean * mean
    sd = np.sqrt(np.maximum(var, 0.0))
    return BoxPosterior(mean, sd, float(np.sqrt(d @ d)), float(ess))


def segments_in_boxes(
    segments: list[OfflineSegment], lo: F64, hi: F64, posterior: bool = True
) -> list[OfflineSegment]:
    """Each refitted segment with its least-squares θ kept as `theta_ls` / `stderr_ls`, its
    distance from its mode's box Ωσ = [lo[σ], hi[σ]] (lo, hi: (q, r)), and, if `posterior`,
    θ and the standard errors replaced by the posterior's within the box. A segment whose
    covariance is not positive definite keeps its least-squares θ. The segments go to the
    offline estimate's thread pool (pure tasks, results in order: the same bits)."""

    def one(seg: OfflineSegment) -> OfflineSegment:  # one segment (a pure task)
        if seg.theta is None or seg.cov is None:
            return seg
        got = box_posterior(seg.theta, seg.cov, lo[seg.mode], hi[seg.mode])
        if got is None:
            return replace(seg, theta_ls=seg.theta, stderr_ls=seg.stderr)
        theta, stderr = (got.mean, got.sd) if posterior else (seg.theta, seg.stderr)
        return replace(
            seg,
            theta=theta,
            stderr=stderr,
            theta_ls=seg.theta,
            stderr_ls=seg.stderr,
            box_distance=got.distance,
        )

    return list(ordered_map(one, segments))  # segments, not samples

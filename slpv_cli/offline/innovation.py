"""Locating a switch by the likelihood of y itself: each mode's model with process noise, the
state carried across the switch (a two-filter split).

The equation error of eq. (5) sees the output noise through the filter with gain ≈ 1/λp
(eq. 9), and an output-error fit from free initial states both forgets that the plant's state
is continuous at a switch and lets the actuator noise b0 ν1 (and the parameters' drift with ρ)
accumulate over its horizon. Here each mode j is the realization z' = A(θ_j) z + β(θ_j) u + w,
y = z₁ + v (observer/realization.py, method.md §6), discretized with the first-order hold,
w white of intensity q along z_n (the actuator noise and the model's error), v white of the
variance the log's y shows (ident/noise.py). For a split at sample τ (σ = old before, new from
τ on) the likelihood of y over the span factors as

    p(y_{<τ} | old) · ∫ p(x_τ | y_{<τ}, old) p(y_{≥τ} | x_τ, new) dx_τ,

the first two from a Kalman filter run forward with the old model, the last from a backward
information filter with the new one (L_k(x) = exp(−½xᵀΛ_k x + η_kᵀx − γ_k)); the Gaussian
integral joins them. Both passes run once over the span and give every candidate τ at once.
The interval is the likelihood-ratio one: the τ within χ²₁(0.95)/2 of the maximum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from slpv_cli.offline import lapack
from slpv_cli.offline.kalman import kernels
from slpv_cli.offline.locate import CHI2_1_95

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class ModeModel:
    """x_{k+1} = F x_k + G0 u_k + G1 u_{k+1} + w_k, w_k ~ N(0, q·Qd); y_k = x_k[0] + v_k, with
    the matrices of block blk[k] for the transition k → k+1 (θ drifting along the span)."""

    F: F64  # (B, n, n)
    G0: F64  # (B, n)
    G1: F64  # (B, n)
    Qd: F64  # (B, n, n), the process noise's discrete covariance for q = 1
    blk: npt.NDArray[np.int64]  # (M,) block of each sample's transition
    scale: F64  # a rough prior spread of each state (for the forward pass's first sample)
    beta: F64  # (B, n) the realization's β per block (the state's offset from y, y', …)
    LQ: F64  # (B, n, n) lower Cholesky factors of Qd


def expm_batch(M: F64) -> F64:
    """e^M for a stack of small matrices (B, k, k): scaling and squaring with an 18-term Taylor
    series (relative error ≈ 1e-16 once ‖M‖₁ ≤ 1/2), each matrix scaled by its own norm,
    compiled (SciPy's expm costs ≈ 10 ms per 6 × 6 call on a busy machine; the models here
    need hundreds)."""
    M = np.ascontiguousarray(M, dtype=np.float64)
    out = np.empty_like(M)
    _expm_taylor(M, out)
    return out


@njit(cache=True, nogil=True)
def _expm_taylor(M: F64, out: F64) -> None:  # pragma: no cover - compiled
    B, k, _ = M.shape
    X = np.empty((k, k))
    term = np.empty((k, k))
    nxt = np.empty((k, k))
    E = np.empty((k, k))
    for b in range(B):
        s = _squarings(M[b])
        scale = 1.0 / 2.0**s
        for i in range(k):
            for j in range(k):
                X[i, j] = M[b, i, j] * scale
                term[i, j] = X[i, j]
                E[i, j] = X[i, j] + (1.0 if i == j else 0.0)
        for d in range(2, 19):  # the series' terms
            _matmul(term, X, nxt)
            for i in range(k):
                for j in range(k):
                    term[i, j] = nxt[i, j] / d
                    E[i, j] += term[i, j]
        for _ in range(s):  # squaring
            _matmul(E, E, nxt)
            E[:, :] = nxt
        out[b] = E


@njit(cache=True, nogil=True)
def _matmul(A: F64, B: F64, out: F64) -> None:  # pragma: no cover - compiled
    """out = A B for small square matrices, out not aliasing A or B."""
    k = A.shape[0]
    for i in range(k):
        for j in range(k):
            acc = 0.0
            for l_ in range(k):
                acc += A[i, l_] * B[l_, j]
            out[i, j] = acc


@njit(cache=True, nogil=True)
def _discretize(
    A: F64, beta: F64, h: float, F: F64, gam1: F64, gam2: F64, Qd: F64
) -> bool:  # pragma: no cover - compiled
    """Per block: the first-order hold's e^{H h} (svf.first_order_hold: F, Γ1, Γ2) and Van
    Loan's e^{V h} for Qd, by the scaled Taylor series of `_expm_taylor` (each matrix scaled
    by its own norm). False when a result is not finite."""
    B, n, _ = A.shape
    k1, k2 = n + 2, 2 * n
    H = np.zeros((1, k1, k1))
    V = np.zeros((1, k2, k2))
    EH = np.empty((1, k1, k1))
    EV = np.empty((1, k2, k2))
    for b in range(B):
        H[:] = 0.0
        V[:] = 0.0
        for i in range(n):
            for j in range(n):
                H[0, i, j] = A[b, i, j] * h
                V[0, i, j] = -A[b, i, j] * h
                V[0, n + i, n + j] = A[b, j, i] * h
            H[0, i, n] = beta[b, i] * h
        H[0, n, n + 1] = 1.0
        V[0, n - 1, 2 * n - 1] = h
        _expm_taylor(H, EH)
        _expm_taylor(V, EV)
        for i in range(n):
            for j in range(n):
                F[b, i, j] = EH[0, i, j]
            gam1[b, i] = EH[0, i, n]
            gam2[b, i] = EH[0, i, n + 1]
        for i in range(n):  # Qd = E22ᵀ E12, symmetrized
            for j in range(n):
                acc = 0.0
                for l_ in range(n):
                    acc += EV[0, n + l_, n + i] * EV[0, l_, n + j]
                Qd[b, i, j] = acc
        for i in range(n):
            for j in range(i + 1, n):
                v = 0.5 * (Qd[b, i, j] + Qd[b, j, i])
                Qd[b, i, j] = v
                Qd[b, j, i] = v
    return bool(np.all(np.isfinite(F)) and np.all(np.isfinite(Qd)))


@njit(cache=True, nogil=True)
def _squarings(M: F64) -> int:  # pragma: no cover - compiled
    """s with ‖M‖₁ / 2^s ≤ 1/2 (the Taylor series' range)."""
    k = M.shape[0]
    norm = 0.0
    for j in range(k):
        col = 0.0
        for i in range(k):
            col += abs(M[i, j])
        norm = max(norm, col)
    s = 0
    while norm > 0.5:
        norm *= 0.5
        s += 1
    return s


def mode_model(
    theta: F64, n: int, m: int, h: float, blk: npt.NDArray[np.int64]
) -> ModeModel | None:
    """The discretized realization of θ per block (theta: (B, r), or (r,) for one block; blk:
    the block of every sample); None when it is not finite. The first-order hold of u as in
    svf.first_order_hold; Qd = ∫₀ʰ e^{As} e_n e_nᵀ e^{Aᵀs} ds by Van Loan's block exponential."""
    th = np.ascontiguousarray(np.atleast_2d(np.asarray(theta, dtype=np.float64)))
    B = th.shape[0]
    A = np.empty((B, n, n))
    beta = np.empty((B, n))
    F = np.empty((B, n, n))
    G0 = np.empty((B, n))
    G1 = np.empty((B, n))
    Qd = np.empty((B, n, n))
    jittered = np.empty((B, n, n))
    if not _realize(th, n, m, h, A, beta, F, G0, G1, Qd, jittered):
        return None
    rho = max(1.0, float(np.max(np.abs(lapack.eigvals(A)))))  # A is finite here
    if isinstance(blk, np.ndarray) and blk.dtype == np.int64:  # np.clip's values, faster
        blk = np.ascontiguousarray(np.minimum(np.maximum(blk, 0), B - 1))
    else:
        blk = np.ascontiguousarray(np.clip(blk, 0, B - 1), dtype=np.int64)
    try:  # Qd is positive definite but spans h … h^(2n-1): a relative jitter keeps it so
        LQ: F64 = lapack.cholesky(jittered)
    except np.linalg.LinAlgError:
        return None
    return ModeModel(F, G0, G1, Qd, blk, rho ** np.arange(n, dtype=np.float64), beta, LQ)


@njit(cache=True, nogil=True)
def _realize(
    th: F64,
    n: int,
    m: int,
    h: float,
    A: F64,
    beta: F64,
    F: F64,
    G0: F64,
    G1: F64,
    Qd: F64,
    jittered: F64,
) -> bool:  # pragma: no cover - compiled
    """mode_model's arrays in one compiled pass (the same operations as the numpy steps they
    replace, so the same bits): the companion A and the realization's β per block
    (observer/realization.py), their first-order hold (F, G0 = Γ1 − Γ2, G1 = Γ2) and Qd
    (`_discretize`), and Qd + 1e-15 max|Qd| I for its Cholesky factor. False when not
    finite."""
    B = th.shape[0]
    for b in range(B):
        for i in range(n):
            for j in range(n):
                A[b, i, j] = 1.0 if j == i + 1 else 0.0
        for j in range(n):
            A[b, n - 1, j] = th[b, j]
        full = np.zeros(n + 1)  # full[k] = β_k, index 0 unused
        for p in range(n - 1, -1, -1):  # β_{n-p} = b_p + Σ_{i>p} a_i β_{i-p}
            acc = th[b, n + p] if p <= m else 0.0
            for i in range(p + 1, n):
                acc += th[b, i] * full[i - p]
            full[n - p] = acc
        for k in range(n):
            beta[b, k] = full[k + 1]
    gam1 = np.empty((B, n))
    if not _discretize(A, beta, h, F, gam1, G1, Qd):
        return False
    big = 0.0
    for b in range(B):
        for i in range(n):
            G0[b, i] = gam1[b, i] - G1[b, i]
            for j in range(n):
                big = max(big, abs(Qd[b, i, j]))
    c = 1e-15 * big
    for b in range(B):
        for i in range(n):
            for j in range(n):
                jittered[b, i, j] = Qd[b, i, j] + (c if i == j else 0.0)
    return True


def y_spread(y: F64, ok: B8) -> float:
    """The standard deviation of y's valid samples (1 without any): the forward pass's prior
    scale, computed once by callers that filter the same span with several models."""
    return float(np.std(y[ok])) if ok.any() else 1.0


def _prior(spread: float, R: float, model: ModeModel) -> F64:
    """The forward pass's prior covariance of the first state: wide (100 × y's spread, scaled
    per derivative by the model's fastest pole), so the first samples decide it."""
    sy = max(spread, math.sqrt(R), 1e-9)
    return np.diag((100.0 * sy * model.scale) ** 2)


def _state_offsets(old: ModeModel, new: ModeModel, u: F64, h: float, lo: int, hi: int) -> F64:
    """z_new − z_old at every split τ in [lo, hi]: the plant's y, y', …, y⁽ⁿ⁻¹⁾ are continuous
    across a switch, and y⁽ᵏ⁾ = z_{k+1} + Σ_{j=1}^{k} β_j u⁽ᵏ⁻ʲ⁾ (realization.py), so with input
    derivatives in the model (m > 0) the realization's state jumps by Σ_j (β_j^old − β_j^new)
    u⁽ᵏ⁻ʲ⁾(τ). u's derivatives by central differences."""
    n = old.beta.shape[1]
    K = hi - lo + 1
    out = np.zeros((K, n))
    taus = np.arange(lo, hi + 1)
    d_beta = old.beta[old.blk[taus]] - new.beta[new.blk[taus]]  # (K, n)
    if not np.any(d_beta):
        return out
    derivs = [u]
    for _ in range(n - 2):  # orders of u, at most n - 2
        derivs.append(np.gradient(derivs[-1], h))
    for k in range(1, n):  # the state's components
        for j in range(1, k + 1):
            out[:, k] += d_beta[:, j - 1] * derivs[k - j][taus]
    return out


def split_loglik(
    y: F64,
    u: F64,
    ok: B8,
    old: ModeModel,
    new: ModeModel,
    q_old: float,
    q_new: float,
    R: float,
    lo: int,
    hi: int,
    h: float,
    spread: float | None = None,
    offsets: F64 | None = None,
) -> F64:
    """log p(y | old before τ, new from τ) for every τ in [lo, hi] (span-local samples; y, u,
    ok cover the span, u finite everywhere). `spread` (y_spread) and `offsets`
    (_state_offsets) when the caller has them already (the same span at several q)."""
    K = hi - lo + 1
    n = old.F.shape[1]
    ll = np.empty(K)
    a = np.empty((K, n))
    A = np.empty((K, n, n))
    P0 = _prior(y_spread(y, ok) if spread is None else spread, R, old)
    passes = kernels(n)
    passes.forward(
        old.F, old.G0, old.G1, q_old * old.Qd, old.blk, R, y, u, ok, P0, lo, hi, ll, a, A
    )
    Lam = np.empty((K, n, n))
    eta = np.empty((K, n))
    gam = np.empty(K)
    if not passes.backward(
        new.F,
        new.G0,
        new.G1,
        math.sqrt(q_new) * new.LQ,
        new.blk,
        R,
        y,
        u,
        ok,
        lo,
        hi,
        Lam,
        eta,
        gam,
    ):
        return np.full(K, -np.inf)
    out = np.empty(K)
    a += _state_offsets(old, new, u, h, lo, hi) if offsets is None else offsets
    passes.join(ll, a, A, Lam, eta, gam, out)
    return out


def span_loglik(
    y: F64, u: F64, ok: B8, model: ModeModel, q: float, R: float, spread: float | None = None
) -> float:
    """log p(y_1 … y_{M-1} | y_0, one mode) by the Kalman filter (the model's fit to a span);
    `spread`: y_spread(y, ok), when the caller has it already."""
    M = y.size
    n = model.F.shape[1]
    ll = np.empty(1)  # only the end is kept
    a = np.empty((1, n))
    A = np.empty((1, n, n))
    P0 = _prior(y_spread(y, ok) if spread is None else spread, R, model)
    Q = q * model.Qd
    kernels(n).forward(
        model.F, model.G0, model.G1, Q, model.blk, R, y, u, ok, P0, M - 1, M - 1, ll, a, A
    )
    # log p(y_0): the filter starts at y_0 (zero innovation), variance P0[0, 0] + R
    first = -0.5 * (LOG_2PI + math.log(P0[0, 0] + R)) if ok[0] else 0.0
    return float(ll[0] - first)


def held_input(u: F64) -> F64:
    """u with every non-finite sample replaced by the last finite one (the first by the next)."""
    uu = np.asarray(u, dtype=np.float64).copy()
    bad = ~np.isfinite(uu)
    if bad.any() and not bad.all():
        idx = np.where(~bad, np.arange(uu.size), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(~bad))
        uu = uu[idx]
        uu[:first] = uu[first]
    return uu


@dataclass(frozen=True)
class InnovationFit:
    index: int  # span-local τ
    lo: int  # likelihood-ratio interval, span-local, inclusive
    hi: int
    q: float
    loglik: float


Q_GRID = tuple(10.0**k for k in range(-5, 2))  # the process noise intensities tried
POSTERIOR_MEDIAN = True  # the split reported: the posterior median (False: the argmax)


def locate_by_innovations(
    y: F64,
    u: F64,
    ok: B8,
    old: ModeModel,
    new: ModeModel,
    R: float,
    lo: int,
    hi: int,
    h: float,
    q_grid: tuple[float, ...] = Q_GRID,
    q_start: float | None = None,
    kappa: float = 1.0,
    median: bool = False,
) -> InnovationFit | None:
    """The split τ in [lo, hi] of the span (y, u, ok) of greatest likelihood (with `median`:
    the posterior median, `posterior_median`), the process
    noise's intensity q chosen by the same likelihood over `q_grid` (one q for both modes):
    every level of it, or with `q_start` a climb from the level nearest it to the neighbour
    that does better until none does (the likelihood is unimodal in log q on the logs
    measured; 3–4 levels instead of the grid's 7). The interval: the splits whose
    log-likelihood is within κ χ²₁(0.95)/2 of the best (κ: ident.noise.noise_kappa, 1 for
    white noise)."""
    if hi < lo or R <= 0:
        return None
    uu = held_input(u)
    if not np.all(np.isfinite(uu)):
        return None
    okk = ok & np.isfinite(y)
    yy = np.where(okk, y, 0.0)
    seen: dict[int, tuple[float, F64] | None] = {}
    spread = y_spread(yy, okk)  # the same at every level
    offsets = _state_offsets(old, new, uu, h, lo, hi)

    def level(j: int) -> float:  # the split's best log-likelihood at q_grid[j], cached
        if j not in seen:
            qj = q_grid[j]
            ll = split_loglik(yy, uu, okk, old, new, qj, qj, R, lo, hi, h, spread, offsets)
            seen[j] = (float(np.max(ll)), ll) if np.all(np.isfinite(ll)) else None
        got = seen[j]
        return -math.inf if got is None else got[0]

    if q_start is None:
        for j in range(len(q_grid)):  # a few process-noise levels, not a loop over samples
            level(j)
    else:
        j = int(np.argmin(np.abs(np.log(np.asarray(q_grid)) - math.log(q_start))))
        while True:  # at most the grid's length of steps
            here = level(j)
            nbrs = [k for k in (j - 1, j + 1) if 0 <= k < len(q_grid)]
            step = max(nbrs, key=level, default=j)
            if level(step) <= here:
                break
            j = step
    found = [(v[0], q_grid[j], v[1]) for j, v in seen.items() if v is not None]
    if not found:
        return None
    top, q, ll = max(found, key=lambda x: x[0])
    k = int(np.argmax(ll))
    inside = ll >= top - 0.5 * CHI2_1_95 * kappa
    out_l = np.flatnonzero(~inside[:k])
    out_r = np.flatnonzero(~inside[k:])
    a = int(out_l[-1]) + 1 if out_l.size else 0
    b = k + int(out_r[0]) - 1 if out_r.size else ll.size - 1
    if median and POSTERIOR_MEDIAN:
        k = posterior_median(ll, top, kappa)
        a, b = min(a, k), max(b, k)
    return InnovationFit(lo + k, lo + a, lo + b, q, top)


def posterior_median(ll: F64, top: float, kappa: float) -> int:
    """The median split under the splits' likelihood tempered by κ (the interval's), a uniform
    prior over them: the split of least expected absolute error (the argmax is erratic where
    the likelihood is flat or has two peaks)."""
    w = np.exp((ll - top) / kappa)
    c = np.cumsum(w)
    return int(min(np.searchsorted(c, 0.5 * c[-1]), ll.size - 1))

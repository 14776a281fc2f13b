"""Independent checks of LMI solutions, numpy only (no solver).

A solver's status is a claim; a gain is accepted only when these eigenvalue computations confirm it
(method.md §7). They are also used to show that a *given* gain (the paper's) cannot satisfy
LMI (24), by the bounded-real-lemma argument of method.md §7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from slpv_cli.lmi.vertices import FloatArray, output_matrix

__all__ = [
    "Check",
    "FixedGainAssessment",
    "assess_fixed_gain",
    "closed_loop",
    "closed_loop_max_real",
    "decay_blocks",
    "delta_a_limit",
    "describe_attempt",
    "paper_blocks",
    "resolvent_peak_lower_bound",
    "verify_decay",
    "verify_paper",
]


@dataclass(frozen=True)
class Check:
    """Outcome of an independent check.

    Attributes
    ----------
    ok
        True when every condition holds.
    margin
        The measured numbers (eigenvalues), always filled when they could be computed.
    failures
        Human-readable reasons, empty when ``ok``.
    """

    ok: bool
    margin: dict[str, float] = field(default_factory=dict)
    failures: tuple[str, ...] = ()

    def summary(self) -> str:
        """One line: ``"passed"`` or the failed conditions."""
        return "passed" if self.ok else "; ".join(self.failures)


def describe_attempt(solver: str, status: str, check: Check | None) -> str:
    """``"<solver>: <raw status>"`` plus the check's verdict when there was a point to check."""
    text = f"{solver}: {status}"
    if check is None:
        return text
    if check.ok:
        return f"{text}, verified"
    return f"{text}, rejected by the independent check: {check.summary()}"


def _column(L: npt.ArrayLike, n: int) -> FloatArray:
    gain = np.asarray(L, dtype=np.float64).reshape(-1, 1)
    if gain.shape != (n, 1):
        raise ValueError(f"L must have {n} entries, got {gain.size}")
    return gain


def _output(C: FloatArray | None, n: int) -> FloatArray:
    out = output_matrix(n) if C is None else np.asarray(C, dtype=np.float64).reshape(1, -1)
    if out.shape != (1, n):
        raise ValueError(f"C must be 1 x {n}, got shape {out.shape}")
    return out


def closed_loop(verts: FloatArray, L: npt.ArrayLike, C: FloatArray | None = None) -> FloatArray:
    """``A_i - L C`` for every vertex, shape (k, n, n): the error dynamics of eq. (21)."""
    n = verts.shape[-1]
    return verts - (_column(L, n) @ _output(C, n))[None, :, :]


def closed_loop_max_real(verts: FloatArray, L: npt.ArrayLike, C: FloatArray | None = None) -> float:
    """``max_i max Re eig(A_i - L C)`` over the vertices."""
    return float(np.max(np.linalg.eigvals(closed_loop(verts, L, C)).real))


def _sym_max_eig(blocks: FloatArray) -> FloatArray:
    sym = 0.5 * (blocks + np.swapaxes(blocks, -1, -2))
    return np.asarray(np.linalg.eigvalsh(sym)[..., -1], dtype=np.float64)


def paper_blocks(
    verts: FloatArray,
    P: FloatArray,
    L: npt.ArrayLike,
    Q: FloatArray,
    varpi: float,
    delta_a: float,
    C: FloatArray | None = None,
) -> FloatArray:
    """The matrices of LMI (24), one per vertex, shape (k, 2n, 2n), with ``M = P L``.

    ``[[-(ϖ/6) I, P], [P, Ξ_i]]``, ``Ξ_i = P A_i - M C + A_iᵀ P - Cᵀ Mᵀ + ϖ δA² I + Q``.
    """
    n = verts.shape[-1]
    eye = np.eye(n)
    X = P[None, :, :] @ closed_loop(verts, L, C)
    Xi = X + np.swapaxes(X, -1, -2) + (varpi * delta_a**2) * eye + Q
    k = verts.shape[0]
    top = np.concatenate(
        [np.broadcast_to(-(varpi / 6.0) * eye, (k, n, n)), np.broadcast_to(P, (k, n, n))], axis=2
    )
    bottom = np.concatenate([np.broadcast_to(P, (k, n, n)), Xi], axis=2)
    return np.concatenate([top, bottom], axis=1)


def decay_blocks(
    verts: FloatArray,
    P: FloatArray,
    L: npt.ArrayLike,
    alpha: float,
    C: FloatArray | None = None,
) -> FloatArray:
    """``P(A_i - LC) + (A_i - LC)ᵀP + 2αP`` for every vertex, shape (k, n, n)."""
    X = P[None, :, :] @ closed_loop(verts, L, C)
    return X + np.swapaxes(X, -1, -2) + 2.0 * alpha * P[None, :, :]


def _asymmetry(X: FloatArray) -> float:
    scale = max(1.0, float(np.max(np.abs(X))))
    return float(np.max(np.abs(X - X.T))) / scale


def verify_paper(
    verts: FloatArray,
    P: FloatArray,
    L: npt.ArrayLike,
    Q: FloatArray,
    varpi: float,
    delta_a: float,
    *,
    C: FloatArray | None = None,
    tol: float = 0.0,
) -> Check:
    """Check a solution of LMI (24) by eigenvalues, independently of the solver.

    Conditions: every block of (24) (with ``M = P L`` recomputed from the gain that will be used)
    has ``λmax <= tol``; ``λmin(P) > 0``; ``λmin(Q) > 0``; ``ϖ > 0``; and, as a consequence one
    can see directly, ``A_i - L C`` is Hurwitz at every vertex. Together with the Schur complement
    these give eq. (18) with ``-Q ≺ 0`` on the right-hand side.

    Margins (keys): ``lmi_max_eig`` (the worst block's largest eigenvalue), ``P_min_eig``,
    ``P_max_eig``, ``Q_min_eig``, ``gamma_v = λmin(Q)/λmax(P)`` (the rate of ``V̇ <= -γ_v V + β*``
    in the proof of Theorem 2, eqs. (22)-(23)), ``varpi``, ``closed_loop_max_real``.
    """
    P = np.asarray(P, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    arrays_finite = bool(np.all(np.isfinite(P)) and np.all(np.isfinite(Q)))
    gain = np.asarray(L, dtype=np.float64)
    if not (arrays_finite and np.all(np.isfinite(gain)) and math.isfinite(varpi)):
        return Check(False, {}, ("non-finite entries in P, L, Q or varpi",))
    failures: list[str] = []
    for label, X in (("P", P), ("Q", Q)):
        if _asymmetry(X) > 1e-12:
            failures.append(f"{label} is not symmetric (relative asymmetry {_asymmetry(X):.1e})")
    lmi_max = float(np.max(_sym_max_eig(paper_blocks(verts, P, gain, Q, varpi, delta_a, C))))
    eig_p = np.linalg.eigvalsh(P)
    p_min, p_max = float(eig_p[0]), float(eig_p[-1])
    q_min = float(np.linalg.eigvalsh(Q)[0])
    cl_max = closed_loop_max_real(verts, gain, C)
    margin = {
        "lmi_max_eig": lmi_max,
        "P_min_eig": p_min,
        "P_max_eig": p_max,
        "Q_min_eig": q_min,
        "gamma_v": q_min / p_max if p_max > 0.0 else -math.inf,
        "varpi": float(varpi),
        "closed_loop_max_real": cl_max,
    }
    if not lmi_max <= tol:
        failures.append(f"LMI (24) violated: largest block eigenvalue {lmi_max:.3e} > {tol:g}")
    if not p_min > 0.0:
        failures.append(f"P is not positive definite (min eigenvalue {p_min:.3e})")
    if not q_min > 0.0:
        failures.append(f"Q is not positive definite (min eigenvalue {q_min:.3e})")
    if not varpi > 0.0:
        failures.append(f"varpi = {varpi:.3e} is not positive")
    if not cl_max < 0.0:
        failures.append(f"A_i - L C is not Hurwitz at every vertex (max Re eig {cl_max:.3e})")
    return Check(not failures, margin, tuple(failures))


def verify_decay(
    verts: FloatArray,
    P: FloatArray,
    L: npt.ArrayLike,
    alpha: float,
    *,
    C: FloatArray | None = None,
    delta_a: float = 0.0,
    tol: float = 0.0,
) -> Check:
    """Check a decay-rate design, independently of the solver.

    Conditions: ``λmax(P(A_i - LC) + (A_i - LC)ᵀP + 2αP) <= tol`` at every vertex (so
    ``V = eᵀPe`` decays at least like ``e^{-2αt}`` for every convex combination of the vertices,
    even time-varying); ``λmin(P) > 0``; and ``Re eig(A_i - LC) <= -α`` (up to eigenvalue round-off
    ``1e-9·max(1, ‖A_i - LC‖)``) at every vertex.

    Margins (keys): ``lyapunov_max_eig``, ``P_min_eig``, ``P_max_eig``, ``closed_loop_max_real``,
    ``decay_rate`` (α), and ``robust_decay_bound = α - cond(P)·δA``: a lower bound of the decay
    rate of ``V`` under any additional ``ΔA(t)`` with ``‖ΔA‖₂ <= δA`` (negative: no guarantee).
    """
    P = np.asarray(P, dtype=np.float64)
    gain = np.asarray(L, dtype=np.float64)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(gain)) and math.isfinite(alpha)):
        return Check(False, {}, ("non-finite entries in P, L or alpha",))
    failures: list[str] = []
    if _asymmetry(P) > 1e-12:
        failures.append(f"P is not symmetric (relative asymmetry {_asymmetry(P):.1e})")
    lyap_max = float(np.max(_sym_max_eig(decay_blocks(verts, P, gain, alpha, C))))
    eig_p = np.linalg.eigvalsh(P)
    p_min, p_max = float(eig_p[0]), float(eig_p[-1])
    acl = closed_loop(verts, gain, C)
    cl_max = float(np.max(np.linalg.eigvals(acl).real))
    eig_tol = 1e-9 * max(1.0, float(np.max(np.linalg.norm(acl, ord=2, axis=(1, 2)))))
    robust = alpha - (p_max / p_min) * delta_a if p_min > 0.0 else -math.inf
    margin = {
        "lyapunov_max_eig": lyap_max,
        "P_min_eig": p_min,
        "P_max_eig": p_max,
        "closed_loop_max_real": cl_max,
        "decay_rate": float(alpha),
        "robust_decay_bound": float(robust),
    }
    if not lyap_max <= tol:
        failures.append(f"decay LMI violated: largest eigenvalue {lyap_max:.3e} > {tol:g}")
    if not p_min > 0.0:
        failures.append(f"P is not positive definite (min eigenvalue {p_min:.3e})")
    if not cl_max <= -alpha + eig_tol:
        failures.append(
            f"closed-loop eigenvalue real part {cl_max:.6g} exceeds -alpha = {-alpha:.6g}"
        )
    if not cl_max < 0.0:
        failures.append(f"A_i - L C is not Hurwitz at every vertex (max Re eig {cl_max:.3e})")
    return Check(not failures, margin, tuple(failures))


def resolvent_peak_lower_bound(A: FloatArray, omegas: npt.ArrayLike | None = None) -> float:
    """``max_ω σmax((jωI - A)⁻¹)`` over a frequency grid: a lower bound of ``‖(sI - A)⁻¹‖∞``.

    Every grid value is attained, so the result never exceeds the H∞ norm (up to round-off); the
    default grid is 4000 log-spaced points in [1e-4, 1e5] rad/s plus 0 and the moduli and
    imaginary parts of the eigenvalues of ``A``.
    """
    A = np.asarray(A, dtype=np.float64)
    n = A.shape[0]
    grid = _default_grid(A) if omegas is None else np.asarray(omegas, dtype=np.float64).ravel()
    shifted = 1j * grid[:, None, None] * np.eye(n)[None, :, :] - A[None, :, :]
    smin = np.linalg.svd(shifted, compute_uv=False)[:, -1]
    if np.any(smin == 0.0):
        return math.inf
    return float(np.max(1.0 / smin))


@dataclass(frozen=True)
class FixedGainAssessment:
    """What the bounded-real-lemma argument says about a given gain and LMI (24).

    Eliminating ϖ (Schur complement, then scaling P) shows that (24) holds at vertex ``i`` for
    some ``P ≻ 0, Q ≻ 0, ϖ > 0`` only if ``A_i - LC`` is Hurwitz and
    ``‖(sI - A_i + LC)⁻¹‖∞ < 1/(√6 δA)`` (method.md §7). ``peak_lower_bound`` is a frequency-grid
    lower bound of the largest of these norms over the vertices, so
    ``peak_lower_bound >= threshold`` proves (24) infeasible for this ``L`` and every ``P``.
    """

    delta_a: float
    threshold: float
    peak_lower_bound: float
    closed_loop_max_real: float

    @property
    def proven_infeasible(self) -> bool:
        """True when the argument proves that no P, Q, ϖ satisfy (24) with this L."""
        return self.closed_loop_max_real >= 0.0 or self.peak_lower_bound >= self.threshold


def assess_fixed_gain(
    verts: FloatArray, L: npt.ArrayLike, delta_a: float, C: FloatArray | None = None
) -> FixedGainAssessment:
    """Apply the H∞ necessary condition of (24) to a given gain ``L`` (numpy only)."""
    acl = closed_loop(verts, L, C)
    peak = max(resolvent_peak_lower_bound(a) for a in acl)
    threshold = math.inf if delta_a == 0.0 else 1.0 / (math.sqrt(6.0) * delta_a)
    return FixedGainAssessment(
        delta_a=float(delta_a),
        threshold=threshold,
        peak_lower_bound=peak,
        closed_loop_max_real=float(np.max(np.linalg.eigvals(acl).real)),
    )


def _default_grid(A: FloatArray) -> FloatArray:
    ev = np.linalg.eigvals(A)
    return np.concatenate([[0.0], np.logspace(-4, 5, 4000), np.abs(ev), np.abs(ev.imag)])


def delta_a_limit(verts: FloatArray, C: FloatArray | None = None) -> float:
    """A gain-independent limit: LMI (24) is infeasible for every L when ``δA >= delta_a_limit``.

    For ``x`` in the kernel of ``C``, ``(jωI - A_i + LC) x = (jωI - A_i) x`` whatever ``L`` is, so
    ``‖(sI - A_i + LC)⁻¹‖∞ >= β_i = max_ω 1/σmin((jωI - A_i) N)`` with ``N`` an orthonormal basis
    of ``ker C``; (24) needs that norm below ``1/(√6 δA)`` (see ``FixedGainAssessment``), so it is
    infeasible once ``δA >= 1/(√6 β_i)`` at any vertex. Returns ``min_i 1/(√6 β_i)`` (β on a
    frequency grid, which only makes the limit conservative); ``inf`` when ``ker C = {0}``.

    With ``C = [1 0 … 0]`` and a companion ``A_i``: for ``n >= 3`` take ``x = (0, x_2, …, x_n)``
    with ``a_1 x_2 + … + a_{n-1} x_n = 0``, then ``‖A_i x‖ = ‖x‖`` (ω = 0) so ``β_i >= 1`` and
    the limit is at most ``1/√6 ≈ 0.408`` for every box (method.md §7). For ``n = 2`` only
    ``β_i >= 1/√(1 + a1²)`` holds, so larger δA can be feasible (e.g. about 0.577 for
    ``a1 ∈ [-3, -1]``); for ``n = 1`` there is no limit.
    """
    verts = np.asarray(verts, dtype=np.float64)
    n = verts.shape[-1]
    _, _, vt = np.linalg.svd(_output(C, n))
    kernel = vt[1:].T
    if kernel.shape[1] == 0:
        return math.inf
    beta = 0.0
    for A in verts:
        grid = _default_grid(A)
        shifted = (1j * grid[:, None, None] * np.eye(n)[None, :, :] - A[None, :, :]) @ kernel
        smin = float(np.min(np.linalg.svd(shifted, compute_uv=False)[:, -1]))
        beta = max(beta, math.inf if smin == 0.0 else 1.0 / smin)
    return 0.0 if math.isinf(beta) else 1.0 / (math.sqrt(6.0) * beta)


class VerifiedAttempt:
    """Mixin of one solver attempt (fields ``solver``, ``status``, ``check``): acceptance and
    description shared by the paper and decay designs."""

    solver: str
    status: str
    check: Check | None

    @property
    def verified(self) -> bool:
        """True when the solver returned a point and the numpy check accepted it."""
        return self.check is not None and self.check.ok

    def describe(self) -> str:
        """E.g. ``CLARABEL: infeasible``, ``SCS: optimal, rejected by the independent check: …``."""
        return describe_attempt(self.solver, self.status, self.check)

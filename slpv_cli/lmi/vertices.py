"""Polytope vertices of one mode's system matrix (Assumption 6, eq. 14).

Sign convention (method.md §1): slpv uses the plus sign of eq. (2), ``y^(n) = Σ a_i y^(i) + …``,
so the companion matrix has ones on the superdiagonal and last row ``+[a0 … a_{n-1}]``; the paper's
eq. (14) prints ``-a_i``. The output matrix is ``C = [1 0 … 0]`` (eq. 15).
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

__all__ = ["FloatArray", "companion", "output_matrix", "vertices"]


def companion(a: npt.ArrayLike) -> FloatArray:
    """Companion matrix of eq. (14), plus sign: ones on the superdiagonal, last row ``+a``.

    Parameters
    ----------
    a
        ``[a0 … a_{n-1}]``, shape (n,).

    Returns
    -------
    ndarray, shape (n, n)
        ``A`` with ``A[i, i+1] = 1`` and ``A[n-1, :] = a``, so that ``x = [y, y', …, y^(n-1)]``
        obeys ``x' = A x`` when ``y^(n) = Σ a_i y^(i)``.
    """
    coeffs = np.asarray(a, dtype=np.float64)
    if coeffs.ndim != 1 or coeffs.size == 0:
        raise ValueError(f"a must be a non-empty 1-D array, got shape {coeffs.shape}")
    n = coeffs.size
    A = np.eye(n, k=1, dtype=np.float64)
    A[-1, :] = coeffs
    return A


def output_matrix(n: int) -> FloatArray:
    """The output matrix ``C = [1 0 … 0]`` of eq. (15), shape (1, n)."""
    if n < 1:
        raise ValueError(f"the state dimension must be >= 1, got {n}")
    C = np.zeros((1, n), dtype=np.float64)
    C[0, 0] = 1.0
    return C


def vertices(a_lo: npt.ArrayLike, a_hi: npt.ArrayLike) -> FloatArray:
    """The ``2^n`` companion matrices ``A_i`` at the corners of the box ``Π [a_lo_j, a_hi_j]``.

    These are the vertices ``A_i^σ`` of Assumption 6 used by LMI (24): every frozen ``A(t)`` of
    the mode is a convex combination of them.

    Parameters
    ----------
    a_lo, a_hi
        Lower and upper bounds of ``[a0 … a_{n-1}]``, shape (n,) each, ``a_lo <= a_hi``.

    Returns
    -------
    ndarray, shape (2^n, n, n)
        Corner ``k`` takes ``a_j = a_hi_j`` when bit ``n-1-j`` of ``k`` is set
        (``itertools.product`` order: ``a0`` varies slowest). A degenerate interval
        (``lo == hi``) repeats vertices.
    """
    lo = np.asarray(a_lo, dtype=np.float64)
    hi = np.asarray(a_hi, dtype=np.float64)
    if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
        raise ValueError(
            f"a_lo and a_hi must be non-empty 1-D arrays of equal length, got shapes "
            f"{lo.shape} and {hi.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("the a-box bounds must be finite")
    if np.any(lo > hi):
        bad = [f"a{j}: [{lo[j]:g}, {hi[j]:g}]" for j in np.flatnonzero(lo > hi)]
        raise ValueError(f"empty a-box interval(s) (lo > hi): {', '.join(bad)}")
    corners = itertools.product(*zip(lo.tolist(), hi.tolist(), strict=True))
    return np.stack([companion(np.array(c, dtype=np.float64)) for c in corners])

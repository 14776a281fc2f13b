"""numpy.linalg's eigvals, cholesky and solve for the offline estimate's many tiny matrices:
the same LAPACK calls through numpy's own gufuncs (so the same bits), without np.linalg's
Python checks and conversions (about half of each call's time on a 3 × 3 matrix). Inputs must
be float64 arrays (finite, for eigvals); errors raise np.linalg.LinAlgError as np.linalg's do.
Where numpy does not expose its gufuncs, np.linalg itself (tests/test_refit_kernels.py checks
the bits against it)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

_gufuncs: Any
try:
    from numpy.linalg import _umath_linalg as _gufuncs
except ImportError:  # pragma: no cover - numpy without the module
    _gufuncs = None


def _singular(_err: Any, _flag: Any) -> None:
    raise np.linalg.LinAlgError("Singular matrix")


def _not_posdef(_err: Any, _flag: Any) -> None:
    raise np.linalg.LinAlgError("Matrix is not positive definite")


def _no_convergence(_err: Any, _flag: Any) -> None:
    raise np.linalg.LinAlgError("Eigenvalues did not converge")


def _errstate(call: Any) -> Any:
    return np.errstate(call=call, invalid="call", over="ignore", divide="ignore", under="ignore")


def eigvals(a: F64) -> npt.NDArray[np.complex128]:
    """The eigenvalues of a stack of real square matrices, as complex (np.linalg.eigvals
    returns their real parts when none is complex: the same absolute values)."""
    if _gufuncs is None:  # pragma: no cover
        return np.asarray(np.linalg.eigvals(a), dtype=np.complex128)
    with _errstate(_no_convergence):
        out: npt.NDArray[np.complex128] = _gufuncs.eigvals(a, signature="d->D")
    return out


def cholesky(a: F64) -> F64:
    """The lower Cholesky factor of each matrix of a stack (np.linalg.cholesky)."""
    if _gufuncs is None:  # pragma: no cover
        return np.asarray(np.linalg.cholesky(a), dtype=np.float64)
    with _errstate(_not_posdef):
        out: F64 = _gufuncs.cholesky_lo(a, signature="d->d")
    return out


def solve(a: F64, b: F64) -> F64:
    """np.linalg.solve(a, b) for float64 a (…, k, k) and b (k,) or (…, k, j)."""
    if _gufuncs is None:  # pragma: no cover
        return np.asarray(np.linalg.solve(a, b), dtype=np.float64)
    gufunc = _gufuncs.solve1 if b.ndim == 1 else _gufuncs.solve
    with _errstate(_singular):
        out: F64 = gufunc(a, b, signature="dd->d")
    return out

"""The state-variable filter's design, eq. (4): λ1 … λp (given, or Butterworth from a cutoff),
its poles and its transient ξ (method.md §2).

numpy only: the config checks the filter with it without loading the identification stack
(scipy, numba); `ident/svf.py` realizes and runs the filter.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from slpv_cli.config import Config, FilterConfig

F64 = npt.NDArray[np.float64]


def butterworth_lambdas(p: int, cutoff: float) -> F64:
    """λ1 … λp of eq. (4): the normalized Butterworth polynomial in s/ωc, constant term 1.

    For ωc = 9 rad/s, p = 3: [2/9, 2/81, 1/729] (method.md §2, *checked*).
    """
    k = np.arange(1, p + 1)
    poles = np.exp(1j * np.pi * (2 * k + p - 1) / (2 * p))  # unit circle, left half plane
    den = np.real(np.poly(poles))  # descending powers, leading 1, constant term 1
    coeffs = den[::-1]  # ascending powers, c0 = 1
    return np.array([coeffs[j] / cutoff**j for j in range(1, p + 1)])


def filter_poles(lambdas: F64) -> npt.NDArray[np.complex128]:
    """Roots of 1 + λ1 s + … + λp s^p."""
    lam = np.concatenate([[1.0], lambdas])
    return np.asarray(np.roots(lam[::-1]), dtype=np.complex128)


def transient_time(lambdas: F64) -> float:
    """ξ: 2 % settling time of the slowest pole, 4 / min |Re pole| (method.md §2; 0.8889 s for
    ωc = 9, p = 3, *checked*)."""
    return float(4.0 / np.min(np.abs(filter_poles(lambdas).real)))


def filter_lambdas(flt: FilterConfig) -> F64:
    """λ1 … λp used: as given (`filter.lambdas`), or the Butterworth λ of `filter.cutoff`
    (eq. 4) for the order p = max(n, m + 1)."""
    if flt.lambdas is not None:
        return np.array(flt.lambdas)
    assert flt.cutoff is not None
    return butterworth_lambdas(flt.order, float(flt.cutoff))


def transient(cfg: Config) -> float:
    """ξ used: as given (`identification.transient`), else 4 / slowest |Re pole| of the
    filter."""
    return float(cfg.transient) if cfg.transient else transient_time(filter_lambdas(cfg.filter))

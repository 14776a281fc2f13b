"""The filter's memory as regressors: the free responses of the discrete state-variable filter.

Over any span [a, a + L) the filtered signals are the zero-state response to the data in the
span plus Ad^j x(a), the free response of whatever state the filter carried in (earlier data,
another mode, a gap). Applied to eq. (2), the initial conditions of y and u add a free response
too. Every component of Ad^j v solves the same p-th order recurrence, so all of them lie in the
p-dimensional span of g_l(j) = e_0ᵀ Ad^j e_l (l = 0 … p-1): appending these p columns to Ψ makes
Y = θ Ψ + Σ c_l g_l exact on the span, whatever came before it (method.md §2).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from slpv_cli.ident.kernels import lti_states
from slpv_cli.ident.svf import DiscreteFilter

F64 = npt.NDArray[np.float64]


def free_response_basis(filt: DiscreteFilter, length: int) -> F64:
    """(length, p): column l is g_l(j) = e_0ᵀ Ad^j e_l (the basis `reverse_correlation` of
    ident/kernels.py recurses on; the fits normalize their Gram matrices themselves)."""
    p = filt.Ad.shape[0]
    impulse = np.zeros(length + 1)
    impulse[0] = 1.0
    cols = []
    zero = np.zeros(p)
    for li in range(p):  # p ≤ a handful of columns, each one compiled pass
        e = np.zeros(p)
        e[li] = 1.0
        states = lti_states(filt.Ad, e, zero, impulse)  # states[j + 1] = Ad^j e_li
        cols.append(states[1:, 0])
    return np.ascontiguousarray(np.column_stack(cols))

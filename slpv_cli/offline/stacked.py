"""Z = [Ψ, Y] without stacking the whole log: rows are joined only for the spans asked for."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


class Stacked:
    """Read-only view of the columns [Ψ, Y] (Ψ: (N, r), Y: (N,)); `z[a:b]` is (b - a, r + 1)."""

    def __init__(self, psi: F64, Y: F64) -> None:
        self.psi = psi
        self.Y = Y
        self.shape = (int(Y.size), int(psi.shape[1]) + 1)

    def columns(self, a: int, b: int) -> tuple[F64, F64]:
        """Ψ and Y of rows [a, b), as views."""
        return self.psi[a:b], self.Y[a:b]

    def __getitem__(self, key: Any) -> F64:
        if isinstance(key, tuple):
            rows, cols = key
            return np.asarray(self[rows][..., cols], dtype=np.float64)
        if isinstance(key, (int, np.integer)):
            return np.concatenate([self.psi[key], [self.Y[key]]])
        return np.column_stack([self.psi[key], self.Y[key]])

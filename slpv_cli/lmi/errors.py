"""The lmi layer's error: an ``InfeasibleError`` that also carries what the bisection found."""

from __future__ import annotations

from slpv_cli.errors import InfeasibleError

__all__ = ["LmiInfeasibleError"]


class LmiInfeasibleError(InfeasibleError):
    """No verified gain for a mode.

    Attributes
    ----------
    mode
        The mode's name.
    design
        ``"paper"`` (LMI (24)) or ``"decay"``.
    delta_a
        The requested δA.
    largest_feasible_delta_a
        For the paper's design: the largest δA with a verified gain found by bisection, or ``None``
        when there is none at any δA (not even δA = 0).
    """

    def __init__(
        self,
        message: str,
        *,
        mode: str,
        design: str,
        delta_a: float,
        largest_feasible_delta_a: float | None = None,
    ) -> None:
        super().__init__(message)
        self.mode = mode
        self.design = design
        self.delta_a = delta_a
        self.largest_feasible_delta_a = largest_feasible_delta_a

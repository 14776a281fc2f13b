"""slpv: discrete and continuous state estimation for switched LPV systems.

Implements Ríos, Mincarelli, Efimov, Perruquetti, Davila, "Discrete and continuous state
estimation for switched LPV systems by parameter identification" (see ``docs`` and
``../shared/design/method.md`` for the conventions).
"""

__version__ = "0.1.0"
__all__ = ["__version__"]

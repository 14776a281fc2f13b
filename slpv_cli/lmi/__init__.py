"""lmi stage: observer-gain synthesis for the hybrid observer (16)-(17).

- ``vertices``: the 2^n companion matrices at the corners of a mode's a-box (eq. 14, Assumption 6).
- ``paper_lmi``: the paper's design, LMI (24) (Schur form of eq. (18)), normalized, with bisection
  for the largest feasible δA.
- ``decay_lmi``: an alternative common-P decay-rate design that exists when (24) does not.
- ``verify``: independent numpy checks of every solution; the H∞ argument against a given gain.
- ``result``: the verified per-mode result ``ObserverGain`` and its JSON form.
"""

from slpv_cli.lmi.bisect import Bracket, bisect_largest, expand_upper
from slpv_cli.lmi.decay_lmi import DecayLMI, DecaySolution, design_decay
from slpv_cli.lmi.errors import LmiInfeasibleError
from slpv_cli.lmi.paper_lmi import (
    THEORY_LIMIT,
    PaperLMI,
    PaperSolution,
    design_paper,
    largest_feasible_delta_a,
    solve_fixed_gain,
)
from slpv_cli.lmi.result import Design, ObserverGain
from slpv_cli.lmi.verify import (
    Check,
    FixedGainAssessment,
    assess_fixed_gain,
    closed_loop,
    closed_loop_max_real,
    delta_a_limit,
    resolvent_peak_lower_bound,
    verify_decay,
    verify_paper,
)
from slpv_cli.lmi.vertices import companion, output_matrix, vertices

__all__ = [
    "THEORY_LIMIT",
    "Bracket",
    "Check",
    "DecayLMI",
    "DecaySolution",
    "Design",
    "FixedGainAssessment",
    "LmiInfeasibleError",
    "ObserverGain",
    "PaperLMI",
    "PaperSolution",
    "assess_fixed_gain",
    "bisect_largest",
    "closed_loop",
    "closed_loop_max_real",
    "companion",
    "delta_a_limit",
    "design_decay",
    "design_paper",
    "expand_upper",
    "largest_feasible_delta_a",
    "output_matrix",
    "resolvent_peak_lower_bound",
    "solve_fixed_gain",
    "verify_decay",
    "verify_paper",
    "vertices",
]

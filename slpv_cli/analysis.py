"""The analysis of one log as typed values: what `pipeline.analyze` returns.

Pure data: numbers, arrays, names and warning records (codes with their numbers). The prose of
the warnings and the JSON of summary.json are made from these in `report/` (warning_text.py,
summary.py), at the edge.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from slpv_cli.config import BoundMethod, Config
    from slpv_cli.ident.bound import TheoremBound, TheoremTerms
    from slpv_cli.ident.windowed_ls import WindowedLS
    from slpv_cli.modes.algorithm1 import Accuracy
    from slpv_cli.offline.estimate import Offline
    from slpv_cli.types import Segment, Signals

F64 = npt.NDArray[np.float64]
Span = tuple[float, float]  # [start, end) in s


@dataclass(frozen=True)
class FilterInfo:
    """The filter used: λ (eq. 4), its discretization, ξ and the impulse-response norms."""

    lambdas: F64
    cutoff: float | None
    discretization: str
    discretization_rule: str
    xi: float
    xi_source: str
    f_l1: float
    f_sup: float


# --------------------------------------------------------------------------- the bound δ


@dataclass(frozen=True)
class TheoremInfo:
    """Theorem 1 / Remark 2 with the terms measured on the log (method.md §4)."""

    terms: TheoremTerms
    phi_plus_given: bool  # φ+ from bound.phi_plus; else max ‖Ψ‖2 (φ is not measured)
    result: TheoremBound
    # where on the log (s) the extremes δ rests on were taken: one glitch sets them all
    psi_norm_at: float | None = None
    eta1_at: float | None = None
    eta2_at: float | None = None


@dataclass(frozen=True)
class BoundInfo:
    """How δ was chosen (bound.method) and what it rests on."""

    method: BoundMethod
    delta: float
    eta_stride_samples: int  # η1, η2 evaluated every this many samples
    fraction: float | None = None  # separable: δ = fraction × separability limit
    separability_limit: float | None = None  # separable and theorem
    theorem: TheoremInfo | None = None  # theorem


# --------------------------------------------------------------------------- time fractions


@dataclass(frozen=True)
class ValidWindowFractions:
    """Fractions of the valid windows (θ̂ given)."""

    ambiguous: float
    unfit: float
    unfit_outside_switch_transitions: float


@dataclass(frozen=True)
class TimeFractions:
    """Fractions of all grid samples: per decided mode, undecided, and the candidate states."""

    modes: dict[str, float]
    undecided: float
    ambiguous: float
    unfit: float
    untrusted: float
    no_window: float
    of_valid_windows: ValidWindowFractions


# --------------------------------------------------------------------------- observer, truth


@dataclass(frozen=True)
class ObserverRun:
    """The hybrid observer (16)–(17) over the log: gains per mode, when it started, and with
    the true states its RMSE per component of x̂ (and the states' RMS) where it ran."""

    gains: dict[str, list[float]]
    start: float | None  # s; None: σ̂ was never decided
    running_fraction: float
    rmse: list[float] | None = None
    state_rms: list[float] | None = None


@dataclass(frozen=True)
class SwitchMatch:
    """A true switch matched to a located one (index into the offline switches)."""

    located: int
    true_time: float
    error: float  # located - true, s
    inside_interval: bool


@dataclass(frozen=True)
class SwitchErrors:
    matched: list[SwitchMatch]
    mean_abs_error: float | None
    max_abs_error: float | None
    missed: list[float]  # true switch times no located switch matched
    invented: list[int]  # located switches that match no true one


@dataclass(frozen=True)
class OfflineTruth:
    """The offline estimate against the truth: accuracy outside gaps, switch location errors."""

    accuracy: float
    switches: SwitchErrors


# --------------------------------------------------------------------------- warnings


@dataclass(frozen=True)
class LogNote:
    """A note of the log reader or the grid (io/), passed on as written."""

    text: str


@dataclass(frozen=True)
class UntrustedWindows:
    """Windows too poorly excited to trust (η1 ≤ min_excitation or η2/η1 > max_condition)."""

    total: float  # s
    longest: Span
    min_excitation: float
    max_condition: float


@dataclass(frozen=True)
class UnbridgedGap:
    """A silence longer than the gap limit: windows touching it are invalid until `valid_from`."""

    start: float
    end: float
    duration: float
    valid_from: float  # end + T + ξ


@dataclass(frozen=True)
class BoxesIntersect:
    """The true boxes of two modes intersect in every parameter (Definition 2)."""

    mode_a: str
    mode_b: str


@dataclass(frozen=True)
class Indistinguishable:
    """Two inflated boxes overlap in every parameter at δ (Definition 1): `widest` is the
    parameter of the widest separation `gap` (≤ 2δ); `nested` the pairs (x, y) whose whole box
    Ω_x lies inside Ω_yδ."""

    mode_a: str
    mode_b: str
    delta: float
    widest: str
    gap: float
    nested: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class CommonIntersection:
    """All (more than two) true boxes share a common intersection (Definition 2)."""


@dataclass(frozen=True)
class UnfitWindows:
    """θ̂ in no inflated box for more than 1 % of the valid windows outside switch transitions."""

    fraction: float  # of the valid windows
    longest: Span
    delta: float
    bound_method: str


@dataclass(frozen=True)
class UnknownTruthLabels:
    """Truth labels that are no configured mode (the first few, sorted)."""

    labels: tuple[str, ...]


@dataclass(frozen=True)
class ThetaBoundOutlier:
    """Theorem 1's ‖Ψ‖2 (hence δ for the whole log) comes from one moment far above the rest
    of the log (the largest ‖Ψ(t)‖2 farther than T + ξ from it): a glitch, a reset, a kick."""

    psi_norm: float
    at: float  # s
    elsewhere: float  # the largest ‖Ψ(t)‖2 farther than T + ξ from `at`
    delta: float


@dataclass(frozen=True)
class SegmentOutsideBox:
    """An offline segment's least-squares θ lies far outside its mode's box Ωσ, in its own
    standard errors and in the box's widths: the box may not hold that mode's θ, or the segment
    is not one mode."""

    mode: str
    start: float  # s
    end: float
    distance: float  # ‖θ_ls − Ωσ‖ in Σ⁻¹
    parameter: str  # the parameter farthest outside, in its interval's widths
    value: float  # its least-squares value
    lo: float  # its interval in the box
    hi: float


@dataclass(frozen=True)
class ObserverNeverRan:
    """Gains were given but σ̂ was never decided."""


AnalysisWarning = (
    LogNote
    | UntrustedWindows
    | UnbridgedGap
    | BoxesIntersect
    | Indistinguishable
    | CommonIntersection
    | UnfitWindows
    | UnknownTruthLabels
    | ThetaBoundOutlier
    | SegmentOutsideBox
    | ObserverNeverRan
)


# --------------------------------------------------------------------------- the result


@dataclass
class Analysis:
    """Everything `slpv analyze` computes for one log (arrays per grid sample)."""

    config: Config
    signals: Signals
    filter: FilterInfo
    window_samples: int
    transient_samples: int
    ls: WindowedLS
    delta: float
    bound: BoundInfo
    sigma: npt.NDArray[np.int16]  # σ̂ index per sample, UNDECIDED (-1) where undefined
    candidate: npt.NDArray[np.int16]  # mode index or Candidate state per sample
    segments: list[Segment]
    fractions: TimeFractions
    unfit_spans: list[Span]
    untrusted_spans: list[Span]
    accuracy: Accuracy | None
    warnings: list[AnalysisWarning] = field(default_factory=list)
    x_hat: F64 | None = None  # (N, n) hybrid observer estimates of y … y^(n-1)
    observer: ObserverRun | None = None
    offline: Offline | None = None  # the whole-log estimate (past and future)
    offline_truth: OfflineTruth | None = None  # its accuracy and switch errors, with a truth
    truth_index: npt.NDArray[np.int16] | None = None  # the true mode per sample (-1: none)

    @property
    def mode_names(self) -> list[str]:
        return [b.name for b in self.config.modes]

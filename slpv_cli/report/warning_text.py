"""The warnings of an analysis as the sentences summary.json and the report show: each
warning record of `analysis.py` → one line that says what happened and what to change."""

from __future__ import annotations

from slpv_cli.analysis import (
    Analysis,
    AnalysisWarning,
    BoxesIntersect,
    CommonIntersection,
    Indistinguishable,
    LogNote,
    ObserverNeverRan,
    SegmentOutsideBox,
    ThetaBoundOutlier,
    UnbridgedGap,
    UnfitWindows,
    UnknownTruthLabels,
    UntrustedWindows,
)
from slpv_cli.signal.grid import max_gap_text


def warning_texts(a: Analysis) -> list[str]:
    """Every warning of `a`, in the order the pipeline found them."""
    gap_limit = max_gap_text(a.signals)
    return [warning_text(w, gap_limit) for w in a.warnings]


def warning_text(w: AnalysisWarning, gap_limit: str = "signals.max_gap") -> str:
    """One warning as a sentence (`gap_limit`: the gap limit the grid was made with, as
    `signal.grid.max_gap_text` says it)."""
    cfg_hint = "bound.delta (bound.method = fixed) or bound.fraction (bound.method = separable)"
    match w:
        case LogNote(text=text):
            return text
        case UntrustedWindows():
            a, b = w.longest
            return (
                f"{w.total:.4g} s of windows are too poorly excited to trust (η1 ≤ "
                f"identification.min_excitation = {w.min_excitation:g} or η2/η1 > "
                f"identification.max_condition = {w.max_condition:g}), longest "
                f"{a:.4g}–{b:.4g} s; θ̂ is not given there"
            )
        case ThetaBoundOutlier():
            return (
                f"Theorem 1's δ = {w.delta:.4g} rests on ‖Ψ‖2 = {w.psi_norm:.4g} at t = "
                f"{w.at:.6g} s, {w.psi_norm / w.elsewhere:.3g}× the largest anywhere else in "
                f"the log ({w.elsewhere:.4g}): one moment sets δ for the whole log; look at the "
                f"log there (a spike, a reset), cut it out, or give {cfg_hint}"
            )
        case SegmentOutsideBox():
            return (
                f"offline segment {w.start:.6g}–{w.end:.6g} s (mode '{w.mode}'): its "
                f"least-squares θ lies {w.distance:.3g} standard errors outside the mode's box "
                f"({w.parameter} = {w.value:.4g}, the box [{w.lo:g}, {w.hi:g}]); check "
                f"modes.{w.parameter} of mode '{w.mode}', or whether the segment holds one mode "
                "(the θ given is the box's posterior unless identification.segment_theta is "
                "least_squares; summary.json gives theta_ls beside it)"
            )
        case UnbridgedGap():
            return (
                f"gap in the log {w.start:.6g}–{w.end:.6g} s ({w.duration:.4g} s, longer than "
                f"{gap_limit}): not bridged; windows touching it are invalid until "
                f"{w.valid_from:.6g} s; raise signals.max_gap if such silences are normal (a "
                "command published on change)"
            )
        case BoxesIntersect():
            return (
                f"modes '{w.mode_a}' and '{w.mode_b}': the true boxes Ω intersect in every "
                "parameter; while θ stays in the intersection the mode is not observable "
                "(Definition 2)"
            )
        case Indistinguishable():
            msg = (
                f"modes '{w.mode_a}' and '{w.mode_b}' are not distinguishable with δ = "
                f"{w.delta:.4g}: their inflated boxes overlap in every parameter (the widest "
                f"separation is {w.widest}, gap {w.gap:.4g} ≤ 2δ = {2 * w.delta:.4g}); θ̂ in the "
                f"overlap is ambiguous and σ̂ is held. δ must be below {w.gap / 2:.4g} to "
                f"separate them: a smaller {cfg_hint}"
            )
            for x_name, y_name in w.nested:
                msg += (
                    f"; the whole box Ω of mode '{x_name}' lies inside Ω_δ of mode '{y_name}', "
                    f"so mode '{x_name}' can never be told from '{y_name}'"
                )
            return msg
        case CommonIntersection():
            return (
                "all true boxes share a common intersection: the discrete state is not "
                "observable while θ stays in it (Definition 2)"
            )
        case UnfitWindows():
            a, b = w.longest
            return (
                f"θ̂ lies in no inflated box for {100 * w.fraction:.3g} % of the valid windows "
                f"outside switch transitions (longest {a:.4g}–{b:.4g} s): the model or the "
                f"boxes do not fit the data there (δ = {w.delta:.4g}, bound.method = "
                f"{w.bound_method}): widen the [[modes]] boxes or check model.n, model.m; σ̂ "
                "is held, not forced"
            )
        case UnknownTruthLabels():
            return f"truth column holds labels that are no configured mode: {', '.join(w.labels)}"
        case ObserverNeverRan():
            return "the observer never ran: σ̂ was never decided"
    raise AssertionError(f"unknown warning {w!r}")  # pragma: no cover - the union is closed

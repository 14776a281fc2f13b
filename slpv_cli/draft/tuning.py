"""Cut-off and window suggested from the data, and the trial identification that checks them.

- **Cut-off ωc**: the output's bandwidth — the highest frequency at which y's periodogram stands
  clearly (LINE_DB above) over its noise floor (the median of the upper half of the band) — kept
  within ωc·h ≤ MAX_WC_H (so the discretized filter stays accurate) and high enough that the
  filter transient ξ leaves most of the log.
- **Window T**: one period of the input's slowest spectral line that the filter passes (between
  4 periods per log and ωc); for a broadband input, a few transients. Then a trial run of the
  project's own filter and windowed LS: T grows until η1 > 0 (and η2/η1 within the config's
  limit) in most complete windows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.filter_design import butterworth_lambdas, transient_time
from slpv_cli.ident.svf import discretize, filtered_regressor
from slpv_cli.ident.windowed_ls import sliding_clean, solve_windows

F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]

MAX_WC_H = 0.1  # ωc·h ceiling
LINE_DB = 20.0  # a spectral line stands this far over the noise floor
INPUT_LINE_DB = 10.0  # an input line over the median of the input's band
MIN_EXCITED = 0.9  # the trial wants η1 > 0 in this fraction of the complete windows
MAX_XI_FRACTION = 0.1  # ξ at most this fraction of the log


def periodogram(x: F64, h: float) -> tuple[F64, F64]:
    """(ω [rad/s], power) of x with its linear trend removed, Hann-windowed; DC bin dropped."""
    x = np.asarray(x, dtype=np.float64)
    k = np.arange(x.size, dtype=np.float64)
    coef = np.polyfit(k, x, 1) if x.size > 2 else np.array([0.0, float(np.mean(x))])
    r = (x - np.polyval(coef, k)) * np.hanning(x.size)
    p = np.asarray(np.abs(np.fft.rfft(r)) ** 2, dtype=np.float64)
    w = np.asarray(2 * np.pi * np.fft.rfftfreq(x.size, h), dtype=np.float64)
    return w[1:], p[1:]


def output_bandwidth(y: F64, h: float) -> float | None:
    """Highest ω where y's periodogram is LINE_DB over its noise floor (None: nothing is)."""
    w, p = periodogram(y, h)
    if w.size < 8 or not np.any(p > 0):
        return None
    floor = float(np.median(p[w.size // 2 :]))
    floor = max(floor, 1e-12 * float(p.max()))
    hit = np.flatnonzero(p > floor * 10 ** (LINE_DB / 10))
    return float(w[hit[-1]]) if hit.size else None


def slowest_input_line(u: F64, h: float, w_lo: float, w_hi: float) -> float | None:
    """Lowest ω in [w_lo, w_hi] where u has a spectral line (a local maximum INPUT_LINE_DB over
    the band's median); None for a broadband input or none in the band."""
    w, p = periodogram(u, h)
    band = (w >= w_lo) & (w <= w_hi)
    if band.sum() < 3:
        return None
    med = float(np.median(p[band]))
    if not med > 0:
        return None
    peak = np.zeros(p.size, dtype=bool)
    peak[1:-1] = (p[1:-1] >= p[:-2]) & (p[1:-1] >= p[2:])
    hit = np.flatnonzero(band & peak & (p > med * 10 ** (INPUT_LINE_DB / 10)))
    return float(w[hit[0]]) if hit.size else None


def xi_of(p: int, cutoff: float) -> float:
    return transient_time(butterworth_lambdas(p, cutoff))


@dataclass(frozen=True)
class CutoffChoice:
    cutoff: float
    bandwidth: float | None
    reason: str


def suggest_cutoff(y: F64, h: float, p: int, duration: float) -> CutoffChoice:
    """ωc = y's bandwidth, within ωc·h ≤ MAX_WC_H and ξ ≤ MAX_XI_FRACTION of the log."""
    bw = output_bandwidth(y, h)
    hi = MAX_WC_H / h
    lo = xi_of(p, 1.0) / (MAX_XI_FRACTION * duration)  # ξ scales as 1/ωc
    if bw is None:
        wc, why = hi, "y shows no spectral content over its noise floor; omega_c*h at its ceiling"
    else:
        wc, why = bw, f"y's bandwidth: its spectrum stands {LINE_DB:g} dB over the noise up to"
        why += f" {bw:.3g} rad/s"
    if wc > hi:
        wc, why = hi, why + f"; capped so that omega_c*h = {MAX_WC_H:g} (accurate discretization)"
    if wc < lo:
        wc, why = lo, why + f"; raised so that xi <= {MAX_XI_FRACTION:g} of the log"
    wc = float(f"{min(max(wc, lo), max(hi, lo)):.3g}")
    return CutoffChoice(wc, bw, why)


@dataclass(frozen=True)
class Trial:
    """The trial identification at one window: what fraction of complete windows is excited."""

    window: float
    complete: int  # windows complete and free of gaps
    excited: int  # of those, η1 > min_excitation and η2/η1 ≤ max_condition
    eta1_median: float | None
    theta: F64  # (k, r) θ̂ of the excited windows (subsampled)

    @property
    def fraction(self) -> float:
        return self.excited / self.complete if self.complete else 0.0


def trial(
    y: F64,
    u: F64,
    missing: B8,
    h: float,
    lambdas: F64,
    discretization: str,
    n: int,
    m: int,
    window: float,
    xi: float,
    min_excitation: float,
    max_condition: float,
) -> Trial:
    """The project's filter and windowed LS on the log at window T (as `slpv analyze` runs them)."""
    W = round(window / h)
    Xi = math.ceil(xi / h)
    N = y.size
    disc = discretize(lambdas, h, discretization)
    Y, psi = filtered_regressor(y, u, lambdas, n, m, disc)
    usable = sliding_clean(missing, W + Xi) & (np.arange(N) >= W + Xi - 1)
    ls = solve_windows(Y, psi, W, usable, min_excitation, max_condition)
    ok = ls.valid
    eta = ls.eta1[ok]
    step = max(1, int(ok.sum()) // 20000)
    return Trial(
        window=window,
        complete=int(usable.sum()),
        excited=int(ok.sum()),
        eta1_median=float(np.median(eta)) if eta.size else None,
        theta=ls.theta[ok][::step],
    )


def window_start(
    u: F64, h: float, duration: float, cutoff: float, xi: float, r: int
) -> tuple[float, str]:
    """The first T to try: one period of u's slowest line the filter passes, else 3 ξ."""
    w_lo = 2 * np.pi * 4 / duration
    line = slowest_input_line(u, h, w_lo, cutoff)
    floor = max(1.5 * xi, 4 * r * h)
    if line is not None:
        t_win = 2 * np.pi / line
        why = f"one period of u's slowest component the filter passes ({line:.3g} rad/s)"
    else:
        t_win = 3 * xi
        why = "u has no spectral line below the cut-off (broadband): 3 xi"
    if t_win < floor:
        t_win, why = floor, why + f"; raised to {floor:.3g} s (> xi and >= 4 r samples)"
    return t_win, why


def window_ceiling(duration: float, xi: float) -> float:
    """The longest useful T: half of what the filter transient leaves of the log."""
    return max(0.0, (duration - xi) / 2)

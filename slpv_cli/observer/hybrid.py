"""The hybrid observer (16)–(17) over a whole log, with its policy for what the paper leaves open.

Policy (also written into the summary):
- The observer starts at the first decision of σ̂ (its gain needs a mode), from ẑ = [ȳ, 0 … 0].
- Â, β̂ come from the last valid θ̂: where θ̂ is invalid (poor excitation, the window after a
  gap) the last valid estimate is held.
- The gain is L(σ̂); where σ̂ is undefined after its first decision, the last gain is held. Where
  θ̂ fits no box, Algorithm 1 holds σ̂, and so the gain.
- In a gap (no measurement) x̂ is not given; the observer restarts at the gap's end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.observer.kernels import observe

F64 = npt.NDArray[np.float64]

POLICY = (
    "starts at the first decision of sigma_hat from z = [y, 0, ..., 0]; A, B from the last valid "
    "theta_hat; gain L(sigma_hat), held where sigma_hat is undefined; not run inside gaps "
    "(restarts after them); trapezoidal (A-stable) integration"
)


@dataclass(frozen=True)
class ObserverRun:
    x_hat: F64  # (N, n) estimates of y, y', …, y^(n-1); NaN where the observer does not run
    running: npt.NDArray[np.bool_]
    start_index: int | None


def forward_fill_index(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.int64]:
    """Index of the last True at or before each sample (-1 before the first)."""
    idx = np.where(mask, np.arange(mask.size), -1)
    return np.asarray(np.maximum.accumulate(idx), dtype=np.int64)


def u_derivatives(u: F64, h: float, m: int) -> F64:
    """u, u', …, u^(m-1) by central differences (only needed for m ≥ 2)."""
    out = [u]
    for _ in range(1, max(m, 1)):
        out.append(np.gradient(out[-1], h))
    return np.column_stack(out)


def run_observer(
    theta: F64,
    valid: npt.NDArray[np.bool_],
    sigma: npt.NDArray[np.integer],
    missing: npt.NDArray[np.bool_],
    u: F64,
    ybar: F64,
    h: float,
    gains: F64,
    n: int,
    m: int,
) -> ObserverRun:
    """x̂ over the whole log; `gains[i]` is L of mode i (shape (q, n))."""
    last_theta = forward_fill_index(valid)
    last_mode = forward_fill_index(sigma >= 0)
    gain_idx = np.where(last_mode >= 0, sigma[np.maximum(last_mode, 0)], -1).astype(np.int16)
    gain_idx[(last_theta < 0) | missing] = -1
    x_hat = observe(
        theta,
        gain_idx,
        gains,
        u,
        ybar,
        h,
        n,
        m,
        theta_idx=np.maximum(last_theta, 0),
        u_derivs=u_derivatives(u, h, m),
    )
    running = gain_idx >= 0
    start = int(np.argmax(running)) if running.any() else None
    return ObserverRun(x_hat=x_hat, running=running, start_index=start)


def rmse(x_hat: F64, truth: F64, running: npt.NDArray[np.bool_]) -> tuple[list[float], list[float]]:
    """RMSE of each component of x̂ where it runs, and the RMS of the true state there."""
    idx = np.flatnonzero(running)
    count = max(idx.size, 1)
    err, ref = [], []
    for j in range(x_hat.shape[1]):  # per component, not per sample
        t = truth[idx, j]
        d = x_hat[idx, j] - t
        err.append(float(np.sqrt(np.dot(d, d) / count)))
        ref.append(float(np.sqrt(np.dot(t, t) / count)))
    return err, ref

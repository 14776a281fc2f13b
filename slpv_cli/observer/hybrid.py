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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slpv_cli.observer.kernels import ObserverState, observe_into

F64 = npt.NDArray[np.float64]

BLOCK = 1 << 18  # samples per block of `run_observer` (its memory: a few arrays of a block)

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
    empty: Callable[..., np.ndarray] = np.empty,
    block: int = BLOCK,
    after_block: Callable[[], None] | None = None,
) -> ObserverRun:
    """x̂ over the whole log; `gains[i]` is L of mode i (shape (q, n)). Block by block (the
    observer's state, the last valid θ̂ and the last mode carried across), the same numbers
    whatever the block; `empty(shape, dtype)` allocates x̂ and `running` (spill.Spill.empty:
    in a file), `after_block()` after each block."""
    N = int(np.asarray(u).shape[0])
    x_hat = empty((N, n), np.float64)
    running = empty(N, np.bool_)
    state = ObserverState(n)
    halo = max(m - 1, 0)  # u's derivatives by central differences, m - 1 times
    last_theta, last_mode = -1, -1  # the last valid θ̂'s sample and the last decided mode
    for a in range(0, N, block):  # blocks of the log, not samples
        b = min(N, a + block)
        s0 = max(a - 1, 0)  # the sample before the block: the step's k - 1
        ft = forward_fill_index(np.asarray(valid[s0:b]))
        theta_idx = np.where(ft >= 0, ft + s0, last_theta)
        sig = np.asarray(sigma[s0:b])
        fm = forward_fill_index(sig >= 0)
        gain_idx = np.where(fm >= 0, sig[np.maximum(fm, 0)], last_mode).astype(np.int16)
        gain_idx[(theta_idx < 0) | np.asarray(missing[s0:b])] = -1
        last_theta = int(theta_idx[-1])
        last_mode = int(sig[fm[-1]]) if fm[-1] >= 0 else last_mode
        e0, e1 = max(s0 - halo, 0), min(N, b + halo)
        ud = u_derivatives(np.asarray(u[e0:e1], dtype=np.float64), h, m)[s0 - e0 : b - e0]
        observe_into(
            x_hat[a:b], state, theta, np.maximum(theta_idx, 0), gain_idx, gains, ud,
            ybar[s0:b], h, n, m, True, a - s0,
        )  # fmt: skip
        running[a:b] = gain_idx[a - s0 :] >= 0
        if after_block is not None:
            after_block()
    start = int(np.argmax(running)) if running.any() else None
    return ObserverRun(x_hat=x_hat, running=running, start_index=start)


def rmse(
    x_hat: F64,
    truth: F64,
    running: npt.NDArray[np.bool_],
    block: int = BLOCK,
    after_block: Callable[[], None] | None = None,
) -> tuple[list[float], list[float]]:
    """RMSE of each component of x̂ where it runs, and the RMS of the true state there (sums
    accumulated block by block)."""
    n = x_hat.shape[1]
    err, ref = np.zeros(n), np.zeros(n)
    count = 0
    for a in range(0, running.size, block):  # blocks of the log, not samples
        on = np.asarray(running[a : a + block])
        t = np.asarray(truth[a : a + block])[on]
        d = np.asarray(x_hat[a : a + block])[on] - t
        err += np.einsum("ij,ij->j", d, d)
        ref += np.einsum("ij,ij->j", t, t)
        count += int(on.sum())
        if after_block is not None:
            after_block()
    count = max(count, 1)
    return [float(v) for v in np.sqrt(err / count)], [float(v) for v in np.sqrt(ref / count)]

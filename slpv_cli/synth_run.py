"""`slpv synth`: per-mode observer gains L(σ) from LMI (24) or the decay-rate design, verified."""

from __future__ import annotations

import dataclasses
from typing import Any

from slpv_cli import __version__
from slpv_cli.config import Config, ObserverConfig, ObserverDesign
from slpv_cli.errors import ConfigError, InfeasibleError
from slpv_cli.lmi import LmiInfeasibleError, ObserverGain, design_decay, design_paper


def synth_settings(cfg: Config, design: str | None) -> ObserverConfig:
    """The [observer] settings with the design chosen (`design` overrides observer.design);
    delta_A is required by the paper's design and 0 for the decay design when not given."""
    obs = cfg.observer
    chosen: ObserverDesign = "paper" if (design or obs.design) == "paper" else "decay"
    if chosen == "paper" and obs.delta_a is None:
        raise ConfigError(
            f"{cfg.path}: observer.delta_A: required by the paper's design (LMI 24): the bound "
            "on ||A - A_hat|| the gains must tolerate"
        )
    delta_a = obs.delta_a if obs.delta_a is not None else 0.0
    return dataclasses.replace(obs, design=chosen, delta_a=delta_a)


def synthesize(cfg: Config, design: str | None) -> tuple[list[ObserverGain], ObserverConfig]:
    """One verified gain per mode, in the config's mode order (raises LmiInfeasibleError)."""
    st = synth_settings(cfg, design)
    delta_a = st.delta_a if st.delta_a is not None else 0.0
    n = cfg.n
    gains = []
    failures: list[str] = []
    for box in cfg.modes:  # every mode, so the message covers all infeasible ones
        a_lo, a_hi = box.lo[:n], box.hi[:n]
        try:
            if st.design == "paper":
                gains.append(design_paper(box.name, a_lo, a_hi, delta_a))
            else:
                gains.append(
                    design_decay(box.name, a_lo, a_hi, delta_a=delta_a, kappa=st.kappa, mu=st.mu)
                )
        except LmiInfeasibleError as err:
            failures.append(str(err))
    if failures:
        raise InfeasibleError(f"{cfg.path}: " + " | ".join(failures))
    return gains, st


def gains_document(cfg: Config, gains: list[ObserverGain], st: ObserverConfig) -> dict[str, Any]:
    modes = []
    for box, g in zip(cfg.modes, gains, strict=True):
        entry = g.to_json_dict()
        entry["box"] = {
            p: [float(box.lo[i]), float(box.hi[i])] for i, p in enumerate(cfg.names[: cfg.n])
        }
        modes.append(entry)
    return {
        "slpv_version": __version__,
        "config": str(cfg.path),
        "n": cfg.n,
        "m": cfg.m,
        "design": st.design,
        "delta_A": st.delta_a,
        "convention": "A: ones above the diagonal, last row [a0 ... a_{n-1}]; C = [1 0 ... 0]; "
        "observer z' = A(theta_hat) z + beta(theta_hat) u + L (y - C z)",
        "modes": modes,
    }

"""`slpv synth`: per-mode observer gains L(σ) from LMI (24) or the decay-rate design, verified."""

from __future__ import annotations

from typing import Any

from slpv_cli import __version__
from slpv_cli.config import Config
from slpv_cli.errors import ConfigError, InfeasibleError
from slpv_cli.lmi import LmiInfeasibleError, ObserverGain, design_decay, design_paper


def synth_settings(cfg: Config, design: str | None) -> dict[str, Any]:
    obs = cfg.raw.get("observer", {})
    chosen = design or obs.get("design", "paper")
    if chosen == "paper" and "delta_A" not in obs:
        raise ConfigError(
            f"{cfg.path}: observer.delta_A: required by the paper's design (LMI 24): the bound "
            "on ||A - A_hat|| the gains must tolerate"
        )
    return {
        "design": chosen,
        "delta_A": float(obs.get("delta_A", 0.0)),
        "kappa": float(obs.get("kappa", 100.0)),
        "mu": float(obs.get("mu", 1000.0)),
    }


def synthesize(cfg: Config, design: str | None) -> tuple[list[ObserverGain], dict[str, Any]]:
    """One verified gain per mode, in the config's mode order (raises LmiInfeasibleError)."""
    st = synth_settings(cfg, design)
    n = cfg.n
    gains = []
    failures: list[str] = []
    for box in cfg.modes:  # every mode, so the message covers all infeasible ones
        a_lo, a_hi = box.lo[:n], box.hi[:n]
        try:
            if st["design"] == "paper":
                gains.append(design_paper(box.name, a_lo, a_hi, st["delta_A"]))
            else:
                gains.append(
                    design_decay(
                        box.name, a_lo, a_hi, delta_a=st["delta_A"], kappa=st["kappa"], mu=st["mu"]
                    )
                )
        except LmiInfeasibleError as err:
            failures.append(str(err))
    if failures:
        raise InfeasibleError(f"{cfg.path}: " + " | ".join(failures))
    return gains, st


def gains_document(cfg: Config, gains: list[ObserverGain], st: dict[str, Any]) -> dict[str, Any]:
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
        "design": st["design"],
        "delta_A": st["delta_A"],
        "convention": "A: ones above the diagonal, last row [a0 ... a_{n-1}]; C = [1 0 ... 0]; "
        "observer z' = A(theta_hat) z + beta(theta_hat) u + L (y - C z)",
        "modes": modes,
    }

"""Sliding mode control, eq. (17): tau = Ks s + Ksat sat(s / phi), s = edot + lambda e (no model terms)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.controller import Controller, validate_gains

__all__ = ["SMC", "SMCGains"]


@dataclass(frozen=True)
class SMCGains:
    """Per-joint SMC gains: lam [1/s], ks [N m s/rad], ksat [N m], phi (boundary layer) [rad/s]."""

    lam: tuple[float, float, float]
    ks: tuple[float, float, float]
    ksat: tuple[float, float, float]
    phi: tuple[float, float, float]

    def __post_init__(self):
        validate_gains(self)
        if np.any(np.asarray(self.phi) <= 0):
            raise ValueError(f"phi must be > 0, got {self.phi}")


# Output of `python -m baselines.tune smc` (docs/controllers.md): nominal plant, no disturbance;
# grid point lam = 64 1/s, k = 23.78 1/s, sigma = 0.05.
SMC_GAINS = SMCGains(lam=(64.0, 64.0, 64.0), ks=(18.87, 16.48, 1.839), ksat=(1.0, 2.0, 0.5), phi=(0.1, 0.1, 0.1))
# `python -m baselines.tune --robot alpha5 smc`: lam = 64 1/s, k = 84.46 1/s, sigma = 0.05
ALPHA5_SMC_GAINS = SMCGains(lam=(64.0,) * 4, ks=(63.14, 11.02, 11.0, 2.167), ksat=(0.45,) * 4, phi=(0.1,) * 4)


class SMC(Controller):
    """Sliding mode control without model terms or disturbance compensation, as in the paper (eq. 17)."""

    gains_type = SMCGains
    default_gains = SMC_GAINS
    gains_by_arm = {"reach_alpha5": ALPHA5_SMC_GAINS}
    name = "SMC"

    def torque(self, parts):
        g = self.gains
        s = (parts["qd_ref"] - parts["qd"]) + np.asarray(g.lam) * (parts["q_ref"] - parts["q"])
        return np.asarray(g.ks) * s + np.asarray(g.ksat) * np.clip(s / np.asarray(g.phi), -1.0, 1.0)

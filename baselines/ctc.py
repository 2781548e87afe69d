"""Computed-torque control (inverse dynamics plus PD), with an opt-in disturbance observer.

CTC: tau = M(q) (qdd_d + Kd edot + Kp e) + n(q, qd), e = q_d - q, with the nominal model's M and
n = C(q, qd) qd + D(q, qd) + G(q). On the nominal plant the closed loop is the linear, decoupled
edd + Kd edot + Kp e = 0 on every joint. CTC+DOB subtracts the estimate d_hat of the lumped disturbance from the
observer of TSMC+DOB (:class:`~baselines.tsmc_dob.DisturbanceObserver`, L = alpha M^-1), so that a comparison of
CTC+DOB with TSMC+DOB separates the value of the observer from that of the terminal sliding surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.controller import Controller, validate_gains
from baselines.tsmc_dob import ObserverRows

__all__ = ["CTC", "CTCDOB", "CTCGains"]


@dataclass(frozen=True)
class CTCGains:
    """Gains of CTC, per joint, on the joint acceleration (the nominal M scales them to torques).

    Attributes:
        kp: position gain Kp [1/s^2].
        kd: rate gain Kd [1/s].
        alpha: observer parameter of CTC+DOB, L = alpha M^-1 [kg m^2/s] (Table II's 2, as TSMC+DOB; 0 switches
            the observer off; unused by CTC).
    """

    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    alpha: float = 2.0

    def __post_init__(self):
        validate_gains(self)


# Output of `python -m baselines.tune ctc` and `ctc_dob` (docs/controllers.md): nominal plant, no disturbance; a
# double closed-loop pole at -omega on every joint, Kp = omega^2, Kd = 2 omega, omega = 39.81 rad/s (both laws).
CTC_GAINS = CTCGains(kp=(1585.0, 1585.0, 1585.0), kd=(79.62, 79.62, 79.62))
CTC_DOB_GAINS = CTC_GAINS
# `python -m baselines.tune --robot alpha5 ctc ctc_dob`: omega = 63.10 rad/s (both laws)
ALPHA5_CTC_GAINS = CTCGains(kp=(3981.0,) * 4, kd=(126.2,) * 4)


class CTC(Controller):
    """Computed-torque control on the nominal model: inverse dynamics of a PD-corrected reference acceleration."""

    gains_type = CTCGains
    default_gains = CTC_GAINS
    gains_by_arm = {"reach_alpha5": ALPHA5_CTC_GAINS}
    name = "CTC"

    def acceleration(self, parts) -> np.ndarray:
        """The commanded acceleration qdd_d + Kd edot + Kp e, shape (N, n) [rad/s^2]."""
        g = self.gains
        e = parts["q_ref"] - parts["q"]
        edot = parts["qd_ref"] - parts["qd"]
        return parts["qdd_ref"] + np.asarray(g.kd) * edot + np.asarray(g.kp) * e

    def torque(self, parts):
        q, qd = parts["q"], parts["qd"]
        M = self.model.mass_matrix(q).reshape(-1, self.n_joints, self.n_joints)
        return np.einsum("nij,nj->ni", M, self.acceleration(parts)) + self.model.bias_torque(q, qd)


class CTCDOB(ObserverRows, CTC):
    """CTC minus the disturbance estimate of TSMC+DOB's observer: tau = M (qdd_d + Kd edot + Kp e) + n - d_hat."""

    default_gains = CTC_DOB_GAINS
    name = "CTC+DOB"

    def torque(self, parts):
        q, qd = parts["q"], parts["qd"]
        M = self.model.mass_matrix(q).reshape(-1, self.n_joints, self.n_joints)
        n = self.model.bias_torque(q, qd)
        d_hat = self._dob.update(M, n, qd)
        return np.einsum("nij,nj->ni", M, self.acceleration(parts)) + n - d_hat

    def _applied(self, tau: np.ndarray) -> None:
        self._dob.applied(tau)

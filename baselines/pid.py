"""PID with gravity compensation, eq. (16): tau = Kp e + Ki int(e) dt + Kd edot + G_nom(q), e = q_d - q."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.controller import Controller, validate_gains

__all__ = ["PID", "PIDGains"]


@dataclass(frozen=True)
class PIDGains:
    """Per-joint PID gains: kp [N m/rad], ki [N m/(rad s)], kd [N m s/rad]."""

    kp: tuple[float, float, float]
    ki: tuple[float, float, float]
    kd: tuple[float, float, float]

    def __post_init__(self):
        validate_gains(self)


# Output of `python -m baselines.tune pid` (docs/controllers.md): nominal plant, no disturbance;
# triple closed-loop pole at -omega, omega = 6.325 rad/s.
PID_GAINS = PIDGains(kp=(95.25, 83.17, 9.283), ki=(200.8, 175.3, 19.57), kd=(15.06, 13.15, 1.468))
# `python -m baselines.tune --robot alpha5 pid`: the same rule on the Alpha 5's two tasks; omega = 8.601 rad/s
ALPHA5_PID_GAINS = PIDGains(kp=(165.9, 28.95, 28.9, 5.693), ki=(475.6, 82.99, 82.86, 16.32),
                            kd=(19.29, 3.366, 3.36, 0.662))


class PID(Controller):
    """PID with gravity compensation from the nominal model (eq. 16); the integral restarts every episode."""

    gains_type = PIDGains
    default_gains = PID_GAINS
    gains_by_arm = {"reach_alpha5": ALPHA5_PID_GAINS}
    name = "PID"

    def _reset_rows(self, rows: np.ndarray) -> None:
        if getattr(self, "_integral", None) is None or self._integral.shape[0] != self._n:
            self._integral = np.zeros((self._n, self.n_joints))
        self._integral[rows] = 0.0

    def torque(self, parts):
        g = self.gains
        e = parts["q_ref"] - parts["q"]
        edot = parts["qd_ref"] - parts["qd"]
        self._integral += e * self.dt
        return (np.asarray(g.kp) * e + np.asarray(g.ki) * self._integral + np.asarray(g.kd) * edot
                + self.model.gravity_vector(parts["q"]))

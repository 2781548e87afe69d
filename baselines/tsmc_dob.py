"""Terminal sliding mode control with the acceleration-free disturbance observer, eqs. (11)-(15).

Surface (14): s = edot + gamma sig(e)^beta. Control (15): tau = M(q) (qdd_d + Ks sig(s)^beta) + n(q, qd) - d_hat,
with the nominal model's M and n = C qd + D(qd) + G (set ``nominal_terms=False`` for the paper's literal
(15) without n, which leaves gravity to the observer). Observer (11)-(13), for d = M qdd + n - tau (the
lumped disturbance, sign of eq. 10): d_hat = z + alpha qd, zdot = -L z + L (n - tau - alpha qd), which needs
L M = alpha I, i.e. L = alpha M(q)^-1 (docs/controllers.md); then d_hat_dot = L (d - d_hat) and the
estimation error decays at least at rate alpha / lambda_max(M). The paper's L = 0.1 M violates L M = alpha I.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.controller import Controller, sig, validate_gains
from uwmanip_gym import portable as pm

__all__ = ["DisturbanceObserver", "ObserverRows", "TSMCDOB", "TSMCDOBEq", "TSMCDOBGains"]


@dataclass(frozen=True)
class TSMCDOBGains:
    """Gains of TSMC+DOB. ks, alpha and beta are Table II's; gamma is tuned.

    Attributes:
        ks: reaching gain Ks [rad^(1-beta)/s^(2-beta)] (Table II: 10).
        gamma: surface gain [rad^(1-beta)/s].
        beta: power of the signed powers, 0 < beta < 1 (Table II: 0.75).
        alpha: observer parameter of xi(qd) = alpha qd, so that L = alpha M^-1 [kg m^2/s] (Table II: 2).
        nominal_terms: add the nominal C qd + D + G to (15) (True) or follow (15) literally (False).
        equivalent_term: add the surface's own derivative term gamma beta |e|^(beta-1) edot to the acceleration
            of (15), as in the standard terminal sliding mode law (the paper's (15) leaves it out; without it
            the state crosses the surface near e = 0 and overshoots). |e| is floored at ``e_floor``.
        e_floor: floor of |e| in that term, which is singular at e = 0 [rad].
    """

    ks: float = 10.0
    gamma: tuple[float, float, float] = (6.229, 6.229, 6.229)
    beta: float = 0.75
    alpha: float = 2.0
    nominal_terms: bool = True
    equivalent_term: bool = False
    e_floor: float = 1e-3

    def __post_init__(self):
        validate_gains(self)
        if not 0.0 < self.beta < 1.0:
            raise ValueError(f"beta must be in (0, 1), got {self.beta}")
        if not self.e_floor > 0.0:
            raise ValueError(f"e_floor must be > 0, got {self.e_floor}")


# gamma from `python -m baselines.tune tsmc_dob` (docs/controllers.md): nominal plant, no disturbance.
TSMCDOB_GAINS = TSMCDOBGains(gamma=(6.229, 6.229, 6.229))
# `python -m baselines.tune --robot alpha5 tsmc_dob tsmc_dob_eq`: the same rule on the Alpha 5's two tasks (the law
# with the equivalent term at the grid's largest gamma, 20)
ALPHA5_TSMCDOB_GAINS = TSMCDOBGains(gamma=(2.449,) * 4)
ALPHA5_TSMCDOB_EQ_GAINS = TSMCDOBGains(gamma=(20.0,) * 4, equivalent_term=True)


class DisturbanceObserver:
    """The acceleration-free disturbance observer (11)-(13) with L = alpha M(q)^-1, one state per row of a batch.

    It estimates the lumped disturbance d = M qdd + n - tau from q, qd and the applied torque alone:
    d_hat = z + alpha qd, zdot = -L z + L (n - tau - alpha qd). Each control period :meth:`update` takes one
    backward-Euler step of z (stable for every alpha), using the torque applied in the last period
    (:meth:`applied`); a row that starts an episode (:meth:`reset_rows`) starts from d_hat = 0. TSMC+DOB, CTC+DOB
    and NMPC+DOB share it, so their estimates are the same function of the same measurements.

    Args:
        alpha: observer parameter of xi(qd) = alpha qd [kg m^2/s] (>= 0; 0 switches the observer off: d_hat = 0).
        dt: control period [s].
        joints: the arm's joint count.
    """

    def __init__(self, alpha: float, dt: float, joints: int = 3):
        if not (np.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"observer alpha must be finite and >= 0, got {alpha!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"observer dt must be finite and > 0, got {dt!r}")
        self.alpha = float(alpha)
        self.dt = float(dt)
        self.joints = int(joints)
        self._n = -1

    def reset_rows(self, n: int, rows: np.ndarray) -> None:
        """Size the state for a batch of n rows (clearing all on a new size) and restart the given rows."""
        if n != self._n:
            self._n = n
            j = self.joints
            self._z = np.zeros((n, j))
            self._tau_prev = np.zeros((n, j))
            self._fresh = np.ones(n, dtype=bool)
            self._d_hat = np.zeros((n, j))
        self._fresh[rows] = True
        self._d_hat[rows] = 0.0

    @property
    def estimate(self) -> np.ndarray:
        """The current estimate d_hat [N m], shape (N, n) (a copy)."""
        return self._d_hat.copy()

    def update(self, M: np.ndarray, n: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Advance the observer to the current measurement and return d_hat, shape (N, n).

        Args:
            M: nominal mass matrices M(q), shape (N, n, n).
            n: nominal C(q, qd) qd + D(q, qd) + G(q) (zeros for TSMC's literal (15)), shape (N, n).
            qd: joint rates, shape (N, n).
        """
        alpha = self.alpha
        # a fresh episode starts with d_hat = 0; otherwise one backward-Euler step of zdot = -L z + L u with
        # L = alpha M^-1, u = n - tau_prev - alpha qd, i.e. (M + alpha dt I) z+ = M z + alpha dt u
        fresh = self._fresh
        z_start = -alpha * qd
        u = n - self._tau_prev - alpha * qd
        rhs = np.einsum("nij,nj->ni", M, self._z) + alpha * self.dt * u
        # a fixed-order elimination: LAPACK's solve rounds by the CPU's OpenBLAS kernel
        z_next = pm.solve(np.ascontiguousarray(M + alpha * self.dt * np.eye(self.joints)), rhs, np.empty_like(rhs))
        self._z = np.where(fresh[:, None], z_start, z_next)
        self._fresh[:] = False
        self._d_hat = self._z + alpha * qd
        return self._d_hat

    def applied(self, tau: np.ndarray) -> None:
        """Told the torque actually applied in this period (after saturation), shape (N, n)."""
        self._tau_prev = tau


class ObserverRows:
    """A controller's :class:`DisturbanceObserver` (gain ``gains.alpha``), its rows cleared with the controller's;
    mixed in before the controller class (TSMC+DOB, CTC+DOB)."""

    def _reset_rows(self, rows: np.ndarray) -> None:
        if getattr(self, "_dob", None) is None:
            self._dob = DisturbanceObserver(self.gains.alpha, self.dt, self.n_joints)
        self._dob.reset_rows(self._n, rows)

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """The observer's current estimate d_hat of the lumped disturbance [N m], shape (N, n)."""
        return self._dob.estimate


class TSMCDOB(ObserverRows, Controller):
    """TSMC (14)-(15) with the disturbance observer (11)-(13), on the nominal model only."""

    gains_type = TSMCDOBGains
    default_gains = TSMCDOB_GAINS
    gains_by_arm = {"reach_alpha5": ALPHA5_TSMCDOB_GAINS}
    name = "TSMC+DOB"


    def _nominal_terms(self, q, qd) -> np.ndarray:
        if not self.gains.nominal_terms:
            return np.zeros_like(q)
        m = self.model
        return m.bias_torque(q, qd)                 # C(q, qd) qd + D(q, qd) + G(q) of the nominal model

    def torque(self, parts):
        g = self.gains
        q, qd = parts["q"], parts["qd"]
        M = self.model.mass_matrix(q).reshape(-1, self.n_joints, self.n_joints)
        n = self._nominal_terms(q, qd)
        d_hat = self._dob.update(M, n, qd)
        e = parts["q_ref"] - q
        edot = parts["qd_ref"] - qd
        gamma = np.asarray(g.gamma)
        s = edot + gamma * sig(e, g.beta)
        v = parts["qdd_ref"] + g.ks * sig(s, g.beta)
        if g.equivalent_term:
            v = v + gamma * g.beta * pm.power_array(np.maximum(np.abs(e), g.e_floor), g.beta - 1.0) * edot
        return np.einsum("nij,nj->ni", M, v) + n - d_hat

    def _applied(self, tau: np.ndarray) -> None:
        self._dob.applied(tau)


# gamma from `python -m baselines.tune tsmc_dob_eq`: the same procedure, for the law with the equivalent term.
TSMCDOB_EQ_GAINS = TSMCDOBGains(gamma=(15.84, 15.84, 15.84), equivalent_term=True)


class TSMCDOBEq(TSMCDOB):
    """TSMC+DOB with the standard equivalent-control term of the terminal surface (not the paper's (15))."""

    default_gains = TSMCDOB_EQ_GAINS
    gains_by_arm = {"reach_alpha5": ALPHA5_TSMCDOB_EQ_GAINS}
    name = "TSMC+DOB+eq"

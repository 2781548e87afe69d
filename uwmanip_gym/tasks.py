"""The paper's tasks (Tables III and IV) and their randomised variants.

A task turns into the reference q_d(t), qd_d(t), qdd_d(t) that the env observes. Set-point tasks hold q_f; path
tasks move the tip along an ellipse p(t) = c + A sin(w t + phi) + B cos(w t + phi), whose joint reference comes
from the inverse kinematics with the analytic rates qd_d = J^-1 pd and qdd_d = J^-1 (pdd - Jdot qd_d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uwmanip_gym import _kernels as K
from uwmanip_gym.model import ELBOW_BRANCHES, ArmModel

__all__ = ["PAPER_POSITIONING", "PATH_READINGS", "PathTask", "SetpointTask", "paper_path", "random_path",
           "random_setpoint"]

PATH_READINGS = ("shoulder", "literal")


def _triple(name: str, v) -> tuple[float, float, float]:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class SetpointTask:
    """Move from rest at q0 to the set-point qf [rad] (Table III)."""

    q0: tuple[float, float, float]
    qf: tuple[float, float, float]
    duration: float = 5.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", _triple("q0", self.q0))
        object.__setattr__(self, "qf", _triple("qf", self.qf))

    def vector(self, model: ArmModel) -> np.ndarray:
        v = np.zeros(K.N_TASK)
        v[K.T_KIND] = 0.0
        v[K.T_QF:K.T_QF + 3] = self.qf
        return v

    def initial_q(self, model: ArmModel) -> np.ndarray:
        return np.array(self.q0)


@dataclass(frozen=True)
class PathTask:
    """Track the tip path p(t) = center + axis_sin sin(omega t + phase) + axis_cos cos(omega t + phase) [m],
    starting at rest on the path. ``clip`` projects unreachable points onto the workspace boundary."""

    center: tuple[float, float, float]
    axis_sin: tuple[float, float, float]
    axis_cos: tuple[float, float, float]
    omega: float
    phase: float = 0.0
    elbow: str = "down"
    clip: bool = False
    duration: float = 7.0

    def __post_init__(self) -> None:
        for name in ("center", "axis_sin", "axis_cos"):
            object.__setattr__(self, name, _triple(name, getattr(self, name)))
        if self.elbow not in ELBOW_BRANCHES:
            raise ValueError(f"elbow must be one of {sorted(ELBOW_BRANCHES)}, got {self.elbow!r}")
        if not (math.isfinite(self.omega) and math.isfinite(self.phase)):
            raise ValueError("omega and phase must be finite")

    def position(self, t) -> np.ndarray:
        """Desired tip position(s) at time(s) t, shape (..., 3) [m]."""
        ph = self.omega * np.asarray(t, dtype=float)[..., None] + self.phase
        return np.asarray(self.center) + np.sin(ph) * self.axis_sin + np.cos(ph) * self.axis_cos

    def vector(self, model: ArmModel) -> np.ndarray:
        v = np.zeros(K.N_TASK)
        v[K.T_KIND] = 1.0
        v[K.T_C:K.T_C + 3] = self.center
        v[K.T_A:K.T_A + 3] = self.axis_sin
        v[K.T_B:K.T_B + 3] = self.axis_cos
        v[K.T_OMEGA] = self.omega
        v[K.T_PHASE] = self.phase
        v[K.T_ELBOW] = ELBOW_BRANCHES[self.elbow]
        v[K.T_CLIP] = float(self.clip)
        v[K.T_AZ] = math.atan2(self.center[1], self.center[0])
        if not self.clip:
            # fail at construction, not mid-episode, when the path leaves the workspace
            model.ik(self.position(np.linspace(0.0, self.duration, 64)), self.elbow)
        return v

    def initial_q(self, model: ArmModel) -> np.ndarray:
        ref = np.empty(9)
        K.reference(model.coefficients, self.vector(model), 0.0, ref, np.empty(3))
        return ref[:3]


PAPER_POSITIONING = SetpointTask(q0=(0.5, -0.8, 1.8), qf=(math.pi / 2, math.pi / 6, math.pi / 4), duration=5.0)


def paper_path(reading: str = "shoulder", d1: float = 0.5) -> PathTask:
    """The tracking path of Table IV, 7 s from rest.

    Args:
        reading: ``"shoulder"`` (default) measures the paper's z from the shoulder, z = d1 + 0.1 + 0.2 sin(0.1 t):
            the whole path is reachable. ``"literal"`` takes z in the base frame: the first 2.26 s lie outside
            the workspace (by up to 7 mm); points beyond 0.999 of the reach are projected onto that shell (so the
            reference is clipped until t = 2.46 s), where the arm is almost stretched out (q3 = 0.09 rad).
        d1: column height [m].
    """
    if reading not in PATH_READINGS:
        raise ValueError(f"path must be one of {PATH_READINGS}, got {reading!r}")
    z0 = 0.1 + (d1 if reading == "shoulder" else 0.0)
    return PathTask(center=(0.3, 0.3, z0), axis_sin=(0.2, 0.0, 0.2), axis_cos=(0.0, 0.2, 0.0), omega=0.1,
                    clip=reading == "literal", duration=7.0)


# ---- randomised variants (for RL training) --------------------------------------------------------------------
SETPOINT_BOX = np.array([[-math.pi, math.pi], [-1.0, 1.2], [0.3, 2.3]])   # q3 >= 0.3: away from the singularity


def random_setpoint(rng: np.random.Generator, duration: float = 5.0) -> SetpointTask:
    """Start and goal drawn uniformly in SETPOINT_BOX (elbow-down branch, |q3| >= 0.3 rad)."""
    q0 = rng.uniform(SETPOINT_BOX[:, 0], SETPOINT_BOX[:, 1])
    qf = rng.uniform(SETPOINT_BOX[:, 0], SETPOINT_BOX[:, 1])
    return SetpointTask(q0=tuple(q0), qf=tuple(qf), duration=duration)


def random_path(rng: np.random.Generator, model: ArmModel, duration: float = 7.0, max_tries: int = 1000,
                ) -> PathTask:
    """An ellipse of random centre, size, orientation and speed whose whole loop stays in the workspace with a
    margin: 0.05 m inside the outer reach (so q3 stays away from the stretched-out singularity), 0.08 m outside
    the inner reach, 0.1 m from the joint-1 axis, and within 120 degrees of the centre's azimuth."""
    d1, L2, L3 = model.params.lengths
    outer = L2 + L3 - 0.05
    inner = abs(L2 - L3) + 0.08
    s = np.linspace(0.0, 2.0 * math.pi, 129)
    for _ in range(max_tries):
        az = rng.uniform(-math.pi, math.pi)
        rad = rng.uniform(0.25, 0.5)
        center = np.array([rad * math.cos(az), rad * math.sin(az), d1 + rng.uniform(-0.25, 0.25)])
        basis, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        a_sin = basis[:, 0] * rng.uniform(0.05, 0.2)
        a_cos = basis[:, 1] * rng.uniform(0.05, 0.2)
        pts = center + np.sin(s)[:, None] * a_sin + np.cos(s)[:, None] * a_cos
        dist = np.linalg.norm(pts - np.array([0.0, 0.0, d1]), axis=1)
        horiz = np.hypot(pts[:, 0], pts[:, 1])
        dev = np.abs(np.angle(np.exp(1j * (np.arctan2(pts[:, 1], pts[:, 0]) - az))))
        if dist.max() < outer and dist.min() > inner and horiz.min() > 0.1 and dev.max() < 2 * math.pi / 3:
            return PathTask(center=tuple(center), axis_sin=tuple(a_sin), axis_cos=tuple(a_cos),
                            omega=float(rng.uniform(0.1, 1.0)), phase=float(rng.uniform(0, 2 * math.pi)),
                            duration=duration)
    raise RuntimeError(f"no admissible random path found in {max_tries} tries")

"""The paper's tasks (Tables III and IV) and their randomised variants.

A task turns into the reference q_d(t), qd_d(t), qdd_d(t) that the env observes. Set-point tasks hold q_f; path
tasks move the tip along an ellipse p(t) = c + A sin(w t + phi) + B cos(w t + phi), whose joint reference comes
from the inverse kinematics with the analytic rates qd_d = J^-1 pd and qdd_d = J^-1 (pdd - Jdot qd_d).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from uwmanip_gym import _kernels as K
from uwmanip_gym import portable as pm
from uwmanip_gym.layouts import TASK, TASK_PATH, TASK_SETPOINT, new_buffer
from uwmanip_gym.model import ELBOW_BRANCHES, ArmModel
from uwmanip_gym.validation import check_choice, check_flag, check_int, check_real, check_reals

__all__ = ["PAPER_POSITIONING", "PATH_READINGS", "PathTask", "SetpointTask", "paper_path", "random_path",
           "random_setpoint"]

PATH_READINGS = ("shoulder", "literal")
MAX_DURATION = 1e4           # longest task [s]
MAX_JOINT_TARGET = 100.0     # largest |q0|, |qf| of a set-point task [rad] (the state diverges beyond 1000 rad)
MAX_PATH_SIZE = 10.0         # largest |component| of a path's centre and axes [m]
MAX_OMEGA = 10.0             # largest |omega| of a path [rad/s]
# A path's reference must stay this far from the arm's singularities (where the joint rates of a tip motion are
# unbounded) and its joint rates and accelerations below REFERENCE_LIMIT, so that the observation stays finite and
# inside its space (whose bound is ten times larger). The stretched-out shell is K.REACH_MARGIN inside the reach.
AXIS_MARGIN = 0.01           # distance of the tip from joint 1's axis [m]
INNER_MARGIN = 0.01          # distance outside the inner reach |L2 - L3| [m]
REFERENCE_LIMIT = 1e3        # bound of |q_d|, |qd_d|, |qdd_d| [rad, rad/s, rad/s^2]
SAMPLE_SPACING = 1e-3        # distance between the checked points of a path [m]
MAX_SAMPLES = 200_000
_CHECKED: set = set()        # (PathTask, ArmParams) pairs that passed check_reference (both are frozen)


def _triple(name: str, v, bound: float) -> tuple[float, float, float]:
    return check_reals(name, v, 3, -bound, bound)


@dataclass(frozen=True)
class SetpointTask:
    """Move from rest at q0 to the set-point qf [rad] (Table III)."""

    q0: tuple[float, float, float]
    qf: tuple[float, float, float]
    duration: float = 5.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", _triple("SetpointTask.q0", self.q0, MAX_JOINT_TARGET))
        object.__setattr__(self, "qf", _triple("SetpointTask.qf", self.qf, MAX_JOINT_TARGET))
        object.__setattr__(self, "duration", check_real("SetpointTask.duration", self.duration, 0.0, MAX_DURATION,
                                                        lo_open=True))

    def vector(self, model: ArmModel) -> np.ndarray:
        """The task as the float64 buffer of a :data:`~uwmanip_gym.layouts.TASK` record (the kernels' form)."""
        buf = new_buffer(TASK)
        v = buf.view(TASK)[0]
        v["kind"] = TASK_SETPOINT
        v["qf"] = self.qf
        return buf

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
            object.__setattr__(self, name, _triple(f"PathTask.{name}", getattr(self, name), MAX_PATH_SIZE))
        object.__setattr__(self, "omega", check_real("PathTask.omega", self.omega, -MAX_OMEGA, MAX_OMEGA))
        object.__setattr__(self, "phase", check_real("PathTask.phase", self.phase))
        check_choice("PathTask.elbow", self.elbow, sorted(ELBOW_BRANCHES))
        object.__setattr__(self, "clip", check_flag("PathTask.clip", self.clip))
        object.__setattr__(self, "duration", check_real("PathTask.duration", self.duration, 0.0, MAX_DURATION,
                                                        lo_open=True))

    def position(self, t) -> np.ndarray:
        """Desired tip position(s) at time(s) t, shape (..., 3) [m]."""
        ph = self.omega * np.asarray(t, dtype=float)[..., None] + self.phase
        return np.asarray(self.center) + np.sin(ph) * self.axis_sin + np.cos(ph) * self.axis_cos

    def vector(self, model: ArmModel) -> np.ndarray:
        """The task as the float64 buffer of a :data:`~uwmanip_gym.layouts.TASK` record (the kernels' form)."""
        buf = new_buffer(TASK)
        v = buf.view(TASK)[0]
        v["kind"] = TASK_PATH
        v["center"] = self.center
        v["axis_sin"] = self.axis_sin
        v["axis_cos"] = self.axis_cos
        v["omega"] = self.omega
        v["phase"] = self.phase
        v["elbow"] = ELBOW_BRANCHES[self.elbow]
        v["clip"] = self.clip
        v["azimuth"] = pm.atan2(self.center[1], self.center[0])
        if not self.clip:
            # fail at construction, not mid-episode, when the path leaves the workspace
            model.ik(self.position(np.linspace(0.0, self.duration, 64)), self.elbow)
        return buf

    def initial_q(self, model: ArmModel) -> np.ndarray:
        q_ref = np.empty(3)
        K.flat_reference(model.coefficients, self.vector(model), 0.0, q_ref, np.empty(3), np.empty(3), np.empty(3))
        return q_ref

    def check_reference(self, model: ArmModel) -> None:
        """Raise ValueError unless the reference stays away from the arm's singularities and bounded.

        The tip (after projection when ``clip``) must keep AXIS_MARGIN from joint 1's axis and INNER_MARGIN
        outside the inner reach, and without ``clip`` stay inside the stretched-out shell; then the joint
        reference is smooth, and its samples must stay below REFERENCE_LIMIT. The points are checked
        SAMPLE_SPACING apart (further for huge paths: at most MAX_SAMPLES points), and the distances allow for
        the largest motion between two of them. The reference is periodic, so one period covers a longer task.
        The env runs this when it is made (once per task and arm in a process: the result is kept).
        """
        if (self, model.params) in _CHECKED:
            return
        d1, L2, L3 = model.params.lengths
        shell = (L2 + L3) * (1.0 - K.REACH_MARGIN)
        size = float(np.linalg.norm(self.axis_sin) + np.linalg.norm(self.axis_cos))   # bounds |dp/dphase|
        span = min(abs(self.omega) * self.duration, 2.0 * math.pi)                   # phase swept
        n = int(min(max(math.ceil(size * span / SAMPLE_SPACING) + 1, 256), MAX_SAMPLES))
        s = self.phase + math.copysign(1.0, self.omega) * np.linspace(0.0, span, n)
        p = np.asarray(self.center) + np.sin(s)[:, None] * self.axis_sin + np.cos(s)[:, None] * self.axis_cos
        rel = p - np.array([0.0, 0.0, d1])
        dist = np.linalg.norm(rel, axis=1)
        if self.clip:                                   # the kernel projects these points onto the shell
            far = dist > shell
            rel[far] *= (shell / dist[far])[:, None]
            dist = np.minimum(dist, shell)
        slack = 0.5 * size * span / (n - 1)             # largest change of a distance between two samples
        t = (s - self.phase) / self.omega if self.omega != 0.0 else np.zeros(n)
        horiz = np.hypot(rel[:, 0], rel[:, 1])
        checks = (
            (horiz - slack < AXIS_MARGIN, f"comes within {AXIS_MARGIN} m of joint 1's axis"),
            (dist - slack < abs(L2 - L3) + INNER_MARGIN, f"comes within {INNER_MARGIN} m of the inner reach "
                                                         f"{abs(L2 - L3):g} m"),
            ((dist + slack > shell) & (not self.clip), f"comes within {K.REACH_MARGIN:g} of the full reach "
                                                         f"{L2 + L3:g} m (pass clip=True to project it)"),
        )
        for bad, what in checks:
            if bad.any():
                raise ValueError(f"the path {self} {what} at t = {t[np.argmax(bad)]:.4g} s, where the joint "
                                 f"reference is singular")
        vector, coef = self.vector(model), model.coefficients
        ref, ee = np.empty((3, 3)), np.empty(3)
        worst = 0.0
        for tk in t[:: max(1, n // 4096)]:
            K.flat_reference(coef, vector, float(tk), ref[0], ref[1], ref[2], ee)
            worst = max(worst, float(np.max(np.abs(ref))))
            if not worst <= REFERENCE_LIMIT:             # also catches NaN
                raise ValueError(f"the path {self} needs joint rates or accelerations beyond {REFERENCE_LIMIT:g} "
                                 f"(rad/s, rad/s^2) at t = {tk:.4g} s: make it slower or keep it away from the "
                                 f"arm's singularities")
        if len(_CHECKED) >= 1024:
            _CHECKED.clear()
        _CHECKED.add((self, model.params))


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
    check_choice("path", reading, PATH_READINGS)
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


def _dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _householder_pair(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The first two columns of Q in the QR decomposition g = QR of a 3x3 matrix, signed as LAPACK's Householder
    QR signs them (``numpy.linalg.qr``: each reflection maps its column onto -sign(diagonal) times its norm), but
    computed in one fixed order of IEEE operations, so that they are the same on every CPU (LAPACK's last bits
    depend on the OpenBLAS kernel the CPU selects). Gram-Schmidt gives the directions; the signs follow from the
    first reflection H1 = I - 2 u u^T / (u^T u), u = a1 - beta1 e1."""
    a1 = [float(x) for x in g[:, 0]]
    a2 = [float(x) for x in g[:, 1]]
    n1 = math.sqrt(_dot3(a1, a1))
    if a1[1] == 0.0 and a1[2] == 0.0:             # nothing to reflect: LAPACK leaves the column (H1 = I)
        beta1, h2 = a1[0], a2
    else:
        beta1 = -n1 if a1[0] >= 0.0 else n1
        u = [a1[0] - beta1, a1[1], a1[2]]
        f = 2.0 * _dot3(u, a2) / _dot3(u, u)
        h2 = [a2[i] - f * u[i] for i in range(3)]   # H1 a2: its rows 1, 2 are what the second reflection sees
    q1 = [x / beta1 for x in a1]
    r12 = _dot3(q1, a2)
    w = [a2[i] - r12 * q1[i] for i in range(3)]
    n2 = math.sqrt(_dot3(w, w))
    beta2 = h2[1] if h2[2] == 0.0 else (-n2 if h2[1] >= 0.0 else n2)
    return np.array(q1), np.array([x / beta2 for x in w])


@functools.cache
def _loop() -> tuple[np.ndarray, np.ndarray]:
    """sin and cos of the phases of a random path's loop that are checked (129 points), as columns; computed on
    first use, so that importing the package compiles nothing."""
    s = np.linspace(0.0, 2.0 * math.pi, 129)
    out = pm.sin_array(s)[:, None], pm.cos_array(s)[:, None]
    for a in out:
        a.setflags(write=False)
    return out


def random_path(rng: np.random.Generator, model: ArmModel, duration: float = 7.0, max_tries: int = 1000,
                ) -> PathTask:
    """An ellipse of random centre, size, orientation and speed whose whole loop stays in the workspace with a
    margin: 0.05 m inside the outer reach (so q3 stays away from the stretched-out singularity), 0.08 m outside
    the inner reach, 0.1 m from the joint-1 axis, and within 120 degrees of the centre's azimuth.

    Only the generator's draws and IEEE arithmetic decide it (:mod:`uwmanip_gym.portable`, no LAPACK and no numpy
    ufunc with CPU-specific loops), so a seed gives the same path to the last bit on every machine."""
    check_int("max_tries", max_tries, 1, 10 ** 6)
    d1, L2, L3 = model.params.lengths
    outer = L2 + L3 - 0.05
    inner = abs(L2 - L3) + 0.08
    loop_sin, loop_cos = _loop()
    for _ in range(max_tries):
        az = rng.uniform(-math.pi, math.pi)
        rad = rng.uniform(0.25, 0.5)
        cos_az, sin_az = pm.cos(az), pm.sin(az)
        center = np.array([rad * cos_az, rad * sin_az, d1 + rng.uniform(-0.25, 0.25)])
        q1, q2 = _householder_pair(rng.normal(size=(3, 3)))
        a_sin = q1 * rng.uniform(0.05, 0.2)
        a_cos = q2 * rng.uniform(0.05, 0.2)
        pts = center + loop_sin * a_sin + loop_cos * a_cos
        x, y, h = pts[:, 0], pts[:, 1], pts[:, 2] - d1
        dist = np.sqrt(x * x + y * y + h * h)
        horiz = np.sqrt(x * x + y * y)
        # within 120 degrees of the centre's azimuth: cos(deviation) = (x cos az + y sin az) / horiz > -1/2
        ahead = x * cos_az + y * sin_az > -0.5 * horiz
        if dist.max() < outer and dist.min() > inner and horiz.min() > 0.1 and ahead.all():
            return PathTask(center=tuple(center), axis_sin=tuple(a_sin), axis_cos=tuple(a_cos),
                            omega=float(rng.uniform(0.1, 1.0)), phase=float(rng.uniform(0, 2 * math.pi)),
                            duration=duration)
    raise RuntimeError(f"no admissible random path found in {max_tries} tries")

"""Tasks of any arm (:class:`~uwmanip_gym.arms.spec.ArmSpec`): a set-point move and a tip path, as the paper's two.

A task becomes the reference q_d(t), qd_d(t), qdd_d(t) that an env observes, through the compiled kernel
:mod:`uwmanip_gym._arm_reference` that reads the task's :data:`~uwmanip_gym.layouts.ARM_TASK` record
(:meth:`ArmSetpoint.vector`, :meth:`ArmPath.vector`):

- :class:`ArmSetpoint` starts at rest at q0 and holds q_d = q_f (Table III of the paper);
- :class:`ArmPath` starts at rest on the path and moves the tip along p(t) = c + A sin(w t + phi) + B cos(w t +
  phi) (Table IV) with three of the arm's joints (``moving``); the others hold their posture. The moving joints'
  reference solves the inverse kinematics by Newton's method at every step, warm-started from the step before,
  so it follows the branch of its start; the start itself is found from ``posture`` (damped least squares, then
  Newton), which picks the branch. Rates are analytic: qd_d = J_m^-1 pdot, qdd_d = J_m^-1 (pddot - Jdot qd_d).

:meth:`ArmPath.check_reference` walks the whole reference at fine steps and refuses a path that leaves the reach,
the joint ranges or speed limits, comes near a singularity of J_m or needs large accelerations.
:func:`random_arm_setpoint` and :func:`random_arm_path` draw tasks for training; :func:`alpha5_positioning` and
:func:`alpha5_path` are the Reach Alpha 5's versions of the paper's two tasks. Everything that decides a task is
IEEE arithmetic and :mod:`uwmanip_gym.portable` (no LAPACK), so a seed gives the same task on every CPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from uwmanip_gym import _arm_reference as K
from uwmanip_gym import portable as pm
from uwmanip_gym.arms.model import SerialArmModel
from uwmanip_gym.arms.spec import MAX_JOINTS
from uwmanip_gym.layouts import ARM_TASK, TASK_PATH, TASK_SETPOINT, new_buffer
from uwmanip_gym.validation import check_int, check_real, check_reals

__all__ = ["ALPHA5_WORK_POSE", "ArmPath", "ArmReference", "ArmSetpoint", "ArmTask", "ReferenceCheck",
           "alpha5_path", "alpha5_positioning", "random_arm_path", "random_arm_setpoint"]

MAX_DURATION = 1e4           # longest task [s]
MAX_JOINT_TARGET = 100.0     # largest |q| of a set-point or posture [rad]
MAX_PATH_SIZE = 10.0         # largest |component| of a path's centre and axes [m]
MAX_OMEGA = 10.0             # largest |omega| of a path [rad/s]
START_TOL = 1e-9             # [m] the path's start must be reached this closely
# check_reference's defaults: every sample of the reference must keep J_m's smallest singular value (the least
# tip motion per radian of the moving joints) above SIGMA_MARGIN, as tasks.py keeps the paper arm's tip 0.01 m
# from its singular places, and |qdd_d| below QDD_LIMIT
SIGMA_MARGIN = 0.01          # [m/rad]
QDD_LIMIT = 10.0             # [rad/s^2]
CHECK_DT = 1e-3              # [s] the step of the walk along the reference
MAX_CHECK_STEPS = 1_000_000  # the walk's steps at most (a longer task is walked at a longer step)
# random tasks: LIMIT_MARGIN inside the joint ranges (a quarter of a range narrower than 4 LIMIT_MARGIN), set-point
# moves of at most SETPOINT_SPEED_FRACTION of what the speed limit covers in the duration, paths of semi-axes
# PATH_SIZE times the arm's reach, |omega| in OMEGA_RANGE and below PATH_SPEED_FRACTION of what the speed
# limits allow, J_m's smallest singular value above RANDOM_SIGMA_MARGIN
LIMIT_MARGIN = 0.1           # [rad]
SETPOINT_SPEED_FRACTION = 0.4
PATH_SIZE = (0.05, 0.2)
OMEGA_RANGE = (0.1, 1.0)     # [rad/s]
PATH_SPEED_FRACTION = 0.8
RANDOM_SIGMA_MARGIN = 0.02   # [m/rad]
_CACHE_SIZE = 1024
_STARTS: dict = {}           # (ArmPath, ArmSpec) -> q_start
_CHECKED: dict = {}          # (ArmPath, ArmSpec, settings) -> ReferenceCheck


def _joints(name: str, value, bound: float = MAX_JOINT_TARGET) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a sequence of joint angles [rad], got {value!r}")
    n = len(value)
    if not 1 <= n <= MAX_JOINTS:
        raise ValueError(f"{name} must have 1 to {MAX_JOINTS} entries (one per joint), got {n}: {value!r}")
    return check_reals(name, value, n, -bound, bound)


def _duration(name: str, value) -> float:
    return check_real(name, value, 0.0, MAX_DURATION, lo_open=True)


def _limits(model: SerialArmModel) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([j.lower for j in model.spec.joints], dtype=np.float64),
            np.array([j.upper for j in model.spec.joints], dtype=np.float64))


def _check_model(model) -> None:
    if not isinstance(model, SerialArmModel):
        raise TypeError(f"a task of an arm needs a SerialArmModel, got {type(model).__name__}")


def _check_within(who: str, what: str, q: tuple[float, ...], model: SerialArmModel) -> None:
    """ValueError unless q has one entry per joint of the model, each within its joint's range."""
    spec = model.spec
    if len(q) != spec.n_joints:
        raise ValueError(f"{who}.{what} has {len(q)} entries but {spec.name!r} has {spec.n_joints} joints")
    for i, (x, joint) in enumerate(zip(q, spec.joints)):
        if not joint.lower <= x <= joint.upper:
            by = joint.lower - x if x < joint.lower else x - joint.upper
            raise ValueError(f"{who}.{what}[{i}] = {x:g} rad is outside the range [{joint.lower:g}, "
                             f"{joint.upper:g}] of joint {joint.name!r} of {spec.name!r} (by {by:.3g} rad)")


def _remember(cache: dict, key, value):
    if len(cache) >= _CACHE_SIZE:
        cache.clear()
    cache[key] = value
    return value


class ArmReference(NamedTuple):
    """The reference along a sequence of times: q, qd, qdd (K, n) [rad, rad/s, rad/s^2], the desired tip ee
    (K, 3) [m] and whether each solve converged, ok (K,)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    ee: np.ndarray
    ok: np.ndarray


def _reference(model: SerialArmModel, vector: np.ndarray, times, q0: np.ndarray) -> ArmReference:
    times = np.ascontiguousarray(times, dtype=np.float64).reshape(-1)
    k, n = len(times), model.n_joints
    out = ArmReference(np.empty((k, n)), np.empty((k, n)), np.empty((k, n)), np.empty((k, 3)),
                       np.empty(k, dtype=np.bool_))
    K.batch_path_reference(model.coefficients, vector, times, np.ascontiguousarray(q0, dtype=np.float64), *out)
    return out


@dataclass(frozen=True)
class ArmSetpoint:
    """Move from rest at q0 to the set-point qf [rad] (one entry per joint; Table III of the paper).

    Args:
        q0: the start, at rest [rad].
        qf: the set-point, held as q_d from t = 0 [rad].
        duration: the task's length [s].
    """

    q0: tuple[float, ...]
    qf: tuple[float, ...]
    duration: float = 5.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "q0", _joints("ArmSetpoint.q0", self.q0))
        set_(self, "qf", _joints("ArmSetpoint.qf", self.qf))
        if len(self.q0) != len(self.qf):
            raise ValueError(f"ArmSetpoint.q0 and qf must have the same length, got {len(self.q0)} and "
                             f"{len(self.qf)}")
        set_(self, "duration", _duration("ArmSetpoint.duration", self.duration))

    def _check(self, model: SerialArmModel) -> None:
        _check_model(model)
        _check_within("ArmSetpoint", "q0", self.q0, model)
        _check_within("ArmSetpoint", "qf", self.qf, model)

    def vector(self, model: SerialArmModel) -> np.ndarray:
        """The task as the float64 buffer of an :data:`~uwmanip_gym.layouts.ARM_TASK` record (the kernel's form).

        Raises:
            ValueError: q0 or qf has not one entry per joint, or leaves a joint's range.
        """
        self._check(model)
        buf = new_buffer(ARM_TASK)
        v = buf.view(ARM_TASK)[0]
        v["kind"] = TASK_SETPOINT
        v["qf"][:len(self.qf)] = self.qf
        v["moving"] = (0, 1, 2)
        v["q_start"][:len(self.qf)] = self.qf
        return buf

    def initial_q(self, model: SerialArmModel) -> np.ndarray:
        """The start q0 (n,) [rad]."""
        self._check(model)
        return np.array(self.q0)

    def reference(self, model: SerialArmModel, times) -> ArmReference:
        """The reference at each of ``times`` [s] (the kernel's): qf, zero rates, the tip at qf."""
        return _reference(model, self.vector(model), times, np.array(self.qf))

    def check_reference(self, model: SerialArmModel, **_) -> None:
        """ValueError unless q0 and qf fit the arm (a set-point's reference is constant: nothing else to check)."""
        self._check(model)


class ReferenceCheck(NamedTuple):
    """What :meth:`ArmPath.check_reference` measured along the reference (per joint where a tuple, n entries).

    Attributes:
        peak_speed: max |qd_d| [rad/s].
        speed_ratio: max |qd_d| / the joint's speed limit (0 for an unlimited joint).
        peak_acceleration: max |qdd_d| [rad/s^2].
        q_min, q_max: the range of q_d [rad].
        limit_margin: the least distance of q_d from its joint's limits [rad] (inf for a continuous joint).
        sigma_min: the least smallest singular value of J_m [m/rad].
    """

    peak_speed: tuple[float, ...]
    speed_ratio: tuple[float, ...]
    peak_acceleration: tuple[float, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    limit_margin: tuple[float, ...]
    sigma_min: float


@dataclass(frozen=True)
class ArmPath:
    """Move the tip along p(t) = center + axis_sin sin(omega t + phase) + axis_cos cos(omega t + phase) [m] (base
    frame), starting at rest on the path (Table IV of the paper).

    Args:
        center, axis_sin, axis_cos: c, A, B [m].
        omega: w [rad/s] (negative: the other way round).
        phase: phi [rad], |phi| <= 1000.
        posture: joint angles (one per joint) [rad]: the held joints' values, and where the search for the moving
            joints' start begins, which picks the branch of the inverse kinematics; None: the middle of each joint's
            range (0 for a continuous joint).
        moving: the three joints that move the tip (indices, distinct); the others hold their posture.
        duration: the task's length [s].
    """

    center: tuple[float, float, float]
    axis_sin: tuple[float, float, float]
    axis_cos: tuple[float, float, float]
    omega: float
    phase: float = 0.0
    posture: tuple[float, ...] | None = None
    moving: tuple[int, int, int] = (0, 1, 2)
    duration: float = 7.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("center", "axis_sin", "axis_cos"):
            set_(self, name, check_reals(f"ArmPath.{name}", getattr(self, name), 3, -MAX_PATH_SIZE, MAX_PATH_SIZE))
        set_(self, "omega", check_real("ArmPath.omega", self.omega, -MAX_OMEGA, MAX_OMEGA))
        set_(self, "phase", check_real("ArmPath.phase", self.phase, -1e3, 1e3))
        if self.posture is not None:
            set_(self, "posture", _joints("ArmPath.posture", self.posture))
        if isinstance(self.moving, (str, bytes)) or not hasattr(self.moving, "__len__") or len(self.moving) != 3:
            raise ValueError(f"ArmPath.moving must be three joint indices, got {self.moving!r}")
        moving = tuple(check_int(f"ArmPath.moving[{k}]", m, 0, MAX_JOINTS - 1) for k, m in enumerate(self.moving))
        if len(set(moving)) != 3:
            raise ValueError(f"ArmPath.moving must be three different joints, got {moving}")
        set_(self, "moving", moving)
        set_(self, "duration", _duration("ArmPath.duration", self.duration))

    def position(self, t) -> np.ndarray:
        """The desired tip at time(s) t [s], shape (..., 3) [m] (the kernel's ee_ref, to the bit)."""
        ph = self.omega * np.asarray(t, dtype=np.float64)[..., None] + self.phase
        return np.asarray(self.center) + np.asarray(self.axis_sin) * pm.sin_array(ph) + \
            np.asarray(self.axis_cos) * pm.cos_array(ph)

    def default_posture(self, model: SerialArmModel) -> np.ndarray:
        """``posture``, or the middle of each joint's range (a continuous or one-sided range: 0, within it)."""
        if self.posture is not None:
            return np.array(self.posture)
        lower, upper = _limits(model)
        mid = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0)
        return np.minimum(upper, np.maximum(lower, mid))

    def _record(self, q_start: np.ndarray) -> np.ndarray:
        buf = new_buffer(ARM_TASK)
        v = buf.view(ARM_TASK)[0]
        v["kind"] = TASK_PATH
        v["center"] = self.center
        v["axis_sin"] = self.axis_sin
        v["axis_cos"] = self.axis_cos
        v["omega"] = self.omega
        v["phase"] = self.phase
        v["moving"] = self.moving
        v["q_start"][:len(q_start)] = q_start
        return buf

    def start(self, model: SerialArmModel) -> np.ndarray:
        """q_start (n,): the held joints at the posture, the moving ones with the tip at p(0) (found from the
        posture by the kernel's damped least squares and Newton's method; kept per task and arm).

        Raises:
            ValueError: the moving joints are not joints of the arm, the posture does not fit it, or the tip
                cannot reach p(0) within the joint ranges from the posture.
        """
        _check_model(model)
        key = (self, model.spec)
        if key in _STARTS:
            return _STARTS[key].copy()
        spec = model.spec
        n = spec.n_joints
        if max(self.moving) >= n:
            raise ValueError(f"ArmPath.moving = {self.moving} names a joint beyond the {n} of {spec.name!r}")
        posture = self.default_posture(model)
        _check_within("ArmPath", "posture", tuple(posture.tolist()), model)
        lower, upper = _limits(model)
        q = np.empty(n)
        dist = K.path_start(model.coefficients, self._record(posture), posture, lower, upper, q)
        p0 = self.position(0.0)
        if not dist < START_TOL:
            raise ValueError(f"the path's start p(0) = {np.round(p0, 6).tolist()} m is out of reach of "
                             f"{spec.name!r} with joints {self.moving} from the posture {np.round(posture, 6).tolist()}"
                             f" within their ranges (closest {dist:.3g} m)")
        _check_within("ArmPath", "start (the inverse kinematics of p(0))", tuple(q.tolist()), model)
        q.setflags(write=False)
        return _remember(_STARTS, key, q).copy()

    def vector(self, model: SerialArmModel) -> np.ndarray:
        """The task as the float64 buffer of an :data:`~uwmanip_gym.layouts.ARM_TASK` record (the kernel's form),
        q_start included (:meth:`start`)."""
        return self._record(self.start(model))

    def initial_q(self, model: SerialArmModel) -> np.ndarray:
        """The start at rest, q_start (n,) [rad]: the tip at p(0)."""
        return self.start(model)

    def reference(self, model: SerialArmModel, times, q0=None) -> ArmReference:
        """The reference at each of ``times`` [s] in turn, each solve warm-started from the one before, the first
        from q0 (default q_start): the sequence an env computes stepping through the same times."""
        q0 = self.start(model) if q0 is None else np.asarray(q0, dtype=np.float64)
        return _reference(model, self.vector(model), times, q0)

    def check_reference(self, model: SerialArmModel, dt: float = CHECK_DT, *, speed_fraction: float = 1.0,
                        sigma_min: float = SIGMA_MARGIN, qdd_max: float = QDD_LIMIT,
                        limit_margin: float = 0.0) -> ReferenceCheck:
        """Walk the reference over the whole duration at steps of dt and raise unless it is trackable.

        Args:
            model: the arm.
            dt: the walk's step [s] (longer for a task of more than MAX_CHECK_STEPS steps).
            speed_fraction: |qd_d| must stay within this fraction of each joint's speed limit (Joint.velocity).
            sigma_min: J_m's smallest singular value must stay above this [m/rad].
            qdd_max: |qdd_d| must stay below this [rad/s^2].
            limit_margin: q_d must stay this far inside each joint's range [rad].

        Returns:
            What it measured (:class:`ReferenceCheck`); kept per task, arm and arguments.

        Raises:
            ValueError: the start is out of reach (:meth:`start`), Newton's method fails on the way (out of reach or
                through a singularity), or q_d leaves a joint's range, qd_d a speed limit, J_m the singularity
                margin or qdd_d the bound: the message says which, where (t and p(t)) and by how much.
        """
        _check_model(model)
        dt = check_real("dt", dt, 0.0, 1.0, lo_open=True)
        speed_fraction = check_real("speed_fraction", speed_fraction, 0.0, 1e3, lo_open=True)
        sigma_min = check_real("sigma_min", sigma_min, 0.0, 10.0)
        qdd_max = check_real("qdd_max", qdd_max, 0.0, 1e6, lo_open=True)
        limit_margin = check_real("limit_margin", limit_margin, 0.0, 10.0)
        key = (self, model.spec, dt, speed_fraction, sigma_min, qdd_max, limit_margin)
        if key in _CHECKED:
            return _CHECKED[key]
        steps = min(math.ceil(self.duration / dt), MAX_CHECK_STEPS)
        times = np.arange(steps + 1) * (self.duration / steps if steps == MAX_CHECK_STEPS else dt)
        times[-1] = min(times[-1], self.duration)
        ref = self.reference(model, times)
        sigma = np.empty(len(times))
        K.batch_moving_sigma(model.coefficients, self.vector(model), ref.q, sigma)
        spec = model.spec

        def where(k: int) -> str:
            return f"at t = {times[k]:.4g} s (p = {np.round(ref.ee[k], 4).tolist()} m)"

        if not ref.ok.all():
            k = int(np.argmin(ref.ok))
            last = f"; J_m's smallest singular value was {sigma[k - 1]:.3g} m/rad a step before" if k else ""
            raise ValueError(f"the path {self} leaves the reach of {spec.name!r}: the inverse kinematics fails "
                             f"{where(k)}, out of reach or through a singularity{last}")
        lower, upper = _limits(model)
        below, above = ref.q - lower, upper - ref.q
        margin = np.minimum(below, above)
        if (margin < limit_margin).any():
            k, i = np.unravel_index(int(np.argmin(margin - limit_margin)), margin.shape)
            first = int(np.argmax(margin[:, i] < limit_margin))
            joint = spec.joints[i]
            side = "lower" if below[k, i] < above[k, i] else "upper"
            raise ValueError(f"the path {self} takes joint {joint.name!r} ({i}) of {spec.name!r} to q_d = "
                             f"{ref.q[k, i]:.4g} rad {where(k)}, {limit_margin - margin[k, i]:.3g} rad beyond its "
                             f"{side} limit {getattr(joint, side):g} rad" +
                             (f" less a margin of {limit_margin:g} rad" if limit_margin else "") +
                             f" (beyond it from t = {times[first]:.4g} s)")
        velocity = np.array([j.velocity for j in spec.joints])
        allowed = speed_fraction * velocity
        speed = np.abs(ref.qd)
        over = speed - allowed
        if (over > 0.0).any():
            k, i = np.unravel_index(int(np.argmax(over)), over.shape)
            first = int(np.argmax(over[:, i] > 0.0))
            raise ValueError(f"the path {self} needs |qd_d| = {speed[k, i]:.4g} rad/s of joint "
                             f"{spec.joints[i].name!r} ({i}) of {spec.name!r} {where(k)}, {over[k, i]:.3g} rad/s "
                             f"({over[k, i] / allowed[i]:.1%}) above " +
                             ("its" if speed_fraction == 1.0 else f"{speed_fraction:g} times its") +
                             f" speed limit {velocity[i]:.4g} rad/s (beyond it from t = {times[first]:.4g} s): make it "
                             "slower (|omega|) or smaller")
        if sigma.min() < sigma_min:
            k = int(np.argmin(sigma))
            raise ValueError(f"the path {self} comes near a singularity of joints {self.moving} of {spec.name!r} "
                             f"{where(k)}: J_m's smallest singular value {sigma[k]:.3g} m/rad is below "
                             f"{sigma_min:g} m/rad")
        accel = np.abs(ref.qdd)
        if accel.max() > qdd_max:
            k, i = np.unravel_index(int(np.argmax(accel)), accel.shape)
            raise ValueError(f"the path {self} needs |qdd_d| = {accel[k, i]:.4g} rad/s^2 of joint "
                             f"{spec.joints[i].name!r} ({i}) {where(k)}, {accel[k, i] - qdd_max:.3g} above the bound "
                             f"{qdd_max:g} rad/s^2: make it slower or keep it away from singularities")
        peak = speed.max(axis=0)
        ratio = np.where(np.isfinite(velocity), peak / velocity, 0.0)
        result = ReferenceCheck(tuple(peak.tolist()), tuple(ratio.tolist()), tuple(accel.max(axis=0).tolist()),
                                tuple(ref.q.min(axis=0).tolist()), tuple(ref.q.max(axis=0).tolist()),
                                tuple(margin.min(axis=0).tolist()), float(sigma.min()))
        return _remember(_CHECKED, key, result)


ArmTask = ArmSetpoint | ArmPath


# ---- the Reach Alpha 5's two tasks ----------------------------------------------------------------------------------
ALPHA5_WORK_POSE = (math.pi, 0.8, 1.8, math.pi)
"""The Alpha 5's working pose (E, D, C, B) [rad]: facing +x (E in the middle of its range), the upper arm 29 degrees
below the horizontal, the elbow bent so that the forearm and jaws point forward and 33 degrees up, the tip
0.314 m ahead of axis E and 0.054 m above the base's joint face, the wrist roll B at pi (mid-range). J_m of
(E, D, C) there has singular values 0.34, 0.31, 0.066 m/rad, far from the stretched-out elbow (C = 2.85 rad)."""


def alpha5_positioning() -> ArmSetpoint:
    """The Alpha 5's set-point task (the paper's Table III): from rest at q0 = (2.35, 1.6, 1.0, 2.35) rad (turned
    0.79 rad to the side and raised: the upper arm 24 degrees and the jaws 56 degrees up, the tip 0.25 m above the
    base's joint face and 0.08 m from axis E) to the working pose :data:`ALPHA5_WORK_POSE` = (pi, 0.8, 1.8, pi)
    in 5 s.

    Every joint moves 0.79-0.80 rad, as the paper's move is about a radian per joint: at the speed limits (0.524
    rad/s for E, D, C and 0.873 rad/s for B) that takes 1.53 s and 0.91 s, so a move at 0.52 rad/s leaves 3.5 s
    to settle. Both poses lie at least 0.8 rad inside every joint's range.
    """
    return ArmSetpoint(q0=(2.35, 1.6, 1.0, 2.35), qf=ALPHA5_WORK_POSE, duration=5.0)


def alpha5_path() -> ArmPath:
    """The Alpha 5's tracking task (the paper's Table IV): the tip once round an ellipse in 7 s, from rest on its
    start.

    p(t) = (0.31, -0.05, 0.05) + (0, 0, 0.04) sin(w t) + (0, 0.05, 0) cos(w t) m with w = 2 pi / 7 rad/s: an
    ellipse 8 cm high and 10 cm wide in the vertical plane x = 0.31 m ahead of the arm, starting at
    p(0) = (0.31, 0, 0.05) (the working pose's tip to 6 mm) and going up and to the right (-y) first, with E, D, C
    (B holds pi). The start from :data:`ALPHA5_WORK_POSE` is q_start = (pi, 0.7545, 1.7430, pi).

    Measured with ``check_reference`` (dt = 1 ms): peak |qd_d| = 0.141, 0.144, 0.105 rad/s for E, D, C (27 %,
    27 % and 20 % of their 0.524 rad/s limit), peak |qdd_d| 0.14 rad/s^2; q_d stays within E 2.83-3.14, D
    0.65-0.95, C 1.74-1.96 rad (0.65 rad from the nearest limit, D's lower one), and J_m's smallest singular value
    above 0.0559 m/rad (5.6 times SIGMA_MARGIN).
    """
    return ArmPath(center=(0.31, -0.05, 0.05), axis_sin=(0.0, 0.0, 0.04), axis_cos=(0.0, 0.05, 0.0),
                   omega=2.0 * math.pi / 7.0, phase=0.0, posture=ALPHA5_WORK_POSE, moving=(0, 1, 2), duration=7.0)


# ---- random tasks (for RL training) -------------------------------------------------------------------------------
def _box(model: SerialArmModel) -> tuple[np.ndarray, np.ndarray]:
    """Where random joint angles are drawn: LIMIT_MARGIN inside each finite range (a quarter of a narrow one); a
    one-sided range 2 pi wide from its limit, a continuous one [-pi, pi]."""
    lo, hi = [], []
    for joint in model.spec.joints:
        finite_lo, finite_hi = math.isfinite(joint.lower), math.isfinite(joint.upper)
        if finite_lo and finite_hi:
            m = min(LIMIT_MARGIN, 0.25 * (joint.upper - joint.lower))
            lo.append(joint.lower + m)
            hi.append(joint.upper - m)
        elif finite_lo:
            lo.append(joint.lower + LIMIT_MARGIN)
            hi.append(joint.lower + 2.0 * math.pi)
        elif finite_hi:
            lo.append(joint.upper - 2.0 * math.pi)
            hi.append(joint.upper - LIMIT_MARGIN)
        else:
            lo.append(-math.pi)
            hi.append(math.pi)
    return np.array(lo), np.array(hi)


def random_arm_setpoint(rng: np.random.Generator, model: SerialArmModel, duration: float = 5.0) -> ArmSetpoint:
    """A random set-point task: q0 uniform in the joint ranges (LIMIT_MARGIN inside them), qf uniform where it is
    both in the ranges and within SETPOINT_SPEED_FRACTION * velocity * duration of q0 on each joint (so the move
    takes at most that fraction of the duration at the speed limits, leaving the rest to settle).

    Args:
        rng: the generator (its draws alone decide the task).
        model: the arm.
        duration: the task's length [s].
    """
    _check_model(model)
    duration = _duration("duration", duration)
    lo, hi = _box(model)
    q0 = rng.uniform(lo, hi)
    reach = SETPOINT_SPEED_FRACTION * duration * np.array([j.velocity for j in model.spec.joints])
    qf = rng.uniform(np.maximum(lo, q0 - reach), np.minimum(hi, q0 + reach))
    return ArmSetpoint(q0=tuple(q0.tolist()), qf=tuple(qf.tolist()), duration=duration)


def _orthonormal_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal directions by Gram-Schmidt of two Gaussian vectors (IEEE operations in a fixed order)."""
    while True:
        a = [float(x) for x in rng.normal(size=3)]
        b = [float(x) for x in rng.normal(size=3)]
        na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        if na < 1e-3:
            continue
        u = [x / na for x in a]
        d = u[0] * b[0] + u[1] * b[1] + u[2] * b[2]
        w = [b[k] - d * u[k] for k in range(3)]
        nw = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        if nw < 1e-3:
            continue
        return np.array(u), np.array([x / nw for x in w])


def _reach(model: SerialArmModel) -> float:
    """An upper bound of the tip's distance from the first joint's origin: the joint offsets and the tip [m]."""
    spec = model.spec
    lengths = [math.sqrt(sum(x * x for x in j.origin_xyz)) for j in spec.joints[1:]]
    return sum(lengths) + math.sqrt(sum(x * x for x in spec.tip))


def random_arm_path(rng: np.random.Generator, model: SerialArmModel, duration: float = 7.0,
                    moving: tuple[int, int, int] = (0, 1, 2), max_tries: int = 200) -> ArmPath:
    """A random ellipse through the tip of a random posture, trackable over a whole loop.

    The posture is uniform in the joint ranges (LIMIT_MARGIN inside them; the held joints keep it), the ellipse's
    plane is random (Gram-Schmidt of Gaussian vectors), its semi-axes PATH_SIZE times the arm's reach and its
    phase uniform, its centre placed so that p(0) is the posture's tip. A loop at |omega| = 1 rad/s must keep
    LIMIT_MARGIN inside the joint ranges and J_m's smallest singular value above RANDOM_SIGMA_MARGIN; then |omega|
    is drawn in OMEGA_RANGE below PATH_SPEED_FRACTION of the largest the speed limits allow (the joint rates scale
    with omega, the accelerations with its square), and the task must pass :meth:`ArmPath.check_reference`.

    Args:
        rng: the generator (its draws alone decide the task).
        model: the arm.
        duration: the task's length [s].
        moving: the three joints that move the tip.
        max_tries: the candidates drawn at most.

    Raises:
        RuntimeError: no candidate passed in max_tries (an arm whose tip barely moves, or too narrow ranges).
    """
    _check_model(model)
    duration = _duration("duration", duration)
    max_tries = check_int("max_tries", max_tries, 1, 100_000)
    lo, hi = _box(model)
    lower, upper = _limits(model)
    velocity = np.array([j.velocity for j in model.spec.joints])
    reach = _reach(model)
    for _ in range(max_tries):
        posture = rng.uniform(lo, hi)
        u, v = _orthonormal_pair(rng)
        a_sin = u * (reach * rng.uniform(*PATH_SIZE))
        a_cos = v * (reach * rng.uniform(*PATH_SIZE))
        phase = float(rng.uniform(0.0, 2.0 * math.pi))
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        fraction = float(rng.uniform())
        tip = model.fk(posture)
        sp, cp = float(pm.sin(phase)), float(pm.cos(phase))
        center = tip - (a_sin * sp + a_cos * cp)
        if np.abs(center).max() > MAX_PATH_SIZE:
            continue
        loop = ArmPath(tuple(center.tolist()), tuple(a_sin.tolist()), tuple(a_cos.tolist()), 1.0, phase,
                       tuple(posture.tolist()), moving, 2.0 * math.pi)
        try:
            ref = loop.reference(model, np.arange(int(2.0 * math.pi / CHECK_DT) + 2) * CHECK_DT)
        except ValueError:                   # the start is out of reach within the ranges
            continue
        if not ref.ok.all():
            continue
        if (np.minimum(ref.q - lower, upper - ref.q) < LIMIT_MARGIN).any():
            continue
        sigma = np.empty(len(ref.ok))
        K.batch_moving_sigma(model.coefficients, loop.vector(model), ref.q, sigma)
        if sigma.min() < RANDOM_SIGMA_MARGIN:
            continue
        # at |omega| = 1 rad/s: the largest |qd_d| / speed limit, and |qdd_d|
        ratio = float(np.max(np.where(np.isfinite(velocity), np.abs(ref.qd).max(axis=0) / velocity, 0.0)))
        accel = float(np.abs(ref.qdd).max())
        top = OMEGA_RANGE[1]
        if ratio > 0.0:
            top = min(top, PATH_SPEED_FRACTION / ratio)
        if accel > 0.0:
            top = min(top, math.sqrt(PATH_SPEED_FRACTION * QDD_LIMIT / accel))
        if top < OMEGA_RANGE[0]:
            continue
        omega = sign * (OMEGA_RANGE[0] + fraction * (top - OMEGA_RANGE[0]))
        task = ArmPath(loop.center, loop.axis_sin, loop.axis_cos, omega, phase, loop.posture, moving, duration)
        try:
            task.check_reference(model, sigma_min=RANDOM_SIGMA_MARGIN, limit_margin=LIMIT_MARGIN)
        except ValueError:
            continue
        return task
    raise RuntimeError(f"no admissible random path of {model.spec.name!r} with joints {moving} found in "
                       f"{max_tries} tries")

"""Compiled physics of the arm: one implementation for the model API, the single env and the batched env.

Everything here is a numba function of records and floats. The arm's parameters enter as a coefficient record ``c``
(layout :data:`uwmanip_gym.layouts.COEFFICIENTS`, built by ``coefficients`` in :mod:`uwmanip_gym.model` from
:class:`~uwmanip_gym.params.ArmParams`), whose fields are the integrals of the link mass distribution that the
closed-form mass matrix needs; a task is a :data:`~uwmanip_gym.layouts.TASK` record. The equations are derived in
docs/model.md; the names follow it.

Frames: joint 1 turns the vertical plane of links 2 and 3 about the world z axis. In that plane we use the
orthonormal triad (r, t, z): r the horizontal direction of the plane, t = z x r the horizontal normal of the
plane, z vertical. Link directions are u_k = (cos psi_k, 0, sin psi_k) with psi_2 = q2, psi_3 = q2 + q3, and
n_k = (-sin psi_k, 0, cos psi_k) their in-plane normals.

The forward dynamics have two entry points, :func:`accelerations` (qdd at a state) and :func:`advance` (RK4 over
a control period). Both take records: a :class:`JointState` (or the state vector x), a :class:`Torque` and a
:class:`Water`; which terms of the equation of motion are compiled in is said by the keyword flags ``friction``
(:data:`NO_FRICTION`, :data:`SLIDING`, :data:`STICK_SLIP`), ``lifting`` and ``accelerating``. Pass them as
constants: both functions are inlined into their caller, where numba prunes the branches of the terms left out,
so each call compiles only the physics it has (docs/model.md, section 8).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from uwmanip_gym import portable as pm
from uwmanip_gym.layouts import COEFFICIENTS, N_STRIPS, TASK, TASK_SETPOINT, field_slice, words

# Flat indices of ArmModel.coefficients (the float64 buffer of a COEFFICIENTS record), for code that reads the
# coefficient vector by index; derived from the layout.
C_D1, C_L2, C_L3, C_IZ1, C_A22, C_K2, C_K3, C_N0, C_N1, C_N2, C_A0, C_G2, C_G3, C_KD2, C_KD3, C_KF2, C_KF3, C_KL, \
    C_KCOL = (field_slice(COEFFICIENTS, name).start for name in (
        "d1", "L2", "L3", "Iz1", "A22", "K2", "K3", "N0", "N1", "N2", "A0", "G2", "G3", "kd2", "kd3", "kf2", "kf3",
        "kl", "kcol"))
N_COEF = words(COEFFICIENTS)
REACH_MARGIN = 1e-3                         # relative margin of the shell that clipped points are projected on

# 4-point Gauss-Legendre rule on [-1, 1] for the strip integrals of drag (error measured in docs/model.md).
GAUSS_X = np.array([-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526])
GAUSS_W = np.array([0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538])
_NO_LIFT = np.zeros((2, N_STRIPS))          # lift factors of still water (no vortex shedding)


# ---- trigonometry of the joint angles ---------------------------------------------------------------------------
@njit(cache=True)
def arm_trig(q1, q2, q3, psi3_direct=False):
    """sin and cos of q1, q2, q3 and psi3 = q2 + q3: (s1, c1, s2, c2, s3, c3, s23, c23), the one trig helper.

    psi3's come by angle addition from those of q2 and q3 (the dynamics), or with ``psi3_direct`` as
    sin(q2 + q3), cos(q2 + q3) (the kinematics: tip, Jacobian and reference; they differ in the last bit, so
    each keeps what -v0 computed). Unused values cost nothing once inlined."""
    s1, c1 = pm.sincos(q1)
    s2, c2 = pm.sincos(q2)
    s3, c3 = pm.sincos(q3)
    if psi3_direct:
        s23, c23 = pm.sincos(q2 + q3)
        return s1, c1, s2, c2, s3, c3, s23, c23
    return s1, c1, s2, c2, s3, c3, s2 * c3 + c2 * s3, c2 * c3 - s2 * s3


# ---- rigid body + added mass ----------------------------------------------------------------------------------
@njit(cache=True)
def mass_entries(c, s2, c2, s3, c3, s23, c23):
    """Non-zero entries (M11, M22, M23, M33) of the mass matrix (M12 = M13 = 0 for this arm)."""
    L2 = c.L2
    k2 = c.K2
    k3 = c.K3
    n0 = c.N0
    n1 = c.N1
    n2 = c.N2
    m11 = (c.Iz1 + k2 + k3 + (c.A22 + n0 * L2 * L2) * c2 * c2 + k2 * s2 * s2
           + 2.0 * n1 * L2 * c2 * c23 + n2 * c23 * c23 + k3 * s23 * s23)
    m22 = (c.A22 + k2 + n0 * L2 * L2 * c3 * c3 + c.A0 * L2 * L2 * s3 * s3
           + 2.0 * n1 * L2 * c3 + n2 + k3)
    m23 = n1 * L2 * c3 + n2 + k3
    m33 = n2 + k3
    return m11, m22, m23, m33


@njit(cache=True)
def mass_derivatives(c, s2, c2, s3, c3, s23, c23):
    """Non-zero partial derivatives of M: dM11/dq2, dM11/dq3, dM22/dq3, dM23/dq3."""
    L2 = c.L2
    k2 = c.K2
    k3 = c.K3
    n0 = c.N0
    n1 = c.N1
    n2 = c.N2
    p = c.A22 + n0 * L2 * L2
    s2q2 = 2.0 * s2 * c2                       # sin(2 q2)
    s2q23 = 2.0 * s23 * c23                    # sin(2 (q2 + q3))
    s2q2q3 = s2 * c23 + c2 * s23               # sin(2 q2 + q3)
    d11_2 = -(p - k2) * s2q2 - 2.0 * n1 * L2 * s2q2q3 - (n2 - k3) * s2q23
    d11_3 = -2.0 * n1 * L2 * c2 * s23 - (n2 - k3) * s2q23
    d22_3 = (c.A0 - n0) * L2 * L2 * 2.0 * s3 * c3 - 2.0 * n1 * L2 * s3
    d23_3 = -n1 * L2 * s3
    return d11_2, d11_3, d22_3, d23_3


@njit(cache=True)
def coriolis_entries(c, s2, c2, s3, c3, s23, c23, qd1, qd2, qd3):
    """Coriolis and centrifugal torques C(q, qd) qd from the Christoffel symbols of the whole M."""
    d11_2, d11_3, d22_3, d23_3 = mass_derivatives(c, s2, c2, s3, c3, s23, c23)
    h1 = (d11_2 * qd2 + d11_3 * qd3) * qd1
    h2 = d22_3 * qd2 * qd3 + d23_3 * qd3 * qd3 - 0.5 * d11_2 * qd1 * qd1
    h3 = -0.5 * d11_3 * qd1 * qd1 - 0.5 * d22_3 * qd2 * qd2
    return h1, h2, h3


@njit(cache=True)
def gravity_entries(c, c2, c23):
    """Gravity minus buoyancy G(q) (G1 = 0)."""
    g3 = c.G3 * c23
    return c.G2 * c2 + g3, g3


# ---- the records of the forward dynamics -----------------------------------------------------------------------
class JointState(NamedTuple):
    """The arm's state at one instant."""
    q1: float                   # joint angles [rad]: q1 the column's yaw, q2 the shoulder, q3 the elbow
    q2: float
    q3: float
    qd1: float                  # joint rates [rad/s]
    qd2: float
    qd3: float


class Torque(NamedTuple):
    """The torques that act on the joints (held over an :func:`advance`)."""
    tau1: float                 # [N m]
    tau2: float
    tau3: float


class Water(NamedTuple):
    """The water's motion at the arm, uniform over it and held over an :func:`advance` (docs/model.md, sections 6
    and 12). A field is read only when its term is on: ``ax, ay, az`` with ``accelerating``, ``lift`` with
    ``lifting``; :func:`steady_water` fills them for water that has neither."""
    vx: float                   # water velocity (current plus waves), world frame [m/s]
    vy: float
    vz: float
    ax: float                   # water acceleration (the waves'), world frame [m/s^2]
    ay: float
    az: float
    lift: np.ndarray            # lift factor rho C_L r_k sin(phase) of each strip, [link 2 or 3, strip] [kg/m^2]


# The joints' friction law, a flag of accelerations and advance (docs/model.md, section 12.1):
NO_FRICTION = 0                 # none (the arm has no friction, or it is left out)
SLIDING = 1                     # F_i = Fc_i sign(qd_i) + Fv_i qd_i, sign(0) = 0: ArmModel.forward_dynamics
STICK_SLIP = 2                  # a joint at rest sticks while its friction can hold it, else breaks away
_NO_MODES = (False, False, False, 0.0, 0.0, 0.0)     # friction modes (stuck1..3, slip1..3) of a frictionless arm


@njit(cache=True, inline='always')
def steady_water(vx, vy, vz):
    """:class:`Water` moving at the velocity (vx, vy, vz) [m/s] without acceleration and without lift."""
    return Water(vx, vy, vz, 0.0, 0.0, 0.0, _NO_LIFT)


# ---- hydrodynamics (Morison strip theory) ---------------------------------------------------------------------
@njit(cache=True)
def _strip_force(c, kd, kf, ur, uz, wr, wt, wz, lift, lifting):
    """Force per unit length on a strip of a link with axis (ur, 0, uz) moving at relative velocity w: drag, skin
    friction and linear damping, and with ``lifting`` the vortex-induced lift lift |w_n| (u x w_n), of magnitude
    lift |w_n|^2, across the link and the relative flow (docs/model.md, section 12)."""
    wa = wr * ur + wz * uz                    # axial part of the relative velocity
    nr = wr - wa * ur
    nt = wt
    nz = wz - wa * uz
    wn = math.sqrt(nr * nr + nt * nt + nz * nz)
    kn = kd * wn + c.kl
    ka = kf * abs(wa) + c.kl
    if lifting:                               # u x w_n = (-uz nt, uz nr - ur nz, ur nt)
        kw = lift * wn
        return (-(kn * nr + ka * wa * ur) - kw * uz * nt, -kn * nt + kw * (uz * nr - ur * nz),
                -(kn * nz + ka * wa * uz) + kw * ur * nt)
    return (-(kn * nr + ka * wa * ur), -kn * nt, -(kn * nz + ka * wa * uz))


@njit(cache=True)
def _strip_velocities(L2, s2, c2, s23, c23, qd1, qd2, qd3, vr, vt, vz, s, on_link3):
    """Velocity relative to the water of the strip at distance s along link 2 (from the shoulder) or link 3 (from
    the elbow), in the (r, t, z) frame; and the strip's horizontal radius (its lever arm about the z axis)."""
    if not on_link3:
        return -s * s2 * qd2 - vr, s * c2 * qd1 - vt, s * c2 * qd2 - vz, s * c2
    qd23 = qd2 + qd3
    rad = L2 * c2 + s * c23
    return (-L2 * s2 * qd2 - s * s23 * qd23 - vr, rad * qd1 - vt, L2 * c2 * qd2 + s * c23 * qd23 - vz, rad)


@njit(cache=True)
def _drag_entries(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, vx, vy, vz, lift, lifting):
    """Generalized forces of drag, skin friction and linear damping in the water velocity v (Gauss strips), and
    with ``lifting`` of the lift of the strip factors lift[link, strip]."""
    L2 = c.L2
    L3 = c.L3
    vr = c1 * vx + s1 * vy                    # water velocity in the (r, t, z) frame of the arm's plane
    vt = -s1 * vx + c1 * vy
    q1 = -c.kcol * abs(qd1) * qd1          # skin friction of the rotating column
    q2 = 0.0
    q3 = 0.0
    for j in range(GAUSS_X.shape[0]):
        # link 2: point at distance s from the shoulder
        s = 0.5 * L2 * (1.0 + GAUSS_X[j])
        w = 0.5 * L2 * GAUSS_W[j]
        wr, wt, wz, _ = _strip_velocities(L2, s2, c2, s23, c23, qd1, qd2, qd3, vr, vt, vz, s, False)
        fr, ft, fz = _strip_force(c, c.kd2, c.kf2, c2, s2, wr, wt, wz, lift[0, j], lifting)
        q1 += w * s * c2 * ft
        q2 += w * s * (-s2 * fr + c2 * fz)
        # link 3: point at distance s from the elbow
        s = 0.5 * L3 * (1.0 + GAUSS_X[j])
        w = 0.5 * L3 * GAUSS_W[j]
        wr, wt, wz, rad = _strip_velocities(L2, s2, c2, s23, c23, qd1, qd2, qd3, vr, vt, vz, s, True)
        fr, ft, fz = _strip_force(c, c.kd3, c.kf3, c23, s23, wr, wt, wz, lift[1, j], lifting)
        n2f = -s2 * fr + c2 * fz
        n3f = -s23 * fr + c23 * fz
        q1 += w * rad * ft
        q2 += w * (L2 * n2f + s * n3f)
        q3 += w * s * n3f
    return q1, q2, q3


@njit(cache=True)
def _froude_krylov_entries(c, s1, c1, s2, c2, s23, c23, ax, ay, az):
    """Generalized forces of the water acceleration a on the links: per length (1 + Ca) rho pi r^2 (I - u u^T) a,
    uniform along a link (a is uniform over the arm), so the strip integrals are exact in closed form."""
    L2 = c.L2
    L3 = c.L3
    ar = c1 * ax + s1 * ay
    at = -s1 * ax + c1 * ay
    # link 2: the normal part of a along t and n_2 (the axial part is dropped)
    ft2 = c.kfk2 * at
    fn2 = c.kfk2 * (-s2 * ar + c2 * az)
    # link 3
    ft3 = c.kfk3 * at
    fn3 = c.kfk3 * (-s23 * ar + c23 * az)
    # f3 . n_2 = fn3 (n_3 . n_2) + (axial part of f3, zero) = fn3 cos q3, with cos q3 = n_2 . n_3
    n2n3 = s2 * s23 + c2 * c23
    q1 = ft2 * c2 * L2 * L2 / 2.0 + ft3 * (L2 * c2 * L3 + c23 * L3 * L3 / 2.0)
    q2 = fn2 * L2 * L2 / 2.0 + fn3 * (L2 * L3 * n2n3 + L3 * L3 / 2.0)
    q3 = fn3 * L3 * L3 / 2.0
    return q1, q2, q3


@njit(cache=True)
def _hydro(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, water, lifting, accelerating):
    """Generalized hydrodynamic forces Q of the :class:`Water` motion: drag in its velocity, with ``lifting`` the
    lift of its strip factors, with ``accelerating`` the Froude-Krylov force of its acceleration."""
    q1, q2, q3 = _drag_entries(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, water.vx, water.vy, water.vz,
                               water.lift, lifting)
    if accelerating:
        k1, k2, k3 = _froude_krylov_entries(c, s1, c1, s2, c2, s23, c23, water.ax, water.ay, water.az)
        q1 += k1
        q2 += k2
        q3 += k3
    return q1, q2, q3


@njit(cache=True)
def hydro_entries(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, vx, vy, vz):
    """Generalized hydrodynamic forces Q (drag, skin friction, linear damping) for the water velocity v.

    Q acts on the right-hand side: M qdd + C qd + G = tau + Q. Integrated over each link with Gauss points.
    """
    return _drag_entries(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, vx, vy, vz, _NO_LIFT, False)


@njit(cache=True)
def strip_normal_speeds(c, q1, q2, q3, qd1, qd2, qd3, vx, vy, vz, out):
    """|w_n| of every strip (out[link, strip], links 2 and 3): the normal speed relative to the water that sets
    each strip's vortex-shedding frequency."""
    s1, c1, s2, c2, _, _, s23, c23 = arm_trig(q1, q2, q3)
    vr = c1 * vx + s1 * vy
    vt = -s1 * vx + c1 * vy
    for j in range(GAUSS_X.shape[0]):
        for link in range(2):
            length = c.L2 if link == 0 else c.L3
            s = 0.5 * length * (1.0 + GAUSS_X[j])
            wr, wt, wz, _ = _strip_velocities(c.L2, s2, c2, s23, c23, qd1, qd2, qd3, vr, vt, vz, s, link == 1)
            ur, uz = (c2, s2) if link == 0 else (c23, s23)
            wa = wr * ur + wz * uz
            nr = wr - wa * ur
            nz = wz - wa * uz
            out[link, j] = math.sqrt(nr * nr + wt * wt + nz * nz)


# ---- joint friction -------------------------------------------------------------------------------------------
@njit(cache=True)
def has_friction(c):
    """Whether any joint has Coulomb or viscous friction (else the friction code is skipped: -v0 unchanged)."""
    for i in range(3):
        if c.coulomb[i] != 0.0 or c.viscous[i] != 0.0:
            return True
    return False


@njit(cache=True, inline='always')
def signum(x):
    """sign(x) with sign(0) = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True, inline='always')
def friction_torque(c, i, qd, slip):
    """Friction torque lost by sliding joint i at rate qd, sliding in direction slip (+1, -1; 0 at rest):
    Fc slip + Fv qd."""
    return c.coulomb[i] * slip + c.viscous[i] * qd


# ---- forward dynamics and integration -------------------------------------------------------------------------
@njit(cache=True, inline='always')
def _net_torques(c, state, torque, water, lifting, accelerating):
    """Mass entries and the torque r = tau + Q - C qd - G that accelerates the arm, friction left out."""
    s1, c1, s2, c2, s3, c3, s23, c23 = arm_trig(state.q1, state.q2, state.q3)
    m11, m22, m23, m33 = mass_entries(c, s2, c2, s3, c3, s23, c23)
    h1, h2, h3 = coriolis_entries(c, s2, c2, s3, c3, s23, c23, state.qd1, state.qd2, state.qd3)
    g2, g3 = gravity_entries(c, c2, c23)
    f1, f2, f3 = _hydro(c, s1, c1, s2, c2, s23, c23, state.qd1, state.qd2, state.qd3, water, lifting, accelerating)
    r1 = torque.tau1 + f1 - h1
    r2 = torque.tau2 + f2 - h2 - g2
    r3 = torque.tau3 + f3 - h3 - g3
    return m11, m22, m23, m33, r1, r2, r3


@njit(cache=True, inline='always')
def _solve(m11, m22, m23, m33, r1, r2, r3, stuck1, stuck2, stuck3):
    """qdd of M qdd = r, with qdd_i = 0 for a stuck joint i (its friction holds it; M12 = M13 = 0)."""
    a1 = 0.0 if stuck1 else r1 / m11
    if stuck2 and stuck3:
        return a1, 0.0, 0.0
    if stuck2:
        return a1, 0.0, r3 / m33
    if stuck3:
        return a1, r2 / m22, 0.0
    det = m22 * m33 - m23 * m23
    return a1, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m23 * r2) / det


@njit(cache=True)
def _friction_modes(c, m11, m22, m23, m33, r1, r2, r3, qd1, qd2, qd3):
    """Which joints stick and which way the others slide, at a state with frictionless net torques r.

    A joint in motion slides with the sign of its rate. A joint at rest (rate exactly 0) with Coulomb friction
    sticks if the friction torque that keeps it at rest is within its Coulomb level; else it breaks away in the
    direction of the net torque, against kinetic friction. Joints 2 and 3 are coupled through M23: the first
    consistent case of {both stick, 2 sticks, 3 sticks, both slide} is the solution (a linear complementarity
    problem with a positive definite M, so it has exactly one). Returns (stuck1, stuck2, stuck3, slip1, slip2,
    slip3) and the net torques with the kinetic friction of the sliding joints."""
    fc1, fc2, fc3 = c.coulomb[0], c.coulomb[1], c.coulomb[2]
    rest1 = qd1 == 0.0 and fc1 > 0.0
    rest2 = qd2 == 0.0 and fc2 > 0.0
    rest3 = qd3 == 0.0 and fc3 > 0.0
    # joint 1 (decoupled in M)
    stuck1 = False
    p1 = signum(qd1)
    if rest1:
        if abs(r1) <= fc1:
            stuck1 = True
            p1 = 0.0
        else:
            p1 = signum(r1)
    r1 -= friction_torque(c, 0, qd1, p1) if not stuck1 else 0.0
    # joints 2 and 3: the sliding ones' kinetic friction first
    p2 = signum(qd2)
    p3 = signum(qd3)
    if not rest2:
        r2 -= friction_torque(c, 1, qd2, p2)
    if not rest3:
        r3 -= friction_torque(c, 2, qd3, p3)
    stuck2 = False
    stuck3 = False
    if rest2 and rest3:
        if abs(r2) <= fc2 and abs(r3) <= fc3:
            stuck2 = stuck3 = True
        elif abs(r3) > fc3 and abs(m23 * (r3 - fc3 * signum(r3)) / m33 - r2) <= fc2:
            stuck2 = True                               # 3 breaks away, 2 holds
            p3 = signum(r3)
            r3 -= fc3 * p3
        elif abs(r2) > fc2 and abs(m23 * (r2 - fc2 * signum(r2)) / m22 - r3) <= fc3:
            stuck3 = True                               # 2 breaks away, 3 holds
            p2 = signum(r2)
            r2 -= fc2 * p2
        else:                                           # both slide: the signs that their accelerations have
            det = m22 * m33 - m23 * m23
            found = False
            for k in range(4):
                g2 = 1.0 if k % 2 == 0 else -1.0
                g3 = 1.0 if k < 2 else -1.0
                b2 = (m33 * (r2 - fc2 * g2) - m23 * (r3 - fc3 * g3)) / det
                b3 = (m22 * (r3 - fc3 * g3) - m23 * (r2 - fc2 * g2)) / det
                if b2 * g2 > 0.0 and b3 * g3 > 0.0:
                    p2, p3, found = g2, g3, True
                    break
            if not found:                               # degenerate (a zero acceleration): slide with r
                p2, p3 = signum(r2), signum(r3)
            r2 -= fc2 * p2
            r3 -= fc3 * p3
    elif rest2:                                         # 3 slides already
        if abs(m23 * r3 / m33 - r2) <= fc2:
            stuck2 = True
        else:
            p2 = signum(m33 * r2 - m23 * r3)
            r2 -= fc2 * p2
    elif rest3:                                         # 2 slides already
        if abs(m23 * r2 / m22 - r3) <= fc3:
            stuck3 = True
        else:
            p3 = signum(m22 * r3 - m23 * r2)
            r3 -= fc3 * p3
    return (stuck1, stuck2, stuck3, p1, p2, p3), (r1, r2, r3)


@njit(cache=True, inline='always')
def _accelerations_modes(c, state, torque, water, lifting, accelerating, friction, modes):
    """Joint accelerations for given friction modes (stuck joints held, sliding ones with their kinetic friction),
    or without friction."""
    m11, m22, m23, m33, r1, r2, r3 = _net_torques(c, state, torque, water, lifting, accelerating)
    if not friction:
        return _solve(m11, m22, m23, m33, r1, r2, r3, False, False, False)
    stuck1, stuck2, stuck3, p1, p2, p3 = modes
    if not stuck1:
        r1 -= friction_torque(c, 0, state.qd1, p1)
    if not stuck2:
        r2 -= friction_torque(c, 1, state.qd2, p2)
    if not stuck3:
        r3 -= friction_torque(c, 2, state.qd3, p3)
    return _solve(m11, m22, m23, m33, r1, r2, r3, stuck1, stuck2, stuck3)


@njit(cache=True, inline='always')
def accelerations(c, state, torque, water, friction=NO_FRICTION, lifting=False, accelerating=False):
    """Joint accelerations (qdd1, qdd2, qdd3) [rad/s^2] of M qdd + C qd + G + F = tau + Q at a :class:`JointState`
    under a :class:`Torque` in a :class:`Water` motion (c: a COEFFICIENTS record).

    Q holds the drag, skin friction and linear damping in the water velocity; the flags add the other terms
    (pass constants: numba then compiles only the terms that are on):
        friction: the joints' friction law: NO_FRICTION; SLIDING, F = Fc sign(qd) + Fv qd with sign(0) = 0
            (ArmModel.forward_dynamics), left out at run time if the arm has no friction; STICK_SLIP, each joint
            at rest sticks while its friction can hold it, the others slide (the plant of the env: the law
            :func:`advance` integrates, docs/model.md 12.1).
        lifting: the vortex-induced lift of the strip factors ``water.lift``.
        accelerating: the Froude-Krylov force of the water acceleration ``(water.ax, water.ay, water.az)``.
    """
    if friction == STICK_SLIP:
        m11, m22, m23, m33, r1, r2, r3 = _net_torques(c, state, torque, water, lifting, accelerating)
        modes, r = _friction_modes(c, m11, m22, m23, m33, r1, r2, r3, state.qd1, state.qd2, state.qd3)
        return _solve(m11, m22, m23, m33, r[0], r[1], r[2], modes[0], modes[1], modes[2])
    if friction == SLIDING:                   # at run time: an arm without friction computes as NO_FRICTION
        modes = (False, False, False, signum(state.qd1), signum(state.qd2), signum(state.qd3))
        return _accelerations_modes(c, state, torque, water, lifting, accelerating, has_friction(c), modes)
    return _accelerations_modes(c, state, torque, water, lifting, accelerating, False, _NO_MODES)


@njit(cache=True, inline='always')
def advance(c, x, torque, water, dt, nsub, friction=NO_FRICTION, lifting=False, accelerating=False):
    """Advance the state x = (q1, q2, q3, qd1, qd2, qd3) [rad, rad/s] in place by dt [s] with nsub classical RK4
    steps, under a :class:`Torque` in a :class:`Water` motion, both held (c: a COEFFICIENTS record).

    The flags are those of :func:`accelerations` (constants: the terms that are off are compiled out; with all
    off this is -v0's arithmetic exactly). The friction law is NO_FRICTION or STICK_SLIP (SLIDING raises: under it
    a joint never comes to rest). With STICK_SLIP each substep first decides which joints stick (they stay
    exactly at rest) and which way the others slide (their Coulomb torque is held for the substep); a sliding
    joint whose rate reaches or crosses zero in a substep ends it at rest, where the next substep decides again
    (docs/model.md, 12.1)."""
    if friction == SLIDING:
        raise ValueError("advance integrates joint friction with the STICK_SLIP law")
    h = dt / nsub
    q1, q2, q3, w1, w2, w3 = x[0], x[1], x[2], x[3], x[4], x[5]
    for _ in range(nsub):
        if friction == STICK_SLIP:
            m11, m22, m23, m33, f1, f2, f3 = _net_torques(c, JointState(q1, q2, q3, w1, w2, w3), torque, water,
                                                          lifting, accelerating)
            modes, r = _friction_modes(c, m11, m22, m23, m33, f1, f2, f3, w1, w2, w3)
            a1, a2, a3 = _solve(m11, m22, m23, m33, r[0], r[1], r[2], modes[0], modes[1], modes[2])
        else:
            modes = _NO_MODES
            a1, a2, a3 = _accelerations_modes(c, JointState(q1, q2, q3, w1, w2, w3), torque, water, lifting,
                                              accelerating, False, modes)
        b1, b2, b3 = _accelerations_modes(c, JointState(q1 + 0.5 * h * w1, q2 + 0.5 * h * w2, q3 + 0.5 * h * w3,
                                                        w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, w3 + 0.5 * h * a3),
                                          torque, water, lifting, accelerating, friction == STICK_SLIP, modes)
        u1, u2, u3 = w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, w3 + 0.5 * h * a3     # stage-2 rates
        d1, d2, d3 = _accelerations_modes(c, JointState(q1 + 0.5 * h * u1, q2 + 0.5 * h * u2, q3 + 0.5 * h * u3,
                                                        w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, w3 + 0.5 * h * b3),
                                          torque, water, lifting, accelerating, friction == STICK_SLIP, modes)
        r1, r2, r3 = w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, w3 + 0.5 * h * b3     # stage-3 rates
        e1, e2, e3 = _accelerations_modes(c, JointState(q1 + h * r1, q2 + h * r2, q3 + h * r3,
                                                        w1 + h * d1, w2 + h * d2, w3 + h * d3),
                                          torque, water, lifting, accelerating, friction == STICK_SLIP, modes)
        s1, s2, s3 = w1 + h * d1, w2 + h * d2, w3 + h * d3                      # stage-4 rates
        q1 += h / 6.0 * (w1 + 2.0 * u1 + 2.0 * r1 + s1)
        q2 += h / 6.0 * (w2 + 2.0 * u2 + 2.0 * r2 + s2)
        q3 += h / 6.0 * (w3 + 2.0 * u3 + 2.0 * r3 + s3)
        w1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * d1 + e1)
        w2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * d2 + e2)
        w3 += h / 6.0 * (a3 + 2.0 * b3 + 2.0 * d3 + e3)
        if friction == STICK_SLIP:                # a sliding joint that reached or crossed rest stops there
            if c.coulomb[0] > 0.0 and not modes[0] and w1 * modes[3] <= 0.0:
                w1 = 0.0
            if c.coulomb[1] > 0.0 and not modes[1] and w2 * modes[4] <= 0.0:
                w2 = 0.0
            if c.coulomb[2] > 0.0 and not modes[2] and w3 * modes[5] <= 0.0:
                w3 = 0.0
    x[0], x[1], x[2], x[3], x[4], x[5] = q1, q2, q3, w1, w2, w3


# ---- kinematics -----------------------------------------------------------------------------------------------
@njit(cache=True)
def tip_position(c, q1, q2, q3):
    """Forward kinematics of the tip in the base frame."""
    s1, c1, s2, c2, _, _, s23, c23 = arm_trig(q1, q2, q3, True)
    rad = c.L2 * c2 + c.L3 * c23
    return c1 * rad, s1 * rad, c.d1 + c.L2 * s2 + c.L3 * s23


@njit(cache=True)
def tip_jacobian(c, q1, q2, q3, J):
    """Write the 3x3 tip Jacobian d p / d q into J."""
    s1, c1, s2, c2, _, _, s23, c23 = arm_trig(q1, q2, q3, True)
    L2 = c.L2
    L3 = c.L3
    rad = L2 * c2 + L3 * c23
    d2 = -(L2 * s2 + L3 * s23)                 # d rad / d q2
    d3 = -L3 * s23                             # d rad / d q3
    J[0, 0] = -s1 * rad
    J[0, 1] = c1 * d2
    J[0, 2] = c1 * d3
    J[1, 0] = c1 * rad
    J[1, 1] = s1 * d2
    J[1, 2] = s1 * d3
    J[2, 0] = 0.0
    J[2, 1] = L2 * c2 + L3 * c23
    J[2, 2] = L3 * c23


@njit(cache=True)
def inverse_kinematics(c, x, y, z, elbow, clip, out):
    """Joint angles of the tip at (x, y, z) on the given elbow branch (+1: q3 >= 0); writes out, returns status.

    Status 0: reachable; 1: unreachable and projected onto the reachable shell (only when clip); 2: unreachable.
    """
    L2 = c.L2
    L3 = c.L3
    rad = math.sqrt(x * x + y * y)
    h = z - c.d1
    d2 = rad * rad + h * h
    dmax = L2 + L3
    dmin = abs(L2 - L3)
    status = 0
    if d2 > dmax * dmax or d2 < dmin * dmin:
        if not clip:
            return 2
        status = 1
    cos3 = (d2 - L2 * L2 - L3 * L3) / (2.0 * L2 * L3)
    cos3 = min(1.0, max(-1.0, cos3))
    q3 = elbow * pm.acos(cos3)
    out[0] = pm.atan2(y, x)
    s3, c3 = pm.sincos(q3)
    out[1] = pm.atan2(h, rad) - pm.atan2(L3 * s3, L2 + L3 * c3)
    out[2] = q3
    return status


@njit(cache=True)
def _joint_rates_of_tip(c, s1, c1, s2, c2, s23, c23, bx, by, bz):
    """Solve J(q) qd = b using the arm's structure (trig of q given): the t-component gives qd1, the (r, z)
    plane a 2x2 system."""
    L2 = c.L2
    L3 = c.L3
    rad = L2 * c2 + L3 * c23
    br = c1 * bx + s1 * by
    bt = -s1 * bx + c1 * by
    a11 = -(L2 * s2 + L3 * s23)                # d rad / d q2, d rad / d q3, d z / d q2, d z / d q3
    a12 = -L3 * s23
    a21 = L2 * c2 + L3 * c23
    a22 = L3 * c23
    det = a11 * a22 - a12 * a21                # = L2 L3 sin(q3): zero at the stretched-out singularity
    return bt / rad, (a22 * br - a12 * bz) / det, (a11 * bz - a21 * br) / det


@njit(cache=True)
def reference(c, task, t, q_ref, qd_ref, qdd_ref, ee_ref):
    """Reference q_d, qd_d, qdd_d of the task record at time t (written to q_ref, qd_ref, qdd_ref) and the
    desired tip (ee_ref)."""
    if task.kind == TASK_SETPOINT:
        for i in range(3):
            q_ref[i] = task.qf[i]
            qd_ref[i] = 0.0
            qdd_ref[i] = 0.0
        ee_ref[0], ee_ref[1], ee_ref[2] = tip_position(c, q_ref[0], q_ref[1], q_ref[2])
        return
    w = task.omega
    ph = w * t + task.phase
    sp, cp = pm.sincos(ph)
    p = np.empty(9)                            # p, pd, pdd
    for i in range(3):
        a = task.axis_sin[i]
        b = task.axis_cos[i]
        p[i] = task.center[i] + a * sp + b * cp
        p[3 + i] = w * (a * cp - b * sp)
        p[6 + i] = -w * w * (a * sp + b * cp)
        ee_ref[i] = p[i]
    if task.clip:
        _project_on_shell(c, p)
    inverse_kinematics(c, p[0], p[1], p[2], task.elbow, True, q_ref)
    dq1 = q_ref[0] - task.azimuth
    q_ref[0] = task.azimuth + dq1 - 2.0 * math.pi * math.floor(dq1 / (2.0 * math.pi) + 0.5)
    s1, c1, s2, c2, _, _, s23, c23 = arm_trig(q_ref[0], q_ref[1], q_ref[2], True)
    w1, w2, w3 = _joint_rates_of_tip(c, s1, c1, s2, c2, s23, c23, p[3], p[4], p[5])
    qd_ref[0], qd_ref[1], qd_ref[2] = w1, w2, w3
    # tip acceleration at zero joint acceleration, Jdot(q, qd) qd
    L2 = c.L2
    L3 = c.L3
    w23 = w2 + w3
    rad = L2 * c2 + L3 * c23
    rad_d = -(L2 * s2 * w2 + L3 * s23 * w23)
    rad_dd = -(L2 * c2 * w2 * w2 + L3 * c23 * w23 * w23)
    bx = -c1 * rad * w1 * w1 - 2.0 * s1 * w1 * rad_d + c1 * rad_dd
    by = -s1 * rad * w1 * w1 + 2.0 * c1 * w1 * rad_d + s1 * rad_dd
    bz = -(L2 * s2 * w2 * w2 + L3 * s23 * w23 * w23)
    qdd_ref[0], qdd_ref[1], qdd_ref[2] = _joint_rates_of_tip(c, s1, c1, s2, c2, s23, c23,
                                                             p[6] - bx, p[7] - by, p[8] - bz)


@njit(cache=True)
def _project_on_shell(c, p):
    """Project a point beyond the reach radially onto the shell (1 - margin) * reach, with its time derivatives.

    p holds position, velocity and acceleration (9 values) and is changed in place."""
    dx = p[0]
    dy = p[1]
    dz = p[2] - c.d1
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    shell = (c.L2 + c.L3) * (1.0 - REACH_MARGIN)
    if n <= shell:
        return
    u = np.array([dx, dy, dz]) / n
    pd = p[3:6]
    pdd = p[6:9]
    nd = u[0] * pd[0] + u[1] * pd[1] + u[2] * pd[2]
    ud = (pd - u * nd) / n
    ndd = ud[0] * pd[0] + ud[1] * pd[1] + ud[2] * pd[2] + u[0] * pdd[0] + u[1] * pdd[1] + u[2] * pdd[2]
    udd = (pdd - 2.0 * ud * nd - u * ndd) / n
    p[0] = shell * u[0]
    p[1] = shell * u[1]
    p[2] = c.d1 + shell * u[2]
    for i in range(3):
        p[3 + i] = shell * ud[i]
        p[6 + i] = shell * udd[i]


# ---- entry points for Python callers: float64 buffers in, records inside --------------------------------------
@njit(cache=True)
def flat_reference(coef, task, t, q_ref, qd_ref, qdd_ref, ee_ref):
    """:func:`reference` of a coefficient buffer (``ArmModel.coefficients``) and a TASK buffer (``task.vector``)."""
    reference(coef.view(COEFFICIENTS)[0], task.view(TASK)[0], t, q_ref, qd_ref, qdd_ref, ee_ref)


@njit(cache=True)
def flat_advance(coef, x, tau, v, dt, nsub):
    """:func:`advance` of a coefficient buffer (``ArmModel.coefficients``): x (6,) in place, under the torque tau
    (3,) [N m] in water of velocity v (3,) [m/s] without acceleration or lift, with the arm's friction (STICK_SLIP)
    if it has any."""
    c = coef.view(COEFFICIENTS)[0]
    torque = Torque(tau[0], tau[1], tau[2])
    water = steady_water(v[0], v[1], v[2])
    if has_friction(c):
        advance(c, x, torque, water, dt, nsub, friction=STICK_SLIP)
    else:
        advance(c, x, torque, water, dt, nsub)


@njit(cache=True)
def flat_water_forces(coef, q, qd, v, lift, lifting, a, accelerating, out):
    """The generalized hydrodynamic forces Q of :func:`_hydro` (drag, and with ``lifting`` the lift of the strip
    factors ``lift[link, strip]``, with ``accelerating`` the Froude-Krylov force of the water acceleration a) for a
    coefficient buffer, written to out."""
    c = coef.view(COEFFICIENTS)[0]
    s1, c1, s2, c2, _, _, s23, c23 = arm_trig(q[0], q[1], q[2])
    water = Water(v[0], v[1], v[2], a[0], a[1], a[2], lift)
    out[0], out[1], out[2] = _hydro(c, s1, c1, s2, c2, s23, c23, qd[0], qd[1], qd[2], water, lifting, accelerating)

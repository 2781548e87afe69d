"""Compiled physics of the arm: one implementation for the model API, the single env and the batched env.

Everything here is a numba function of plain float arrays. The arm's parameters enter through a coefficient
vector (``coefficients`` in :mod:`uwmanip_gym.model` builds it from :class:`~uwmanip_gym.params.ArmParams`), whose
entries are the integrals of the link mass distribution that the closed-form mass matrix needs. The equations
are derived in docs/model.md; the names follow it.

Frames: joint 1 turns the vertical plane of links 2 and 3 about the world z axis. In that plane we use the
orthonormal triad (r, t, z): r the horizontal direction of the plane, t = z x r the horizontal normal of the
plane, z vertical. Link directions are u_k = (cos psi_k, 0, sin psi_k) with psi_2 = q2, psi_3 = q2 + q3, and
n_k = (-sin psi_k, 0, cos psi_k) their in-plane normals.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# ---- coefficient vector layout (see model.coefficients) -------------------------------------------------------
C_D1, C_L2, C_L3 = 0, 1, 2                  # column height, link lengths [m]
C_IZ1 = 3                                   # column inertia about z [kg m^2]
C_A22 = 4                                   # link 2: second moment of normal (rigid + added) mass [kg m^2]
C_K2, C_K3 = 5, 6                           # m_k r_k^2 / 4: cross-section inertia of links 2, 3 [kg m^2]
C_N0, C_N1, C_N2 = 7, 8, 9                  # link 3 + payload: moments 0..2 of normal mass [kg, kg m, kg m^2]
C_A0 = 10                                   # link 3 + payload: axial (rigid) mass [kg]
C_G2, C_G3 = 11, 12                         # gravity-minus-buoyancy load coefficients [N m]
C_KD2, C_KD3 = 13, 14                       # 0.5 rho Cd 2 r: quadratic normal drag per length [kg/m^2]
C_KF2, C_KF3 = 15, 16                       # 0.5 rho Cf 2 pi r: quadratic skin friction per length [kg/m^2]
C_KL = 17                                   # rho * linear_damping: linear damping per length [kg/(m s)]
C_KCOL = 18                                 # column skin-friction torque coefficient [kg m^2]
N_COEF = 19

# ---- task vector layout (see tasks.py) ------------------------------------------------------------------------
T_KIND = 0                                  # 0: joint set-point, 1: elliptic tip path
T_QF = 1                                    # set-point q_f (3)
T_C, T_A, T_B = 4, 7, 10                    # path p(t) = c + A sin(w t + phi) + B cos(w t + phi) (3 each) [m]
T_OMEGA, T_PHASE = 13, 14                   # [rad/s], [rad]
T_ELBOW = 15                                # +1: q3 >= 0 branch, -1: q3 <= 0 branch
T_CLIP = 16                                 # 1: project unreachable points onto the reachable shell
T_AZ = 17                                   # azimuth that q1 is unwrapped around (keeps q_d(t) continuous)
N_TASK = 18
REACH_MARGIN = 1e-3                         # relative margin of the shell that clipped points are projected on

# 4-point Gauss-Legendre rule on [-1, 1] for the strip integrals of drag (error measured in docs/model.md).
GAUSS_X = np.array([-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526])
GAUSS_W = np.array([0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538])


# ---- rigid body + added mass ----------------------------------------------------------------------------------
@njit(cache=True)
def mass_entries(c, s2, c2, s3, c3, s23, c23):
    """Non-zero entries (M11, M22, M23, M33) of the mass matrix (M12 = M13 = 0 for this arm)."""
    L2 = c[C_L2]
    k2 = c[C_K2]
    k3 = c[C_K3]
    n0 = c[C_N0]
    n1 = c[C_N1]
    n2 = c[C_N2]
    m11 = (c[C_IZ1] + k2 + k3 + (c[C_A22] + n0 * L2 * L2) * c2 * c2 + k2 * s2 * s2
           + 2.0 * n1 * L2 * c2 * c23 + n2 * c23 * c23 + k3 * s23 * s23)
    m22 = (c[C_A22] + k2 + n0 * L2 * L2 * c3 * c3 + c[C_A0] * L2 * L2 * s3 * s3
           + 2.0 * n1 * L2 * c3 + n2 + k3)
    m23 = n1 * L2 * c3 + n2 + k3
    m33 = n2 + k3
    return m11, m22, m23, m33


@njit(cache=True)
def mass_derivatives(c, s2, c2, s3, c3, s23, c23):
    """Non-zero partial derivatives of M: dM11/dq2, dM11/dq3, dM22/dq3, dM23/dq3."""
    L2 = c[C_L2]
    k2 = c[C_K2]
    k3 = c[C_K3]
    n0 = c[C_N0]
    n1 = c[C_N1]
    n2 = c[C_N2]
    p = c[C_A22] + n0 * L2 * L2
    s2q2 = 2.0 * s2 * c2                       # sin(2 q2)
    s2q23 = 2.0 * s23 * c23                    # sin(2 (q2 + q3))
    s2q2q3 = s2 * c23 + c2 * s23               # sin(2 q2 + q3)
    d11_2 = -(p - k2) * s2q2 - 2.0 * n1 * L2 * s2q2q3 - (n2 - k3) * s2q23
    d11_3 = -2.0 * n1 * L2 * c2 * s23 - (n2 - k3) * s2q23
    d22_3 = (c[C_A0] - n0) * L2 * L2 * 2.0 * s3 * c3 - 2.0 * n1 * L2 * s3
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
    g3 = c[C_G3] * c23
    return c[C_G2] * c2 + g3, g3


# ---- hydrodynamics (Morison strip theory) ---------------------------------------------------------------------
@njit(cache=True)
def _strip_force(c, kd, kf, ur, uz, wr, wt, wz):
    """Force per unit length on a strip of a link with axis (ur, 0, uz) moving at relative velocity w."""
    wa = wr * ur + wz * uz                    # axial part of the relative velocity
    nr = wr - wa * ur
    nt = wt
    nz = wz - wa * uz
    wn = math.sqrt(nr * nr + nt * nt + nz * nz)
    kn = kd * wn + c[C_KL]
    ka = kf * abs(wa) + c[C_KL]
    return (-(kn * nr + ka * wa * ur), -kn * nt, -(kn * nz + ka * wa * uz))


@njit(cache=True)
def hydro_entries(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, vx, vy, vz):
    """Generalized hydrodynamic forces Q (drag, skin friction, linear damping) for the water velocity v.

    Q acts on the right-hand side: M qdd + C qd + G = tau + Q. Integrated over each link with Gauss points.
    """
    L2 = c[C_L2]
    L3 = c[C_L3]
    vr = c1 * vx + s1 * vy                    # water velocity in the (r, t, z) frame of the arm's plane
    vt = -s1 * vx + c1 * vy
    q1 = -c[C_KCOL] * abs(qd1) * qd1          # skin friction of the rotating column
    q2 = 0.0
    q3 = 0.0
    qd23 = qd2 + qd3
    for j in range(GAUSS_X.shape[0]):
        # link 2: point at distance s from the shoulder
        s = 0.5 * L2 * (1.0 + GAUSS_X[j])
        w = 0.5 * L2 * GAUSS_W[j]
        fr, ft, fz = _strip_force(c, c[C_KD2], c[C_KF2], c2, s2,
                                  -s * s2 * qd2 - vr, s * c2 * qd1 - vt, s * c2 * qd2 - vz)
        q1 += w * s * c2 * ft
        q2 += w * s * (-s2 * fr + c2 * fz)
        # link 3: point at distance s from the elbow
        s = 0.5 * L3 * (1.0 + GAUSS_X[j])
        w = 0.5 * L3 * GAUSS_W[j]
        rad = L2 * c2 + s * c23
        fr, ft, fz = _strip_force(c, c[C_KD3], c[C_KF3], c23, s23,
                                  -L2 * s2 * qd2 - s * s23 * qd23 - vr, rad * qd1 - vt,
                                  L2 * c2 * qd2 + s * c23 * qd23 - vz)
        n2f = -s2 * fr + c2 * fz
        n3f = -s23 * fr + c23 * fz
        q1 += w * rad * ft
        q2 += w * (L2 * n2f + s * n3f)
        q3 += w * s * n3f
    return q1, q2, q3


# ---- forward dynamics and integration -------------------------------------------------------------------------
@njit(cache=True)
def accelerations(c, q1, q2, q3, qd1, qd2, qd3, t1, t2, t3, vx, vy, vz):
    """Joint accelerations qdd of M qdd + C qd + G = tau + Q(q, qd, v)."""
    s1 = math.sin(q1)
    c1 = math.cos(q1)
    s2 = math.sin(q2)
    c2 = math.cos(q2)
    s3 = math.sin(q3)
    c3 = math.cos(q3)
    s23 = s2 * c3 + c2 * s3
    c23 = c2 * c3 - s2 * s3
    m11, m22, m23, m33 = mass_entries(c, s2, c2, s3, c3, s23, c23)
    h1, h2, h3 = coriolis_entries(c, s2, c2, s3, c3, s23, c23, qd1, qd2, qd3)
    g2, g3 = gravity_entries(c, c2, c23)
    f1, f2, f3 = hydro_entries(c, s1, c1, s2, c2, s23, c23, qd1, qd2, qd3, vx, vy, vz)
    r1 = t1 + f1 - h1
    r2 = t2 + f2 - h2 - g2
    r3 = t3 + f3 - h3 - g3
    det = m22 * m33 - m23 * m23
    return r1 / m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m23 * r2) / det


@njit(cache=True)
def rk4(c, x, t1, t2, t3, vx, vy, vz, dt, nsub):
    """Advance x = (q, qd) in place by dt with nsub classical RK4 steps; torque and water velocity held."""
    h = dt / nsub
    q1, q2, q3, w1, w2, w3 = x[0], x[1], x[2], x[3], x[4], x[5]
    for _ in range(nsub):
        a1, a2, a3 = accelerations(c, q1, q2, q3, w1, w2, w3, t1, t2, t3, vx, vy, vz)
        b1, b2, b3 = accelerations(c, q1 + 0.5 * h * w1, q2 + 0.5 * h * w2, q3 + 0.5 * h * w3,
                                   w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, w3 + 0.5 * h * a3,
                                   t1, t2, t3, vx, vy, vz)
        u1, u2, u3 = w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, w3 + 0.5 * h * a3     # stage-2 rates
        d1, d2, d3 = accelerations(c, q1 + 0.5 * h * u1, q2 + 0.5 * h * u2, q3 + 0.5 * h * u3,
                                   w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, w3 + 0.5 * h * b3,
                                   t1, t2, t3, vx, vy, vz)
        r1, r2, r3 = w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, w3 + 0.5 * h * b3     # stage-3 rates
        e1, e2, e3 = accelerations(c, q1 + h * r1, q2 + h * r2, q3 + h * r3,
                                   w1 + h * d1, w2 + h * d2, w3 + h * d3,
                                   t1, t2, t3, vx, vy, vz)
        s1, s2, s3 = w1 + h * d1, w2 + h * d2, w3 + h * d3                      # stage-4 rates
        q1 += h / 6.0 * (w1 + 2.0 * u1 + 2.0 * r1 + s1)
        q2 += h / 6.0 * (w2 + 2.0 * u2 + 2.0 * r2 + s2)
        q3 += h / 6.0 * (w3 + 2.0 * u3 + 2.0 * r3 + s3)
        w1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * d1 + e1)
        w2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * d2 + e2)
        w3 += h / 6.0 * (a3 + 2.0 * b3 + 2.0 * d3 + e3)
    x[0], x[1], x[2], x[3], x[4], x[5] = q1, q2, q3, w1, w2, w3


# ---- kinematics -----------------------------------------------------------------------------------------------
@njit(cache=True)
def arm_trig(q1, q2, q3):
    """sin and cos of q1, q2 and q2 + q3: (s1, c1, s2, c2, s23, c23)."""
    return math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2), math.sin(q2 + q3), math.cos(q2 + q3)


@njit(cache=True)
def tip_position(c, q1, q2, q3):
    """Forward kinematics of the tip in the base frame."""
    s1, c1, s2, c2, s23, c23 = arm_trig(q1, q2, q3)
    rad = c[C_L2] * c2 + c[C_L3] * c23
    return c1 * rad, s1 * rad, c[C_D1] + c[C_L2] * s2 + c[C_L3] * s23


@njit(cache=True)
def tip_jacobian(c, q1, q2, q3, J):
    """Write the 3x3 tip Jacobian d p / d q into J."""
    s1, c1, s2, c2, s23, c23 = arm_trig(q1, q2, q3)
    L2 = c[C_L2]
    L3 = c[C_L3]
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
    L2 = c[C_L2]
    L3 = c[C_L3]
    rad = math.sqrt(x * x + y * y)
    h = z - c[C_D1]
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
    q3 = elbow * math.acos(cos3)
    out[0] = math.atan2(y, x)
    out[1] = math.atan2(h, rad) - math.atan2(L3 * math.sin(q3), L2 + L3 * math.cos(q3))
    out[2] = q3
    return status


@njit(cache=True)
def _joint_rates_of_tip(c, s1, c1, s2, c2, s23, c23, bx, by, bz):
    """Solve J(q) qd = b using the arm's structure (trig of q given): the t-component gives qd1, the (r, z)
    plane a 2x2 system."""
    L2 = c[C_L2]
    L3 = c[C_L3]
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
def reference(c, task, t, ref, ee_ref):
    """Reference q_d, qd_d, qdd_d (written to ref[0:3], ref[3:6], ref[6:9]) and the desired tip at time t."""
    if task[T_KIND] == 0.0:
        for i in range(3):
            ref[i] = task[T_QF + i]
            ref[3 + i] = 0.0
            ref[6 + i] = 0.0
        ee_ref[0], ee_ref[1], ee_ref[2] = tip_position(c, ref[0], ref[1], ref[2])
        return
    w = task[T_OMEGA]
    ph = w * t + task[T_PHASE]
    sp = math.sin(ph)
    cp = math.cos(ph)
    p = np.empty(9)                            # p, pd, pdd
    for i in range(3):
        a = task[T_A + i]
        b = task[T_B + i]
        p[i] = task[T_C + i] + a * sp + b * cp
        p[3 + i] = w * (a * cp - b * sp)
        p[6 + i] = -w * w * (a * sp + b * cp)
        ee_ref[i] = p[i]
    if task[T_CLIP] != 0.0:
        _project_on_shell(c, p)
    inverse_kinematics(c, p[0], p[1], p[2], task[T_ELBOW], True, ref)
    dq1 = ref[0] - task[T_AZ]
    ref[0] = task[T_AZ] + dq1 - 2.0 * math.pi * math.floor(dq1 / (2.0 * math.pi) + 0.5)
    trig = arm_trig(ref[0], ref[1], ref[2])
    s1, c1, s2, c2, s23, c23 = trig
    w1, w2, w3 = _joint_rates_of_tip(c, *trig, p[3], p[4], p[5])
    ref[3], ref[4], ref[5] = w1, w2, w3
    # tip acceleration at zero joint acceleration, Jdot(q, qd) qd
    L2 = c[C_L2]
    L3 = c[C_L3]
    w23 = w2 + w3
    rad = L2 * c2 + L3 * c23
    rad_d = -(L2 * s2 * w2 + L3 * s23 * w23)
    rad_dd = -(L2 * c2 * w2 * w2 + L3 * c23 * w23 * w23)
    bx = -c1 * rad * w1 * w1 - 2.0 * s1 * w1 * rad_d + c1 * rad_dd
    by = -s1 * rad * w1 * w1 + 2.0 * c1 * w1 * rad_d + s1 * rad_dd
    bz = -(L2 * s2 * w2 * w2 + L3 * s23 * w23 * w23)
    ref[6], ref[7], ref[8] = _joint_rates_of_tip(c, *trig, p[6] - bx, p[7] - by, p[8] - bz)


@njit(cache=True)
def _project_on_shell(c, p):
    """Project a point beyond the reach radially onto the shell (1 - margin) * reach, with its time derivatives.

    p holds position, velocity and acceleration (9 values) and is changed in place."""
    dx = p[0]
    dy = p[1]
    dz = p[2] - c[C_D1]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    shell = (c[C_L2] + c[C_L3]) * (1.0 - REACH_MARGIN)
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
    p[2] = c[C_D1] + shell * u[2]
    for i in range(3):
        p[3 + i] = shell * ud[i]
        p[6 + i] = shell * udd[i]

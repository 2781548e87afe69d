"""Compiled reference of an arm's task (uwmanip_gym.arms.tasks): q_d(t), qd_d(t), qdd_d(t) of an ARM_TASK record.

A set-point task holds q_d = q_f (qd_d = qdd_d = 0). A path task moves the tip along the ellipse

    p(t) = c + A sin(w t + phi) + B cos(w t + phi)

with three joints m = (m0, m1, m2) (``task.moving``); every other joint holds its value of ``task.q_start``. The
moving joints' reference solves tip(q) = p(t) by Newton's method, q <- q + J_m^-1 (p(t) - tip(q)), with J_m the
3x3 tip Jacobian of the moving joints (column i: z_i x (tip - o_i), z_i joint i's axis and o_i its origin in the
world). Each solve starts from the previous control step's reference (the caller's ``q_ref``), so the reference
follows one branch of the inverse kinematics continuously; the iteration converges quadratically and stops
after a step below STEP_TOL (the iterate is then exact to rounding). The rates are analytic:

    qd_d = J_m^-1 pdot(t),    qdd_d = J_m^-1 (pddot(t) - Jdot qd_d),

with the tip's acceleration at zero joint acceleration, for revolute joints,

    Jdot qd = sum_i qd_i [(w_i x z_i) x (p - o_i) + z_i x (pdot - odot_i)],

w_i the angular velocity of link i and odot_i the velocity of its origin, both accumulated from the base out
(:func:`tip_bias_acceleration`). The 3x3 systems are solved by Cramer's rule written out: with the columns
a, b, d of J_m and det = a . (b x d), the rows of J_m^-1 are (b x d, d x a, a x b) / det.

Only IEEE arithmetic in a fixed order and :mod:`uwmanip_gym.portable`'s sin and cos, so the reference has the
same bits on every CPU. :func:`arm_reference` is what the env calls every step (no allocation);
:func:`batch_path_reference` walks a sequence of times with the same function and the same warm starts.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from uwmanip_gym import portable as pm
from uwmanip_gym._chain import frames, new_workspace
from uwmanip_gym.layouts import ARM_TASK, CHAIN, TASK_SETPOINT

__all__ = ["MAX_NEWTON", "MAX_NEWTON_STEP", "SINGULAR_TOL", "STEP_TOL", "arm_reference", "batch_jdot_qd",
           "batch_moving_sigma", "batch_path_reference", "path_start", "reference_once", "tip_bias_acceleration"]

STEP_TOL = 1e-12            # [rad] Newton stops after a step whose largest joint change is below this
MAX_NEWTON = 30             # Newton steps at most per solve
MAX_NEWTON_STEP = 0.2       # [rad] the longest step of any joint (a longer one is shortened: no leap of branch)
SINGULAR_TOL = 1e-9         # |det J_m| below this times |a| |b| |d| (the columns' norms): singular
START_DAMPING = 1e-3        # [m] damping of the least-squares steps that find a path's start (path_start)
START_ITERS = 500           # their number at most
START_TOL = 1e-10           # [m] their distance from the target before the Newton polish


# ---- the tip and the moving joints' Jacobian ------------------------------------------------------------------------
@njit(cache=True, inline='always')
def _axis(c, ws, i):
    """Joint i's unit axis z_i in the world (frames computed in ws)."""
    W = ws.W
    z0 = W[i, 0, 0] * c.axis[i, 0] + W[i, 0, 1] * c.axis[i, 1] + W[i, 0, 2] * c.axis[i, 2]
    z1 = W[i, 1, 0] * c.axis[i, 0] + W[i, 1, 1] * c.axis[i, 1] + W[i, 1, 2] * c.axis[i, 2]
    z2 = W[i, 2, 0] * c.axis[i, 0] + W[i, 2, 1] * c.axis[i, 1] + W[i, 2, 2] * c.axis[i, 2]
    return z0, z1, z2


@njit(cache=True, inline='always')
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline='always')
def _column(c, ws, i, p0, p1, p2):
    """Column i of the tip Jacobian, z_i x (p - o_i) (frames computed in ws)."""
    z0, z1, z2 = _axis(c, ws, i)
    o = ws.o
    return _cross(z0, z1, z2, p0 - o[i, 0], p1 - o[i, 1], p2 - o[i, 2])


@njit(cache=True, inline='always')
def _tip(c, ws):
    """The tool point in the world (frames computed in ws)."""
    W, o = ws.W, ws.o
    i = c.n - 1
    t0, t1, t2 = c.tip[0], c.tip[1], c.tip[2]
    return (o[i, 0] + W[i, 0, 0] * t0 + W[i, 0, 1] * t1 + W[i, 0, 2] * t2,
            o[i, 1] + W[i, 1, 0] * t0 + W[i, 1, 1] * t1 + W[i, 1, 2] * t2,
            o[i, 2] + W[i, 2, 0] * t0 + W[i, 2, 1] * t1 + W[i, 2, 2] * t2)


@njit(cache=True, inline='always')
def _tip_and_columns(c, q, m0, m1, m2, ws):
    """Frames of q in ws; the tip p and the moving joints' Jacobian columns a, b, d (12 floats)."""
    frames(c, q, ws)
    p0, p1, p2 = _tip(c, ws)
    a0, a1, a2 = _column(c, ws, m0, p0, p1, p2)
    b0, b1, b2 = _column(c, ws, m1, p0, p1, p2)
    d0, d1, d2 = _column(c, ws, m2, p0, p1, p2)
    return p0, p1, p2, a0, a1, a2, b0, b1, b2, d0, d1, d2


@njit(cache=True, inline='always')
def _inverse_rows(a0, a1, a2, b0, b1, b2, d0, d1, d2):
    """The rows of the inverse of the 3x3 matrix of columns a, b, d (Cramer: (b x d, d x a, a x b) / det), and
    whether it is regular (|det| > SINGULAR_TOL |a| |b| |d|)."""
    r00, r01, r02 = _cross(b0, b1, b2, d0, d1, d2)
    r10, r11, r12 = _cross(d0, d1, d2, a0, a1, a2)
    r20, r21, r22 = _cross(a0, a1, a2, b0, b1, b2)
    det = a0 * r00 + a1 * r01 + a2 * r02
    scale = (math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) * math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
             * math.sqrt(d0 * d0 + d1 * d1 + d2 * d2))
    regular = abs(det) > SINGULAR_TOL * scale and scale > 0.0
    inv = 1.0 / det if regular else 0.0
    return (r00 * inv, r01 * inv, r02 * inv, r10 * inv, r11 * inv, r12 * inv, r20 * inv, r21 * inv, r22 * inv,
            regular)


@njit(cache=True, inline='always')
def _newton(c, m0, m1, m2, x0, x1, x2, q, ws):
    """Newton's method on the moving joints of q (in place) until the tip is at x: returns (converged, the rows
    of J_m^-1 at the last evaluated q (9 floats)). A step longer than MAX_NEWTON_STEP is shortened to it."""
    converged = False
    i00 = i01 = i02 = i10 = i11 = i12 = i20 = i21 = i22 = 0.0
    for _ in range(MAX_NEWTON):
        p0, p1, p2, a0, a1, a2, b0, b1, b2, d0, d1, d2 = _tip_and_columns(c, q, m0, m1, m2, ws)
        i00, i01, i02, i10, i11, i12, i20, i21, i22, regular = _inverse_rows(a0, a1, a2, b0, b1, b2, d0, d1, d2)
        if not regular:
            return False, i00, i01, i02, i10, i11, i12, i20, i21, i22
        e0, e1, e2 = x0 - p0, x1 - p1, x2 - p2
        s0 = i00 * e0 + i01 * e1 + i02 * e2
        s1 = i10 * e0 + i11 * e1 + i12 * e2
        s2 = i20 * e0 + i21 * e1 + i22 * e2
        big = max(abs(s0), max(abs(s1), abs(s2)))
        if not big < math.inf:                   # NaN or inf (a non-finite target or warm start)
            return False, i00, i01, i02, i10, i11, i12, i20, i21, i22
        if big > MAX_NEWTON_STEP:
            f = MAX_NEWTON_STEP / big
            s0 *= f
            s1 *= f
            s2 *= f
        q[m0] += s0
        q[m1] += s1
        q[m2] += s2
        if big < STEP_TOL:
            converged = True
            break
    return converged, i00, i01, i02, i10, i11, i12, i20, i21, i22


# ---- the tip's acceleration at zero joint acceleration ------------------------------------------------------------
@njit(cache=True)
def tip_bias_acceleration(c, qd, ws, out):
    """Jdot(q, qd) qd, the tip's acceleration when qdd = 0, written to out (3,), for the frames of q already in ws
    (:func:`uwmanip_gym._chain.frames`): sum_i qd_i [(w_i x z_i) x (p - o_i) + z_i x (pdot - odot_i)], with
    pdot = J qd, w_i = sum_{j <= i} z_j qd_j and odot_i = odot_{i-1} + w_{i-1} x (o_i - o_{i-1})."""
    n = c.n
    o = ws.o
    p0, p1, p2 = _tip(c, ws)
    v0 = v1 = v2 = 0.0                           # pdot = J qd
    for i in range(n):
        j0, j1, j2 = _column(c, ws, i, p0, p1, p2)
        v0 += j0 * qd[i]
        v1 += j1 * qd[i]
        v2 += j2 * qd[i]
    w0 = w1 = w2 = 0.0                           # w_i
    u0 = u1 = u2 = 0.0                           # odot_i (the base's origin is fixed)
    g0 = g1 = g2 = 0.0
    for i in range(n):
        if i > 0:
            c0, c1, c2 = _cross(w0, w1, w2, o[i, 0] - o[i - 1, 0], o[i, 1] - o[i - 1, 1], o[i, 2] - o[i - 1, 2])
            u0 += c0
            u1 += c1
            u2 += c2
        z0, z1, z2 = _axis(c, ws, i)
        w = qd[i]
        w0 += z0 * w
        w1 += z1 * w
        w2 += z2 * w
        y0, y1, y2 = _cross(w0, w1, w2, z0, z1, z2)                                   # zdot_i
        h0, h1, h2 = _cross(y0, y1, y2, p0 - o[i, 0], p1 - o[i, 1], p2 - o[i, 2])
        k0, k1, k2 = _cross(z0, z1, z2, v0 - u0, v1 - u1, v2 - u2)
        g0 += w * (h0 + k0)
        g1 += w * (h1 + k1)
        g2 += w * (h2 + k2)
    out[0] = g0
    out[1] = g1
    out[2] = g2


# ---- the reference --------------------------------------------------------------------------------------------------
@njit(cache=True)
def arm_reference(c, task, t, ws, q_ref, qd_ref, qdd_ref, ee_ref):
    """The reference of the task record at time t [s]: q_d, qd_d, qdd_d written to q_ref, qd_ref, qdd_ref (c.n,)
    and the desired tip to ee_ref (3,).

    Args:
        c: a CHAIN record (the nominal arm: only its kinematics are read).
        task: an ARM_TASK record.
        t: time [s].
        ws: a CHAIN_WORKSPACE record (scratch: its frames R, W, o and its h are overwritten).
        q_ref: for a path, on entry the warm start of the moving joints (the previous step's reference, or
            task.q_start at t = 0); on return the reference.
        qd_ref, qdd_ref: the reference's rates [rad/s, rad/s^2] (held joints: 0).
        ee_ref: the desired tip p(t) (set-point: the tip at q_f) [m].

    Returns:
        True; False if Newton's method does not converge in MAX_NEWTON steps or J_m is singular, and then q_ref
        keeps the warm start, qd_ref and qdd_ref are 0 and ee_ref is p(t).
    """
    n = c.n
    if task.kind == TASK_SETPOINT:
        for i in range(n):
            q_ref[i] = task.qf[i]
            qd_ref[i] = 0.0
            qdd_ref[i] = 0.0
        frames(c, q_ref, ws)
        ee_ref[0], ee_ref[1], ee_ref[2] = _tip(c, ws)
        return True
    m0, m1, m2 = task.moving[0], task.moving[1], task.moving[2]
    for i in range(n):
        qd_ref[i] = 0.0
        qdd_ref[i] = 0.0
        if i != m0 and i != m1 and i != m2:
            q_ref[i] = task.q_start[i]
    w = task.omega
    sp, cp = pm.sincos(w * t + task.phase)
    x0 = task.center[0] + task.axis_sin[0] * sp + task.axis_cos[0] * cp
    x1 = task.center[1] + task.axis_sin[1] * sp + task.axis_cos[1] * cp
    x2 = task.center[2] + task.axis_sin[2] * sp + task.axis_cos[2] * cp
    ee_ref[0], ee_ref[1], ee_ref[2] = x0, x1, x2
    warm0, warm1, warm2 = q_ref[m0], q_ref[m1], q_ref[m2]
    ok, i00, i01, i02, i10, i11, i12, i20, i21, i22 = _newton(c, m0, m1, m2, x0, x1, x2, q_ref, ws)
    if not ok:
        q_ref[m0], q_ref[m1], q_ref[m2] = warm0, warm1, warm2
        return False
    # pdot, and pddot minus the tip's acceleration at qdd = 0 (the frames in ws are those of the last evaluation)
    v0 = w * (task.axis_sin[0] * cp - task.axis_cos[0] * sp)
    v1 = w * (task.axis_sin[1] * cp - task.axis_cos[1] * sp)
    v2 = w * (task.axis_sin[2] * cp - task.axis_cos[2] * sp)
    qd_ref[m0] = i00 * v0 + i01 * v1 + i02 * v2
    qd_ref[m1] = i10 * v0 + i11 * v1 + i12 * v2
    qd_ref[m2] = i20 * v0 + i21 * v1 + i22 * v2
    bias = ws.h                                  # scratch (3 of its 6 entries)
    tip_bias_acceleration(c, qd_ref, ws, bias)
    w2 = w * w
    g0 = -w2 * (task.axis_sin[0] * sp + task.axis_cos[0] * cp) - bias[0]
    g1 = -w2 * (task.axis_sin[1] * sp + task.axis_cos[1] * cp) - bias[1]
    g2 = -w2 * (task.axis_sin[2] * sp + task.axis_cos[2] * cp) - bias[2]
    qdd_ref[m0] = i00 * g0 + i01 * g1 + i02 * g2
    qdd_ref[m1] = i10 * g0 + i11 * g1 + i12 * g2
    qdd_ref[m2] = i20 * g0 + i21 * g1 + i22 * g2
    return True


# ---- entry points for Python (a CHAIN buffer and an ARM_TASK buffer in, float64 arrays out) ------------------------
@njit(cache=True)
def batch_path_reference(coef, task_buf, times, q0, out_q, out_qd, out_qdd, out_ee, ok):
    """:func:`arm_reference` at each of ``times`` (K,) in turn, each solve warm-started from the one before (the
    first from q0 (n,)): the sequence an env computes stepping through the same times. Writes out_q, out_qd,
    out_qdd (K, n), out_ee (K, 3) and ok (K,) (bool); returns whether all converged."""
    return _batch_path_reference(coef, task_buf, times, q0, out_q, out_qd, out_qdd, out_ee, ok, new_workspace())


@njit(cache=True)
def _batch_path_reference(coef, task_buf, times, q0, out_q, out_qd, out_qdd, out_ee, ok, wsa):
    ws = wsa[0]                     # the record of a workspace array the caller holds
    c = coef.view(CHAIN)[0]
    task = task_buf.view(ARM_TASK)[0]
    n = c.n
    q = np.empty(n)
    qd = np.empty(n)
    qdd = np.empty(n)
    ee = np.empty(3)
    for i in range(n):
        q[i] = q0[i]
    good = True
    for k in range(times.shape[0]):
        ok[k] = arm_reference(c, task, times[k], ws, q, qd, qdd, ee)
        good &= ok[k]
        for i in range(n):
            out_q[k, i] = q[i]
            out_qd[k, i] = qd[i]
            out_qdd[k, i] = qdd[i]
        for i in range(3):
            out_ee[k, i] = ee[i]
    return good


@njit(cache=True)
def reference_once(coef, task_buf, t, q_ref, qd_ref, qdd_ref, ee_ref):
    """:func:`arm_reference` of a CHAIN buffer and an ARM_TASK buffer (one call, its own workspace)."""
    return _reference_once(coef, task_buf, t, q_ref, qd_ref, qdd_ref, ee_ref, new_workspace())


@njit(cache=True)
def _reference_once(coef, task_buf, t, q_ref, qd_ref, qdd_ref, ee_ref, wsa):
    ws = wsa[0]                     # the record of a workspace array the caller holds
    return arm_reference(coef.view(CHAIN)[0], task_buf.view(ARM_TASK)[0], t, ws, q_ref, qd_ref, qdd_ref, ee_ref)


@njit(cache=True)
def batch_jdot_qd(coef, q, qd, out):
    """Jdot(q, qd) qd (:func:`tip_bias_acceleration`) for each row of q, qd (N, n), written to out (N, 3)."""
    return _batch_jdot_qd(coef, q, qd, out, new_workspace())


@njit(cache=True)
def _batch_jdot_qd(coef, q, qd, out, wsa):
    ws = wsa[0]                     # the record of a workspace array the caller holds
    c = coef.view(CHAIN)[0]
    for b in range(q.shape[0]):
        frames(c, q[b], ws)
        tip_bias_acceleration(c, qd[b], ws, out[b])


@njit(cache=True, inline='always')
def _largest_eigenvalue(s00, s01, s02, s11, s12, s22):
    """The largest eigenvalue of a symmetric positive semidefinite 3x3 matrix (the trigonometric closed form:
    accurate for the largest one)."""
    m = (s00 + s11 + s22) / 3.0
    k00, k11, k22 = s00 - m, s11 - m, s22 - m
    off = s01 * s01 + s02 * s02 + s12 * s12
    p = (k00 * k00 + k11 * k11 + k22 * k22 + 2.0 * off) / 6.0
    if p <= 0.0:
        return m
    det = (k00 * (k11 * k22 - s12 * s12) - s01 * (s01 * k22 - s12 * s02) + s02 * (s01 * s12 - k11 * s02))
    r = det / (2.0 * p * math.sqrt(p))
    r = min(1.0, max(-1.0, r))
    return m + 2.0 * math.sqrt(p) * pm.cos(pm.acos(r) / 3.0)


@njit(cache=True)
def batch_moving_sigma(coef, task_buf, q, out):
    """The smallest singular value of the moving joints' Jacobian J_m [m/rad] at each row of q (N, n), written to
    out (N,): 1 / sqrt(the largest eigenvalue of J_m^-1 J_m^-T); 0 where J_m is singular."""
    return _batch_moving_sigma(coef, task_buf, q, out, new_workspace())


@njit(cache=True)
def _batch_moving_sigma(coef, task_buf, q, out, wsa):
    ws = wsa[0]                     # the record of a workspace array the caller holds
    c = coef.view(CHAIN)[0]
    task = task_buf.view(ARM_TASK)[0]
    m0, m1, m2 = task.moving[0], task.moving[1], task.moving[2]
    for b in range(q.shape[0]):
        _, _, _, a0, a1, a2, b0, b1, b2, d0, d1, d2 = _tip_and_columns(c, q[b], m0, m1, m2, ws)
        i00, i01, i02, i10, i11, i12, i20, i21, i22, regular = _inverse_rows(a0, a1, a2, b0, b1, b2, d0, d1, d2)
        if not regular:
            out[b] = 0.0
            continue
        s00 = i00 * i00 + i01 * i01 + i02 * i02
        s01 = i00 * i10 + i01 * i11 + i02 * i12
        s02 = i00 * i20 + i01 * i21 + i02 * i22
        s11 = i10 * i10 + i11 * i11 + i12 * i12
        s12 = i10 * i20 + i11 * i21 + i12 * i22
        s22 = i20 * i20 + i21 * i21 + i22 * i22
        out[b] = 1.0 / math.sqrt(_largest_eigenvalue(s00, s01, s02, s11, s12, s22))


@njit(cache=True)
def path_start(coef, task_buf, posture, lower, upper, q):
    """The path's start: joint angles with the tip at p(0), the held joints at ``posture`` (n,) and the moving
    ones found from ``posture`` by damped least squares (steps dq = J_m^T (J_m J_m^T + damping^2 1)^-1 e,
    shortened to MAX_NEWTON_STEP, clamped to [lower, upper]) and polished by Newton's method; written to q (n,).
    Returns the tip's final distance from p(0) [m] (inf if the polish fails)."""
    return _path_start(coef, task_buf, posture, lower, upper, q, new_workspace())


@njit(cache=True)
def _path_start(coef, task_buf, posture, lower, upper, q, wsa):
    ws = wsa[0]                     # the record of a workspace array the caller holds
    c = coef.view(CHAIN)[0]
    task = task_buf.view(ARM_TASK)[0]
    m0, m1, m2 = task.moving[0], task.moving[1], task.moving[2]
    for i in range(c.n):
        q[i] = posture[i]
    sp, cp = pm.sincos(task.phase)
    x0 = task.center[0] + task.axis_sin[0] * sp + task.axis_cos[0] * cp
    x1 = task.center[1] + task.axis_sin[1] * sp + task.axis_cos[1] * cp
    x2 = task.center[2] + task.axis_sin[2] * sp + task.axis_cos[2] * cp
    lam2 = START_DAMPING * START_DAMPING
    for _ in range(START_ITERS):
        p0, p1, p2, a0, a1, a2, b0, b1, b2, d0, d1, d2 = _tip_and_columns(c, q, m0, m1, m2, ws)
        e0, e1, e2 = x0 - p0, x1 - p1, x2 - p2
        if math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) < START_TOL:
            break
        # y = (J J^T + lam^2 1)^-1 e, J J^T = a a^T + b b^T + d d^T (symmetric positive definite), by Cramer
        s00 = a0 * a0 + b0 * b0 + d0 * d0 + lam2
        s01 = a0 * a1 + b0 * b1 + d0 * d1
        s02 = a0 * a2 + b0 * b2 + d0 * d2
        s11 = a1 * a1 + b1 * b1 + d1 * d1 + lam2
        s12 = a1 * a2 + b1 * b2 + d1 * d2
        s22 = a2 * a2 + b2 * b2 + d2 * d2 + lam2
        r00, r01, r02, r10, r11, r12, r20, r21, r22, regular = _inverse_rows(s00, s01, s02, s01, s11, s12,
                                                                             s02, s12, s22)
        if not regular:
            break
        y0 = r00 * e0 + r01 * e1 + r02 * e2
        y1 = r10 * e0 + r11 * e1 + r12 * e2
        y2 = r20 * e0 + r21 * e1 + r22 * e2
        s0 = a0 * y0 + a1 * y1 + a2 * y2
        s1 = b0 * y0 + b1 * y1 + b2 * y2
        s2 = d0 * y0 + d1 * y1 + d2 * y2
        big = max(abs(s0), max(abs(s1), abs(s2)))
        f = 1.0 if big <= MAX_NEWTON_STEP else MAX_NEWTON_STEP / big
        q[m0] = min(upper[m0], max(lower[m0], q[m0] + f * s0))
        q[m1] = min(upper[m1], max(lower[m1], q[m1] + f * s1))
        q[m2] = min(upper[m2], max(lower[m2], q[m2] + f * s2))
    ok, _, _, _, _, _, _, _, _, _ = _newton(c, m0, m1, m2, x0, x1, x2, q, ws)
    if not ok:
        return math.inf
    frames(c, q, ws)
    p0, p1, p2 = _tip(c, ws)
    e0, e1, e2 = x0 - p0, x1 - p1, x2 - p2
    return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)

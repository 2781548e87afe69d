"""Independent textbook reference for the arm's dynamics, written from scratch in numpy.

Nothing here imports the package's kernels or reuses its closed-form coefficients: the only input is an
:class:`~uwmanip_gym.params.ArmParams` (read for its raw lengths, radii, densities, ...). The formulation is the
standard one of a serial chain of rigid bodies:

* each link's centre of mass p_k(q) and rotation R_k(q) come from the chain of elementary rotations;
* the geometric Jacobians are Jv_k[:, i] = z_i x (p_k - o_i), Jw_k[:, i] = z_i for the joints i that move link k;
* M(q) = sum_k m_k Jv_k^T Jv_k + Jw_k^T R_k I_k R_k^T Jw_k (+ the payload point mass at the tip);
* in a fluid, the added mass is integrated numerically over many midpoint strips of each link, from the normal
  component of each strip's velocity: T_added = 0.5 int m_a |(I - u u^T) v(s)|^2 ds;
* dM/dq by complex-step differentiation (every function here is complex-analytic in q, so derivatives are exact
  to rounding), C(q, qd) from the Christoffel symbols of M, G(q) from the complex-step gradient of the potential
  of gravity minus buoyancy;
* the Morison drag (normal quadratic drag, axial skin friction, linear damping) integrated over many strips.

Frames (world): z up. Joint 1 turns about world z. Joint 2 sits at the shoulder o2 = (0, 0, d1); joints 2 and 3
turn about the horizontal axis a = Rz(q1) (0, -1, 0) (so that q2 > 0 lifts the arm). A link's body frame has its
x axis along the link.
"""

from __future__ import annotations

import numpy as np

COMPLEX_STEP = 1e-30


# ---- elementary rotations (complex-safe) ----------------------------------------------------------------------
def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    z, o = 0.0 * a, 1.0 + 0.0 * a
    return np.array([[c, -s, z], [s, c, z], [z, z, o]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    z, o = 0.0 * a, 1.0 + 0.0 * a
    return np.array([[c, z, s], [z, o, z], [-s, z, c]])


def cross(a, b):
    """Cross product along the last axis, without conjugation (complex-analytic)."""
    a = np.asarray(a)
    b = np.asarray(b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def cylinder_inertia(m, r, L):
    """Inertia tensor of a solid cylinder about its centre, axis along the body x axis."""
    axial = 0.5 * m * r * r
    transverse = m * (3.0 * r * r + L * L) / 12.0
    return np.diag([axial, transverse, transverse])


# ---- kinematics of the chain --------------------------------------------------------------------------------
def joint_axes(q):
    """World joint axes z_i and points o_i on them."""
    q = np.asarray(q)
    z1 = np.array([0.0, 0.0, 1.0]) + 0.0 * q[0]
    a = rot_z(q[0]) @ np.array([0.0, -1.0, 0.0])
    return z1, a


def chain(params, q):
    """Joint origins, link rotations and link directions for q (complex-safe).

    Returns dict with o1 (base), o2 (shoulder), o3 (elbow), tip, R1 (column), R2, R3 (links 2, 3), u2, u3 (axes)
    and the joint axes z1, a (joint 2 and 3 share a).
    """
    q = np.asarray(q)
    d1, L2, L3 = params.lengths
    R1 = rot_z(q[0])
    # rotating by -q2 about the body y axis raises the link's x axis for q2 > 0
    R2 = R1 @ rot_y(-q[1])
    R3 = R1 @ rot_y(-(q[1] + q[2]))
    ex = np.array([1.0, 0.0, 0.0])
    u2 = R2 @ ex
    u3 = R3 @ ex
    o1 = np.zeros(3) + 0.0 * q[0]
    o2 = np.array([0.0, 0.0, d1]) + 0.0 * q[0]
    o3 = o2 + L2 * u2
    tip = o3 + L3 * u3
    z1, a = joint_axes(q)
    return dict(o1=o1, o2=o2, o3=o3, tip=tip, R1=R1, R2=R2, R3=R3, u2=u2, u3=u3, z1=z1, a=a)


def tip_position(params, q):
    return chain(params, q)["tip"]


def point_jacobian(ch, p, link):
    """Geometric Jacobian (3, 3) (or (..., 3, 3) for points p of shape (..., 3)) of a point of `link` (1, 2, 3)."""
    p = np.asarray(p)
    cols = [cross(ch["z1"], p - ch["o1"])]
    cols.append(cross(ch["a"], p - ch["o2"]) if link >= 2 else 0.0 * p)
    cols.append(cross(ch["a"], p - ch["o3"]) if link >= 3 else 0.0 * p)
    return np.stack(cols, axis=-1)


def angular_jacobian(ch, link):
    zero = 0.0 * ch["z1"]
    cols = [ch["z1"], ch["a"] if link >= 2 else zero, ch["a"] if link >= 3 else zero]
    return np.stack(cols, axis=-1)


def link_bodies(params, q):
    """Per body: (mass, COM position, rotation, body inertia about the COM, link index)."""
    d1, L2, L3 = params.lengths
    r1, r2, r3 = params.radii
    rho_s = params.density
    m = [rho_s * np.pi * r * r * L for r, L in zip(params.radii, params.lengths)]
    ch = chain(params, q)
    # the column: body z axis vertical; only its inertia about z enters because Jw_1 = [z, 0, 0]
    I1 = np.diag([m[0] * (3 * r1 * r1 + d1 * d1) / 12.0, m[0] * (3 * r1 * r1 + d1 * d1) / 12.0,
                  0.5 * m[0] * r1 * r1])
    bodies = [
        (m[0], ch["o1"] + np.array([0.0, 0.0, 0.5 * d1]), ch["R1"], I1, 1),
        (m[1], ch["o2"] + 0.5 * L2 * ch["u2"], ch["R2"], cylinder_inertia(m[1], r2, L2), 2),
        (m[2], ch["o3"] + 0.5 * L3 * ch["u3"], ch["R3"], cylinder_inertia(m[2], r3, L3), 3),
    ]
    return bodies, ch


# ---- mass matrix ---------------------------------------------------------------------------------------------
def rigid_mass_matrix(params, q):
    """Rigid-body mass matrix (links + payload point mass), no fluid."""
    bodies, ch = link_bodies(params, q)
    M = 0.0
    for m, p, R, I, link in bodies:
        Jv = point_jacobian(ch, p, link)
        Jw = angular_jacobian(ch, link)
        M = M + m * Jv.T @ Jv + Jw.T @ (R @ I @ R.T) @ Jw
    if params.payload_mass:
        Jt = point_jacobian(ch, ch["tip"], 3)
        M = M + params.payload_mass * Jt.T @ Jt
    return M


def added_mass_matrix(params, q, n_strips=2000):
    """Added mass of links 2 and 3 by midpoint strips: 0.5 qd^T Ma qd = 0.5 sum m_a ds |v_normal|^2."""
    ch = chain(params, q)
    rho = params.fluid_density
    ca = params.added_mass_coefficient
    _, L2, L3 = params.lengths
    Ma = 0.0
    for link, L, r, origin, u in ((2, L2, params.radii[1], ch["o2"], ch["u2"]),
                                  (3, L3, params.radii[2], ch["o3"], ch["u3"])):
        ds = L / n_strips
        s = (np.arange(n_strips) + 0.5) * ds
        pts = origin[None, :] + s[:, None] * u[None, :]            # (n, 3)
        J = point_jacobian(ch, pts, link)                            # (n, 3, 3)
        P = np.eye(3) - np.outer(u, u)                               # normal projector (u real-analytic)
        Jn = np.einsum("ab,nbj->naj", P, J)
        ma = ca * rho * np.pi * r * r
        Ma = Ma + ma * ds * np.einsum("naj,nak->jk", Jn, Jn)
    return Ma


def mass_matrix(params, q, n_strips=2000):
    M = rigid_mass_matrix(params, q)
    if params.fluid_density > 0.0 and params.added_mass_coefficient > 0.0:
        M = M + added_mass_matrix(params, q, n_strips)
    return M


def mass_matrix_gradient(params, q, n_strips=2000):
    """dM/dq_i by complex step, indexed [i, j, k]."""
    q = np.asarray(q, dtype=float)
    out = np.empty((3, 3, 3))
    for i in range(3):
        qc = q.astype(complex)
        qc[i] += 1j * COMPLEX_STEP
        out[i] = np.imag(mass_matrix(params, qc, n_strips)) / COMPLEX_STEP
    return out


def coriolis_matrix(params, q, qd, n_strips=2000):
    """C_kj = sum_i Gamma_ijk qd_i with Gamma_ijk = 0.5 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k)."""
    dM = mass_matrix_gradient(params, q, n_strips)
    qd = np.asarray(qd, dtype=float)
    C = np.zeros((3, 3))
    for k in range(3):
        for j in range(3):
            for i in range(3):
                C[k, j] += 0.5 * (dM[i, k, j] + dM[j, k, i] - dM[k, i, j]) * qd[i]
    return C


def coriolis_torque(params, q, qd, n_strips=2000):
    return coriolis_matrix(params, q, qd, n_strips) @ np.asarray(qd, dtype=float)


# ---- potential and gravity ---------------------------------------------------------------------------------
def potential_energy(params, q):
    """Gravity minus buoyancy (buoyancy acting at each link's centre), absolute heights above the base."""
    bodies, ch = link_bodies(params, q)
    g = params.gravity
    rho = params.fluid_density
    V = 0.0
    for (m, p, _, _, _), vol in zip(bodies, params.volumes):
        V = V + (m - rho * vol) * g * p[2]
    V = V + params.payload_mass * g * ch["tip"][2]
    return V


def gravity_vector(params, q):
    q = np.asarray(q, dtype=float)
    out = np.empty(3)
    for i in range(3):
        qc = q.astype(complex)
        qc[i] += 1j * COMPLEX_STEP
        out[i] = np.imag(potential_energy(params, qc)) / COMPLEX_STEP
    return out


def forward_dynamics_air(params, q, qd, tau):
    """qdd of the rigid arm with no fluid forces: M qdd = tau - C qd - G."""
    M = mass_matrix(params, q)
    return np.linalg.solve(M, np.asarray(tau, float) - coriolis_torque(params, q, qd) - gravity_vector(params, q))


# ---- Morison drag (many strips) ------------------------------------------------------------------------------
def hydro_generalized_force(params, q, qd, current=(0.0, 0.0, 0.0), n_strips=2000):
    """Generalized force Q of the strip drag on links 2, 3 and the column skin friction (acts on the RHS).

    Per unit length on a strip with relative velocity w = v_strip - v_water, axis u:
      normal  f_n = -(0.5 rho Cd 2r |w_n| + rho c_lin) w_n,
      axial   f_a = -(0.5 rho Cf 2 pi r |w_a| + rho c_lin) w_a.
    Column: skin friction on its rotating surface, torque -(0.5 rho Cf (r1 |qd1|)^2)(2 pi r1 d1) r1 sign(qd1).
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    v = np.asarray(current, dtype=float)
    rho = params.fluid_density
    cd, cf, cl = params.drag_coefficient, params.skin_friction_coefficient, params.linear_damping
    d1, L2, L3 = params.lengths
    r1 = params.radii[0]
    ch = chain(params, q)
    Q = np.zeros(3)
    for link, L, r, origin, u in ((2, L2, params.radii[1], ch["o2"], ch["u2"]),
                                  (3, L3, params.radii[2], ch["o3"], ch["u3"])):
        ds = L / n_strips
        s = (np.arange(n_strips) + 0.5) * ds
        pts = origin[None, :] + s[:, None] * u[None, :]
        J = point_jacobian(ch, pts, link)
        w = J @ qd - v[None, :]
        wa = w @ u
        wn = w - wa[:, None] * u[None, :]
        wn_norm = np.linalg.norm(wn, axis=1)
        f = (-(0.5 * rho * cd * 2 * r * wn_norm + rho * cl)[:, None] * wn
             - (0.5 * rho * cf * 2 * np.pi * r * np.abs(wa) + rho * cl)[:, None] * wa[:, None] * u[None, :])
        Q += ds * np.einsum("naj,na->j", J, f)
    surf = r1 * qd[0]
    Q[0] += -0.5 * rho * cf * abs(surf) * surf * (2 * np.pi * r1 * d1) * r1
    return Q

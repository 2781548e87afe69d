"""The arm's kinematics and dynamics: M(q) qdd + C(q, qd) qd + D(q, qd, v) + G(q) = tau.

:class:`ArmModel` is the public, readable API over the compiled kernels in :mod:`uwmanip_gym._kernels`; the
environments call the same kernels, so there is one implementation of the physics. Every method accepts one
state (shape (3,)) or a batch (shape (N, 3)) and returns arrays of the matching shape. All quantities are SI.
The derivation (full 3-D rigid-body kinetic energy of cylinders, Morison strip theory for added mass and drag,
buoyancy) is in docs/model.md.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from uwmanip_gym import _kernels as K
from uwmanip_gym.params import ArmParams

__all__ = ["ArmModel", "coefficients"]

ELBOW_BRANCHES = {"down": 1.0, "up": -1.0}


def coefficients(params: ArmParams, **changes: float) -> np.ndarray:
    """Pack the integrals of the mass, buoyancy and drag distribution that the kernels need.

    ``changes`` override scalar fields of params (the env's fast path for an episode's plant; the values are
    already validated draws, so no ArmParams is built)."""
    p = {"density": params.density, "payload_mass": params.payload_mass, "fluid_density": params.fluid_density,
         "gravity": params.gravity, "added_mass_coefficient": params.added_mass_coefficient,
         "drag_coefficient": params.drag_coefficient, "skin_friction_coefficient": params.skin_friction_coefficient,
         "linear_damping": params.linear_damping}
    unknown = set(changes) - set(p)
    if unknown:
        raise ValueError(f"coefficients() can change only {sorted(p)}, got {sorted(unknown)}")
    p.update(changes)
    d1, L2, L3 = params.lengths
    r1, r2, r3 = params.radii
    V1, V2, V3 = params.volumes
    m1, m2, m3 = (p["density"] * v for v in (V1, V2, V3))
    rho = p["fluid_density"]
    ca = p["added_mass_coefficient"]
    mp = p["payload_mass"]
    g = p["gravity"]
    mu_n2 = m2 / L2 + ca * rho * math.pi * r2 * r2      # normal mass per length: rigid + added
    mu_n3 = m3 / L3 + ca * rho * math.pi * r3 * r3
    w2 = m2 - rho * V2                                   # weight minus buoyancy, as a mass
    w3 = m3 - rho * V3
    c = np.zeros(K.N_COEF)
    c[K.C_D1], c[K.C_L2], c[K.C_L3] = d1, L2, L3
    c[K.C_IZ1] = 0.5 * m1 * r1 * r1
    c[K.C_A22] = mu_n2 * L2 ** 3 / 3.0
    c[K.C_K2] = 0.25 * m2 * r2 * r2
    c[K.C_K3] = 0.25 * m3 * r3 * r3
    c[K.C_N0] = mu_n3 * L3 + mp
    c[K.C_N1] = mu_n3 * L3 ** 2 / 2.0 + mp * L3
    c[K.C_N2] = mu_n3 * L3 ** 3 / 3.0 + mp * L3 * L3
    c[K.C_A0] = m3 + mp
    c[K.C_G2] = g * (0.5 * w2 * L2 + (w3 + mp) * L2)
    c[K.C_G3] = g * (0.5 * w3 * L3 + mp * L3)
    c[K.C_KD2] = rho * p["drag_coefficient"] * r2
    c[K.C_KD3] = rho * p["drag_coefficient"] * r3
    c[K.C_KF2] = math.pi * rho * p["skin_friction_coefficient"] * r2
    c[K.C_KF3] = math.pi * rho * p["skin_friction_coefficient"] * r3
    c[K.C_KL] = rho * p["linear_damping"]
    c[K.C_KCOL] = math.pi * rho * p["skin_friction_coefficient"] * d1 * r1 ** 4
    return c


# ---- batched loops over the kernels ---------------------------------------------------------------------------
@njit(cache=True)
def _trig(q):
    s2 = math.sin(q[1])
    c2 = math.cos(q[1])
    s3 = math.sin(q[2])
    c3 = math.cos(q[2])
    return s2, c2, s3, c3, s2 * c3 + c2 * s3, c2 * c3 - s2 * s3


@njit(cache=True)
def _mass_batch(c, q, out):
    for n in range(q.shape[0]):
        m11, m22, m23, m33 = K.mass_entries(c, *_trig(q[n]))
        out[n, 0, 0] = m11
        out[n, 1, 1] = m22
        out[n, 1, 2] = m23
        out[n, 2, 1] = m23
        out[n, 2, 2] = m33


@njit(cache=True)
def _mass_gradient_batch(c, q, out):
    """out[n, i] = dM/dq_i at q[n]."""
    for n in range(q.shape[0]):
        d11_2, d11_3, d22_3, d23_3 = K.mass_derivatives(c, *_trig(q[n]))
        out[n, 1, 0, 0] = d11_2
        out[n, 2, 0, 0] = d11_3
        out[n, 2, 1, 1] = d22_3
        out[n, 2, 1, 2] = d23_3
        out[n, 2, 2, 1] = d23_3


@njit(cache=True)
def _coriolis_batch(c, q, qd, out):
    for n in range(q.shape[0]):
        out[n, 0], out[n, 1], out[n, 2] = K.coriolis_entries(c, *_trig(q[n]), qd[n, 0], qd[n, 1], qd[n, 2])


@njit(cache=True)
def _gravity_batch(c, q, out):
    for n in range(q.shape[0]):
        s2, c2, s3, c3, s23, c23 = _trig(q[n])
        out[n, 1], out[n, 2] = K.gravity_entries(c, c2, c23)


@njit(cache=True)
def _hydro_batch(c, q, qd, v, out):
    for n in range(q.shape[0]):
        s2, c2, s3, c3, s23, c23 = _trig(q[n])
        out[n, 0], out[n, 1], out[n, 2] = K.hydro_entries(
            c, math.sin(q[n, 0]), math.cos(q[n, 0]), s2, c2, s23, c23,
            qd[n, 0], qd[n, 1], qd[n, 2], v[n, 0], v[n, 1], v[n, 2])


@njit(cache=True)
def _forward_batch(c, q, qd, tau, v, out):
    for n in range(q.shape[0]):
        out[n, 0], out[n, 1], out[n, 2] = K.accelerations(
            c, q[n, 0], q[n, 1], q[n, 2], qd[n, 0], qd[n, 1], qd[n, 2],
            tau[n, 0], tau[n, 1], tau[n, 2], v[n, 0], v[n, 1], v[n, 2])


@njit(cache=True)
def _fk_batch(c, q, out):
    for n in range(q.shape[0]):
        out[n, 0], out[n, 1], out[n, 2] = K.tip_position(c, q[n, 0], q[n, 1], q[n, 2])


@njit(cache=True)
def _jacobian_batch(c, q, out):
    for n in range(q.shape[0]):
        K.tip_jacobian(c, q[n, 0], q[n, 1], q[n, 2], out[n])


@njit(cache=True)
def _ik_batch(c, p, elbow, clip, out, status):
    for n in range(p.shape[0]):
        status[n] = K.inverse_kinematics(c, p[n, 0], p[n, 1], p[n, 2], elbow, clip, out[n])


def _batch(x, name: str) -> tuple[np.ndarray, bool]:
    """Return x as a finite float (N, 3) array and whether it was a single vector."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf: {arr}")
    return np.ascontiguousarray(arr.reshape(-1, 3)), arr.ndim == 1


def _batches(**named) -> tuple[list[np.ndarray], bool]:
    """Validate several (3,) / (N, 3) inputs and broadcast single rows to the common batch length.

    Returns the (N, 3) arrays (in argument order) and whether the result is a single state (all inputs (3,)).
    ``None`` values (an omitted current) become zeros.
    """
    arrays, singles = {}, []
    for name, x in named.items():
        if x is None:
            continue
        arrays[name], single = _batch(x, name)
        singles.append(single)
    n = max(len(a) for a in arrays.values())
    for name, a in arrays.items():
        if len(a) not in (1, n):
            lengths = {k: len(v) for k, v in arrays.items()}
            raise ValueError(f"batched inputs must have the same length (or length 1), got {lengths}")
    out = [np.zeros((n, 3)) if named[name] is None else
           (np.ascontiguousarray(np.broadcast_to(arrays[name], (n, 3))) if len(arrays[name]) != n
            else arrays[name]) for name in named]
    return out, all(singles)


def _like(single: bool, out: np.ndarray) -> np.ndarray:
    return out[0] if single else out


class ArmModel:
    """Kinematics and dynamics of one arm (a plant or a controller's nominal model).

    Args:
        params: the arm's physical parameters.

    Conventions: ``q`` joint angles [rad], ``qd`` joint rates [rad/s], ``tau`` joint torques [N m], ``current``
    the world-frame water velocity [m/s] (default still water). The equation of motion is
    ``M(q) qdd + C(q, qd) qd + D(q, qd, current) + G(q) = tau`` where D is the hydrodynamic damping torque
    (drag, skin friction, linear damping) and G gravity minus buoyancy; added mass is part of M and C.
    """

    def __init__(self, params: ArmParams | None = None):
        self.params = params if params is not None else ArmParams()
        if not isinstance(self.params, ArmParams):
            raise TypeError(f"params must be an ArmParams, got {type(self.params).__name__}")
        self._c = coefficients(self.params)
        self._c.setflags(write=False)

    def __repr__(self) -> str:
        return f"ArmModel({self.params!r})"

    @property
    def coefficients(self) -> np.ndarray:
        """The packed coefficient vector the compiled kernels use (read-only)."""
        return self._c

    # ---- kinematics -------------------------------------------------------------------------------------------
    def fk(self, q) -> np.ndarray:
        """Tip position (x, y, z) in the base frame [m]."""
        (qb,), single = _batches(q=q)
        out = np.empty_like(qb)
        _fk_batch(self._c, qb, out)
        return _like(single, out)

    def jacobian(self, q) -> np.ndarray:
        """Tip Jacobian d(x, y, z)/dq, shape (3, 3) or (N, 3, 3)."""
        (qb,), single = _batches(q=q)
        out = np.empty((len(qb), 3, 3))
        _jacobian_batch(self._c, qb, out)
        return _like(single, out)

    def ik(self, p, elbow: str = "down", clip: bool = False) -> np.ndarray:
        """Joint angles that put the tip at p.

        Args:
            p: tip position(s) in the base frame [m], shape (3,) or (N, 3).
            elbow: ``"down"`` for the q3 >= 0 branch (the paper's q0 and qf lie on it) or ``"up"`` for q3 <= 0.
            clip: project unreachable points onto the nearest reachable point instead of raising.

        Raises:
            ValueError: for an unreachable point (unless ``clip``) or an unknown branch.
        """
        if elbow not in ELBOW_BRANCHES:
            raise ValueError(f"elbow must be one of {sorted(ELBOW_BRANCHES)}, got {elbow!r}")
        (pb,), single = _batches(p=p)
        out = np.empty_like(pb)
        status = np.empty(len(pb), dtype=np.int64)
        _ik_batch(self._c, pb, ELBOW_BRANCHES[elbow], bool(clip), out, status)
        if np.any(status == 2):
            bad = pb[status == 2][0]
            d1, L2, L3 = self.params.lengths
            dist = float(np.linalg.norm(bad - np.array([0.0, 0.0, d1])))
            raise ValueError(
                f"point {bad} is unreachable: its distance from the shoulder is {dist:.4f} m, outside "
                f"[{abs(L2 - L3):.4f}, {L2 + L3:.4f}] m (pass clip=True to project it onto the workspace)")
        return _like(single, out)

    # ---- dynamics ---------------------------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """Mass matrix M(q) with added mass, shape (3, 3) or (N, 3, 3) [kg m^2]."""
        (qb,), single = _batches(q=q)
        out = np.zeros((len(qb), 3, 3))
        _mass_batch(self._c, qb, out)
        return _like(single, out)

    def mass_matrix_gradient(self, q) -> np.ndarray:
        """dM/dq_i as an array indexed [i, j, k] (or [n, i, j, k] for a batch)."""
        (qb,), single = _batches(q=q)
        out = np.zeros((len(qb), 3, 3, 3))
        _mass_gradient_batch(self._c, qb, out)
        return _like(single, out)

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """Coriolis matrix from the Christoffel symbols of M: C_kj = sum_i Gamma_ijk qd_i."""
        (qb, qdb), single = _batches(q=q, qd=qd)
        dM = np.zeros((len(qb), 3, 3, 3))
        _mass_gradient_batch(self._c, qb, dM)
        # Gamma[n, i, j, k] = 0.5 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k)
        gamma = 0.5 * (np.transpose(dM, (0, 1, 3, 2)) + np.transpose(dM, (0, 3, 1, 2))
                       - np.transpose(dM, (0, 3, 2, 1)))
        out = np.einsum("nijk,ni->nkj", gamma, qdb)
        return _like(single, out)

    def coriolis_torque(self, q, qd) -> np.ndarray:
        """C(q, qd) qd [N m]."""
        (qb, qdb), single = _batches(q=q, qd=qd)
        out = np.empty_like(qb)
        _coriolis_batch(self._c, qb, qdb, out)
        return _like(single, out)

    def gravity_vector(self, q) -> np.ndarray:
        """G(q): gravity minus buoyancy [N m]."""
        (qb,), single = _batches(q=q)
        out = np.zeros_like(qb)
        _gravity_batch(self._c, qb, out)
        return _like(single, out)

    def damping_torque(self, q, qd, current=None) -> np.ndarray:
        """Hydrodynamic damping D(q, qd, current) [N m] (drag, skin friction, linear damping) in the water
        velocity ``current`` (world frame, m/s; default still water). It opposes motion relative to the water."""
        (qb, qdb, vb), single = _batches(q=q, qd=qd, current=current)
        out = np.empty_like(qb)
        _hydro_batch(self._c, qb, qdb, vb, out)
        return _like(single, -out)

    def forward_dynamics(self, q, qd, tau, current=None) -> np.ndarray:
        """Joint accelerations qdd for torques tau [rad/s^2]."""
        (qb, qdb, taub, vb), single = _batches(q=q, qd=qd, tau=tau, current=current)
        out = np.empty_like(qb)
        _forward_batch(self._c, qb, qdb, taub, vb, out)
        return _like(single, out)

    def inverse_dynamics(self, q, qd, qdd, current=None) -> np.ndarray:
        """Torques tau that produce qdd [N m]."""
        (qb, qdb, qddb, vb), single = _batches(q=q, qd=qd, qdd=qdd, current=current)
        rest = self.coriolis_torque(qb, qdb) + self.damping_torque(qb, qdb, vb) + self.gravity_vector(qb)
        out = np.einsum("nij,nj->ni", self.mass_matrix(qb), qddb) + rest
        return _like(single, out)

    # ---- energy -----------------------------------------------------------------------------------------------
    def kinetic_energy(self, q, qd) -> np.ndarray:
        """0.5 qd^T M(q) qd: rigid body plus added (fluid) kinetic energy [J]."""
        (qb, qdb), single = _batches(q=q, qd=qd)
        out = 0.5 * np.einsum("ni,nij,nj->n", qdb, self.mass_matrix(qb), qdb)
        return _like(single, out)

    def potential_energy(self, q) -> np.ndarray:
        """Potential of gravity minus buoyancy relative to the links lying horizontal [J]."""
        (qb,), single = _batches(q=q)
        out = self._c[K.C_G2] * np.sin(qb[:, 1]) + self._c[K.C_G3] * np.sin(qb[:, 1] + qb[:, 2])
        return out[0] if single else out

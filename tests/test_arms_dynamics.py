"""uwmanip_gym.arms.model.SerialArmModel (the general serial-chain kernel uwmanip_gym._chain) against the closed-form
3-DOF model, against Pinocchio in air, against physical laws in water, and its stick-slip joint friction.

Tolerances are relative to the magnitude: ``_rel(a, ref) = max |a - ref| / max |ref|`` over all entries of the
arrays compared (a whole batch, or one state where said). The independent references here (the numpy kinematics
``_frames``, the strip integrals of the added mass, the Jacobian-transpose buoyancy) share no code with the kernel.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from uwmanip_gym import _chain, _kernels
from uwmanip_gym.arms import (
    ArmSpec,
    Cylinder,
    Fluid,
    Joint,
    Link,
    SerialArmModel,
    alpha5,
    paper_arm,
    to_urdf,
)
from uwmanip_gym.arms.spec import rpy_matrix
from uwmanip_gym.layouts import MAX_CHAIN_CYLINDERS, N_STRIPS
from uwmanip_gym.model import ArmModel
from uwmanip_gym.params import ArmParams

PARAMS = {
    "default": ArmParams(),
    # every term the closed form has: a payload with buoyancy, joint friction, finite-length drag factors
    "loaded": ArmParams(payload_mass=0.8, payload_volume=4e-4, coulomb_friction=(0.5, 1.0, 0.3),
                        viscous_friction=(0.2, 0.4, 0.1), drag_factors=(0.7, 0.68)),
}


# ---------------------------------------------------------------------------------------------------------- helpers
def _rel(a, ref) -> float:
    """max |a - ref| / max |ref| over all entries."""
    a, ref = np.asarray(a, dtype=float), np.asarray(ref, dtype=float)
    assert a.shape == ref.shape
    return float(np.abs(a - ref).max() / np.abs(ref).max())


def _rotation(rng) -> np.ndarray:
    """A random proper rotation (QR of a Gaussian matrix)."""
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0.0:
        Q[:, 0] = -Q[:, 0]
    return Q


def _unit(rng) -> tuple[float, float, float]:
    v = rng.normal(size=3)
    return tuple(float(x) for x in v / np.linalg.norm(v))


def _inertia(rng, mass: float) -> tuple[float, ...]:
    """(ixx, iyy, izz, ixy, ixz, iyz) of positive principal moments within the triangle inequality, turned by a
    random rotation."""
    a, b = mass * rng.uniform(0.02, 0.1, 2) ** 2
    lo, hi = abs(a - b), a + b
    c = lo + (hi - lo) * rng.uniform(0.05, 0.95)
    R = _rotation(rng)
    t = R @ np.diag([a, b, c]) @ R.T
    t = 0.5 * (t + t.T)
    return (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])


def _random_chain(rng, n: int, hull: bool = False, friction: bool = False) -> ArmSpec:
    """n joints with random unit axes, origins (xyz and rpy), masses, centres of mass and inertia tensors, a random
    tip and payload; with ``hull`` one or two random cylinders per link and a payload volume."""
    joints, links = [], []
    for i in range(n):
        fc, fv = (rng.uniform(0.1, 1.0), rng.uniform(0.0, 0.2)) if friction else (0.0, 0.0)
        joints.append(Joint(f"j{i}", tuple(rng.uniform(-0.3, 0.3, 3)), tuple(rng.uniform(-math.pi, math.pi, 3)),
                            _unit(rng), coulomb_friction=fc, viscous_friction=fv))
        mass = float(rng.uniform(0.2, 3.0))
        cylinders = ()
        if hull:
            cylinders = tuple(Cylinder(rng.uniform(0.01, 0.05), rng.uniform(0.05, 0.4), tuple(rng.uniform(-0.2, 0.2, 3)),
                                       _unit(rng), added_mass_coefficient=rng.uniform(0.5, 1.0),
                                       drag_factor=rng.uniform(0.6, 1.0))
                              for _ in range(int(rng.integers(1, 3))))
        links.append(Link(f"l{i}", mass, tuple(rng.uniform(-0.2, 0.2, 3)), _inertia(rng, mass), cylinders))
    return ArmSpec(f"random{n}", tuple(joints), tuple(links), tip=tuple(rng.uniform(-0.2, 0.2, 3)),
                   payload_mass=float(rng.uniform(0.0, 1.0)),
                   payload_volume=float(rng.uniform(0.0, 1e-3)) if hull else 0.0)


def _frames(spec: ArmSpec, q) -> tuple[np.ndarray, np.ndarray]:
    """Each link's axes (n, 3, 3) and origin (n, 3) in the base frame, by numpy from the spec's URDF conventions."""
    W, o = np.eye(3), np.zeros(3)
    axes, origins = [], []
    for joint, angle in zip(spec.joints, q):
        o = o + W @ np.array(joint.origin_xyz)
        a = np.array(joint.axis)
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        W = W @ rpy_matrix(joint.origin_rpy) @ (np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K)
        axes.append(W)
        origins.append(o)
    return np.array(axes), np.array(origins)


def _point_jacobian(spec: ArmSpec, W, o, link: int, p) -> np.ndarray:
    """d p / d q (3, n) of a point p (world) fixed in ``link``: column j <= link is z_j x (p - o_j)."""
    J = np.zeros((3, spec.n_joints))
    for j in range(link + 1):
        J[:, j] = np.cross(W[j] @ np.array(spec.joints[j].axis), p - o[j])
    return J


def _inviscid(spec: ArmSpec) -> ArmSpec:
    """The arm with drag, skin friction (strips and spin) and linear damping 0: added mass and buoyancy only."""
    links = tuple(replace(link, hull=tuple(replace(c, drag_coefficient=0.0, skin_friction_coefficient=0.0)
                                           for c in link.hull)) for link in spec.links)
    return replace(spec, links=links, fluid=replace(spec.fluid, linear_damping=0.0))


def _coulomb(spec: ArmSpec) -> np.ndarray:
    return np.array([j.coulomb_friction for j in spec.joints])


def _within_limits(spec: ArmSpec, rng, size: int) -> np.ndarray:
    lo = np.array([j.lower for j in spec.joints])
    hi = np.array([j.upper for j in spec.joints])
    return rng.uniform(lo, hi, (size, spec.n_joints))


# ------------------------------------------------------------------- 1. the paper's arm as a spec = the closed form
@pytest.mark.parametrize("which", sorted(PARAMS))
def test_paper_arm_dynamics_equal_the_closed_form(which):
    p = PARAMS[which]
    chain, closed = SerialArmModel(paper_arm(p)), ArmModel(p)
    rng = np.random.default_rng(101)
    N = 1000
    q = rng.uniform(-np.pi, np.pi, (N, 3))
    qd = rng.normal(0.0, 1.5, (N, 3))
    qd[:50, 1] = 0.0                              # sign(0) = 0 of the sliding friction law
    qdd = rng.normal(0.0, 3.0, (N, 3))
    tau = rng.normal(0.0, 10.0, (N, 3))
    v = rng.normal(0.0, 0.5, (N, 3))
    errors = {
        "mass_matrix": _rel(chain.mass_matrix(q), closed.mass_matrix(q)),
        "bias_torque": _rel(chain.bias_torque(q, qd, v), closed.bias_torque(q, qd, v)),
        "forward_dynamics": _rel(chain.forward_dynamics(q, qd, tau, v), closed.forward_dynamics(q, qd, tau, v)),
        "inverse_dynamics": _rel(chain.inverse_dynamics(q, qd, qdd, v), closed.inverse_dynamics(q, qd, qdd, v)),
        "gravity_vector": _rel(chain.gravity_vector(q), closed.gravity_vector(q)),
        "coriolis_torque": _rel(chain.coriolis_torque(q, qd), closed.coriolis_torque(q, qd)),
        "damping_torque": _rel(chain.damping_torque(q, qd, v), closed.damping_torque(q, qd, v)),
    }
    if p.has_friction:
        errors["friction_torque"] = _rel(chain.friction_torque(qd), closed.friction_torque(qd))
    assert max(errors.values()) <= 1e-9, errors        # measured: <= 8.5e-16


@pytest.mark.parametrize("which", sorted(PARAMS))
def test_paper_arm_kinematics_and_energies_equal_the_closed_form(which):
    p = PARAMS[which]
    chain, closed = SerialArmModel(paper_arm(p)), ArmModel(p)
    rng = np.random.default_rng(102)
    q = rng.uniform(-np.pi, np.pi, (1000, 3))
    qd = rng.normal(0.0, 1.5, (1000, 3))
    assert _rel(chain.fk(q), closed.fk(q)) <= 1e-9
    assert _rel(chain.jacobian(q), closed.jacobian(q)) <= 1e-9
    assert _rel(chain.kinetic_energy(q, qd), closed.kinetic_energy(q, qd)) <= 1e-9
    # the zero levels differ (the base vs the links lying horizontal): compare differences between states
    pe_chain, pe_closed = chain.potential_energy(q), closed.potential_energy(q)
    assert _rel(pe_chain - pe_chain[0], pe_closed - pe_closed[0]) <= 1e-9
    # single states give the same as the batch rows
    np.testing.assert_array_equal(chain.fk(q[3]), chain.fk(q)[3])
    np.testing.assert_array_equal(chain.potential_energy(q[3]), chain.potential_energy(q)[3])


@pytest.mark.parametrize("which", sorted(PARAMS))
def test_paper_arm_step_equals_flat_advance(which):
    """Without friction both integrate the same equations by the same RK4: 200 control steps agree to 1e-9."""
    p = replace(PARAMS[which], coulomb_friction=(0.0, 0.0, 0.0), viscous_friction=(0.0, 0.0, 0.0))
    chain, closed = SerialArmModel(paper_arm(p)), ArmModel(p)
    rng = np.random.default_rng(103)
    B = 6
    x = np.concatenate([rng.uniform(-np.pi, np.pi, (B, 3)), rng.normal(0.0, 1.0, (B, 3))], axis=1)
    tau = rng.normal(0.0, 5.0, (B, 3))
    v = rng.normal(0.0, 0.3, (B, 3))
    x0, flat = x.copy(), x.copy()
    worst = 0.0
    for _ in range(200):
        x = chain.step(x, tau, 0.01, 4, current=v)
        for b in range(B):
            _kernels.flat_advance(closed.coefficients, flat[b], tau[b], v[b], 0.01, 4)
        worst = max(worst, _rel(x, flat))
    assert worst <= 1e-9                               # measured: <= 2.6e-14
    assert np.abs(x - x0).max() > 0.1                    # it moved


def test_paper_arm_lift_and_froude_krylov_equal_the_closed_form():
    """The lift of the strip factors and the Froude-Krylov force of a water acceleration, through the kernels'
    entry points. The closed form gives Q (right-hand side), rnea tau = ... - Q: so Q_lift = -(rnea(lift) -
    rnea(no lift)); lift[k] of paper_arm is cylinder k: 0 the column (its strips turn no joint, so its factors must
    not matter), 1 and 2 links 2 and 3 (the closed form's rows 0 and 1)."""
    p = PARAMS["loaded"]
    chain, closed = SerialArmModel(paper_arm(p)), ArmModel(p)
    rng = np.random.default_rng(104)
    N = 300
    q = rng.uniform(-np.pi, np.pi, (N, 3))
    qd = rng.normal(0.0, 1.0, (N, 3))
    v = rng.normal(0.0, 0.3, (N, 3))
    acc = rng.normal(0.0, 1.0, (N, 3))
    zero3, none2, none16 = np.zeros(3), np.zeros((2, N_STRIPS)), np.zeros((MAX_CHAIN_CYLINDERS, N_STRIPS))

    def closed_q(i, lift, lifting, a, accelerating):
        out = np.empty(3)
        _kernels.flat_water_forces(closed.coefficients, q[i], qd[i], v[i], lift, lifting, a, accelerating, out)
        return out

    def chain_tau(i, lift, lifting, a, accelerating):
        out = np.empty((1, 3))
        _chain.batch_rnea(chain.coefficients, q[i:i + 1], qd[i:i + 1], np.zeros((1, 3)), v[i:i + 1], a[None],
                          lift, lifting, accelerating, True, out)
        return out[0]

    lift_closed, lift_chain, fk_closed, fk_chain = (np.empty((N, 3)) for _ in range(4))
    for i in range(N):
        factors = rng.normal(0.0, 20.0, (2, N_STRIPS))
        lift = rng.normal(0.0, 20.0, (MAX_CHAIN_CYLINDERS, N_STRIPS))    # the column's and unused rows: noise
        lift[1:3] = factors
        lift_closed[i] = closed_q(i, factors, True, zero3, False) - closed_q(i, none2, False, zero3, False)
        lift_chain[i] = -(chain_tau(i, lift, True, zero3, False) - chain_tau(i, none16, False, zero3, False))
        fk_closed[i] = closed_q(i, none2, False, acc[i], True) - closed_q(i, none2, False, zero3, False)
        fk_chain[i] = -(chain_tau(i, none16, False, acc[i], True) - chain_tau(i, none16, False, zero3, False))
    assert np.abs(lift_closed).max() > 0.1 and np.abs(fk_closed).max() > 0.1       # the terms are not negligible
    assert _rel(lift_chain, lift_closed) <= 1e-9       # measured: 1.3e-15 (a difference of two rnea calls)
    assert _rel(fk_chain, fk_closed) <= 1e-9


from arm_fixtures import pinocchio, pinocchio_model, pinocchio_q  # noqa: E402


# ------------------------------------------------------------------------------------ 2. Pinocchio agreement in air
def _pin():
    return pinocchio()


_pin_model = pinocchio_model
_pin_q = pinocchio_q


def _pinocchio_errors(spec: ArmSpec, model, rng, states: int) -> dict[str, float]:
    """The worst, over random states, of each state's max |ours - Pinocchio's| / max |Pinocchio's| for M (crba),
    inverse dynamics (rnea) and forward dynamics (aba), and of max |ours - Pinocchio's| for the link frames (axes and
    origins, O(1)), ours of spec.in_air()."""
    pin = _pin()
    ours = SerialArmModel(spec.in_air())
    data = model.createData()
    n = spec.n_joints
    assert model.nv == n
    worst = dict.fromkeys(("crba", "rnea", "aba", "frames"), 0.0)
    for _ in range(states):
        angles = rng.uniform(-np.pi, np.pi, n)
        qd, qdd, tau = rng.normal(0.0, 1.0, n), rng.normal(0.0, 2.0, n), rng.normal(0.0, 5.0, n)
        qp = _pin_q(model, angles)
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T                       # Pinocchio fills the upper triangle
        worst["crba"] = max(worst["crba"], _rel(ours.mass_matrix(angles), M))
        worst["rnea"] = max(worst["rnea"], _rel(ours.inverse_dynamics(angles, qd, qdd),
                                                pin.rnea(model, data, qp, qd, qdd)))
        worst["aba"] = max(worst["aba"], _rel(ours.forward_dynamics(angles, qd, tau),
                                              pin.aba(model, data, qp, qd, tau)))
        pin.forwardKinematics(model, data, qp)
        W, o = ours.link_poses(angles)              # absolute: rotation entries and origins [m] are O(1)
        for i in range(n):
            worst["frames"] = max(worst["frames"], float(np.abs(W[i] - data.oMi[i + 1].rotation).max()),
                                  float(np.abs(o[i] - data.oMi[i + 1].translation).max()))
    return worst


NAMED_ARMS = {
    "alpha5": lambda: alpha5(friction=False),
    "alpha5_payload": lambda: alpha5(0.5, 3e-4, friction=False),
    "alpha5_inverted": lambda: alpha5(0.5, friction=False, inverted=True),
    "paper": lambda: paper_arm(),
    "paper_payload": lambda: paper_arm(ArmParams(payload_mass=0.8, payload_volume=4e-4)),
}


@pytest.mark.parametrize("which", sorted(NAMED_ARMS))
@pytest.mark.parametrize("build", ["code", "urdf"])
def test_pinocchio_agrees_in_air_on_the_named_arms(which, build):
    spec = NAMED_ARMS[which]()
    pin = _pin()
    model = _pin_model(spec) if build == "code" else pin.buildModelFromXML(to_urdf(spec.in_air()))
    if build == "urdf":
        model.gravity = pin.Motion(np.array([0.0, 0.0, -spec.fluid.gravity]), np.zeros(3))
        model.armature = np.array([j.armature for j in spec.joints])     # not a URDF tag (uwmanip:drive)
    worst = _pinocchio_errors(spec, model, np.random.default_rng(201), 40)
    assert max(worst.values()) <= 1e-10, worst          # measured: <= 3e-15


def test_pinocchio_agrees_in_air_on_random_chains():
    rng = np.random.default_rng(202)
    worst = dict.fromkeys(("crba", "rnea", "aba", "frames"), 0.0)
    for k in range(24):                                   # 4 chains of each length 2..7
        spec = _random_chain(rng, 2 + k % 6)
        for name, err in _pinocchio_errors(spec, _pin_model(spec), rng, 20).items():
            worst[name] = max(worst[name], err)
    assert max(worst.values()) <= 1e-10, worst          # measured: <= 1.6e-14 (aba)


# ------------------------------------------------------------------------------------------------ 3. water properties
def _water_specs() -> list[ArmSpec]:
    rng = np.random.default_rng(301)
    return [alpha5(friction=False), alpha5(0.5, 3e-4, friction=False), paper_arm(PARAMS["loaded"])] + \
        [_random_chain(rng, 2 + k % 6, hull=True) for k in range(8)]


def _added_mass(spec: ArmSpec, q) -> np.ndarray:
    """Strip theory: sum over hull cylinders of the integral of mu J_s^T (1 - e e^T) J_s ds, mu = Ca rho pi r^2 and
    J_s the Jacobian of the strip's centre (Gauss-Legendre, exact for the quadratic integrand)."""
    W, o = _frames(spec, q)
    A = np.zeros((spec.n_joints, spec.n_joints))
    xs, ws = np.polynomial.legendre.leggauss(3)
    for i, link in enumerate(spec.links):
        for cyl in link.hull:
            mu = cyl.added_mass_coefficient * spec.fluid.density * math.pi * cyl.radius ** 2
            e = W[i] @ np.array(cyl.axis)
            P = np.eye(3) - np.outer(e, e)
            for x, w in zip(xs, ws):
                s = 0.5 * cyl.length * x
                J = _point_jacobian(spec, W, o, i, o[i] + W[i] @ (np.array(cyl.center) + s * np.array(cyl.axis)))
                A += 0.5 * cyl.length * w * mu * J.T @ P @ J
    return A


def _buoyancy_torque(spec: ArmSpec, q) -> np.ndarray:
    """The generalized force of rho g V_i up at each link's centroid and of the payload's rho g V_p up at the tip,
    as it enters G (weight minus buoyancy): -sum J_i^T (0, 0, rho g V_i)."""
    W, o = _frames(spec, q)
    up = spec.fluid.density * spec.fluid.gravity
    out = np.zeros(spec.n_joints)
    for i, link in enumerate(spec.links):
        p = o[i] + W[i] @ np.array(link.buoyancy_centroid)
        out -= up * link.displaced_volume * _point_jacobian(spec, W, o, i, p)[2]
    tip = o[-1] + W[-1] @ np.array(spec.tip)
    out -= up * spec.payload_volume * _point_jacobian(spec, W, o, spec.n_joints - 1, tip)[2]
    return out


def test_added_mass_is_symmetric_positive_semidefinite_and_strip_theory():
    rng = np.random.default_rng(302)
    worst = 0.0
    for spec in _water_specs():
        water, air = SerialArmModel(spec), SerialArmModel(spec.in_air())
        for _ in range(20):
            q = rng.uniform(-np.pi, np.pi, spec.n_joints)
            A = water.mass_matrix(q) - air.mass_matrix(q)
            scale = np.abs(A).max()
            assert scale > 0.0
            assert np.abs(A - A.T).max() <= 1e-14 * scale
            assert np.linalg.eigvalsh(0.5 * (A + A.T)).min() >= -1e-12 * scale
            worst = max(worst, _rel(A, _added_mass(spec, q)))
    assert worst <= 1e-9                                 # measured: ~1e-14


def test_buoyancy_acts_up_at_the_centroids():
    """G(water) - G(air) is the generalized force of rho g V_i up at each link's centroid and of the payload's
    volume at the tip (Jacobian transpose on the numpy kinematics, which link_poses must match too)."""
    rng = np.random.default_rng(303)
    worst_b = worst_frames = 0.0
    for spec in _water_specs():
        water, air = SerialArmModel(spec), SerialArmModel(spec.in_air())
        for _ in range(20):
            q = rng.uniform(-np.pi, np.pi, spec.n_joints)
            worst_b = max(worst_b, _rel(water.gravity_vector(q) - air.gravity_vector(q), _buoyancy_torque(spec, q)))
            W, o = water.link_poses(q)
            Wr, orr = _frames(spec, q)
            worst_frames = max(worst_frames, np.abs(W - Wr).max(), np.abs(o - orr).max())
    assert worst_frames <= 1e-12                         # measured: 1.1e-15
    assert worst_b <= 1e-9                               # measured: 6e-15


def test_gravity_vector_is_the_gradient_of_the_potential_energy():
    """G(q) = d PE / d q in water (weight minus buoyancy, payload included), by central differences."""
    rng = np.random.default_rng(310)
    worst = 0.0
    for spec in _water_specs():
        model = SerialArmModel(spec)
        n, h = spec.n_joints, 1e-6
        for _ in range(10):
            q = rng.uniform(-np.pi, np.pi, n)
            grad = (model.potential_energy(q + h * np.eye(n)) - model.potential_energy(q - h * np.eye(n))) / (2.0 * h)
            worst = max(worst, _rel(grad, model.gravity_vector(q)))
    assert worst <= 1e-6                                 # the finite differences' error; measured: 2e-9


def test_payload_buoyancy_is_at_the_tip():
    """Only the payload's volume changes: the change of G is rho g V_p at the tip, -J_tip[z]^T rho g V_p."""
    spec = alpha5(0.5, friction=False)
    heavy, floated = SerialArmModel(spec), SerialArmModel(spec.with_changes(payload_volume=4e-4))
    rng = np.random.default_rng(304)
    q = rng.uniform(-np.pi, np.pi, (50, 4))
    expected = -1025.0 * 9.81 * 4e-4 * heavy.jacobian(q)[:, 2, :]
    assert _rel(floated.gravity_vector(q) - heavy.gravity_vector(q), expected) <= 1e-9


def test_drag_is_dissipative_in_still_water():
    """In still water the hydrodynamic forces' power qd . Q = -qd . D is never positive (drag, skin friction,
    linear damping, spin friction all oppose the motion), and vanishes at rest."""
    rng = np.random.default_rng(305)
    for spec in _water_specs():
        model = SerialArmModel(spec)
        n = spec.n_joints
        q = rng.uniform(-np.pi, np.pi, (300, n))
        qd = rng.normal(0.0, 1.0, (300, n))
        D = model.damping_torque(q, qd)
        power = -(qd * D).sum(axis=1)
        scale = (np.abs(qd) * np.abs(D)).sum(axis=1)
        assert (power <= 1e-12 * scale).all(), (spec.name, (power / scale).max())
        assert (power < 0.0).mean() > 0.99                # measured: power / scale <= -0.18
        assert np.abs(model.damping_torque(q, np.zeros_like(qd))).max() <= 1e-12


def test_drag_is_monotone_in_the_rate_in_a_current():
    """Each strip's force is f(w) = -grad phi(w) of the relative velocity w = J_s qd - v, with phi convex
    (kd |w_n|^3 / 3 + kf |w_a|^3 / 3 + kl |w|^2 / 2), so (f(w1) - f(w2)) . (w1 - w2) <= 0; summed over the strips,
    at one q and one current v: (D(q, qd1, v) - D(q, qd2, v)) . (qd1 - qd2) >= 0. (The spin friction, a convex
    potential of the spin rate, adds the same sign.) With qd2 = 0 in still water this is the statement above."""
    rng = np.random.default_rng(306)
    for spec in _water_specs():
        model = SerialArmModel(spec)
        n = spec.n_joints
        q = rng.uniform(-np.pi, np.pi, (300, n))
        qd1, qd2 = rng.normal(0.0, 1.0, (2, 300, n))
        v = rng.normal(0.0, 0.5, (300, 3))
        dD = model.damping_torque(q, qd1, v) - model.damping_torque(q, qd2, v)
        work = (dD * (qd1 - qd2)).sum(axis=1)
        scale = (np.abs(dD) * np.abs(qd1 - qd2)).sum(axis=1)
        assert (work >= -1e-12 * scale).all(), (spec.name, (work / scale).min())
        # the current matters (the statement is not vacuous): at rest, the current alone drags the arm
        assert np.abs(model.damping_torque(q, np.zeros_like(qd1), v)).max() > 1e-3


def test_no_drag_when_the_hull_moves_with_the_current():
    """The drag depends on the velocity relative to the water. Two joints about parallel vertical axes, the
    second link carrying one vertical cylinder (no spin friction): every strip of it moves with the same velocity
    u, so in a current v = u + c z (c: any axial part, whose skin friction acts along the axes) there is no drag,
    and in v = 2 u the drag is the still-water drag reversed."""
    rng = np.random.default_rng(307)
    for _ in range(20):
        a, R, yaw = rng.uniform(0.1, 0.5), rng.uniform(0.05, 0.3), rng.uniform(-np.pi, np.pi)
        cyl = Cylinder(0.03, 0.25, (R, 0.0, 0.1), (0.0, 0.0, 1.0), spin_friction=False)
        joints = (Joint("a", (0.0, 0.0, 0.1)), Joint("b", (a, 0.0, 0.05), (0.0, 0.0, yaw)))
        links = (Link("la", 1.0, (0.1, 0.0, 0.0), (0.01, 0.01, 0.01, 0.0, 0.0, 0.0)),
                 Link("lb", 1.0, (0.1, 0.0, 0.0), (0.01, 0.01, 0.01, 0.0, 0.0, 0.0), (cyl,)))
        spec = ArmSpec("paddle", joints, links)
        model = SerialArmModel(spec)
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.normal(0.0, 1.0, 2)
        W, o = _frames(spec, q)
        centre = o[1] + W[1] @ np.array(cyl.center)
        u = _point_jacobian(spec, W, o, 1, centre) @ qd
        still = model.damping_torque(q, qd)
        assert np.abs(still).max() > 1e-3
        drift = u + np.array([0.0, 0.0, rng.normal()])
        assert np.abs(model.damping_torque(q, qd, drift)).max() <= 1e-12 * np.abs(still).max() + 1e-15
        assert _rel(model.damping_torque(q, qd, 2.0 * u), -still) <= 1e-12


@pytest.mark.parametrize("which", ["alpha5", "paper", "random"])
def test_energy_is_conserved_without_dissipation(which):
    """Added mass and buoyancy on, drag, skin friction, linear damping and friction off: kinetic + potential
    energy is a constant of the motion; RK4's error in it falls as dt^4 (ratio 16; asserted > 8)."""
    spec = {"alpha5": alpha5(0.3, 2e-4, friction=False), "paper": paper_arm(PARAMS["default"]),
            "random": _random_chain(np.random.default_rng(308), 5, hull=True)}[which]
    spec = _inviscid(spec)
    assert spec.fluid.density > 0.0 and not spec.has_friction
    model = SerialArmModel(spec)
    n = spec.n_joints
    rng = np.random.default_rng(309)
    x0 = np.concatenate([rng.uniform(-np.pi, np.pi, (4, n)), rng.normal(0.0, 1.0, (4, n))], axis=1)
    assert np.abs(model.damping_torque(x0[:, :n], x0[:, n:])).max() <= 1e-12

    def energy(x):
        return model.kinetic_energy(x[:, :n], x[:, n:]) + model.potential_energy(x[:, :n])

    e0 = energy(x0)
    scale = model.kinetic_energy(x0[:, :n], x0[:, n:]) + np.abs(model.potential_energy(x0[:, :n]))
    errors = []
    for h in (0.002, 0.001):
        x, worst = x0.copy(), np.zeros(len(x0))
        for _ in range(20):                              # 2 s, the energy checked every 0.1 s
            x = model.step(x, np.zeros(n), 0.1, int(round(0.1 / h)))
            worst = np.maximum(worst, np.abs(energy(x) - e0))
        errors.append(worst)
        assert np.abs(x - x0).max() > 0.1                # it moved
    assert (errors[1] <= 1e-5 * scale).all(), errors[1] / scale          # measured: <= 1.9e-7
    assert (errors[0] / errors[1] > 8.0).all(), errors[0] / errors[1]    # measured: 11.9 to 28.8


# ------------------------------------------------------------------------------------------ 4. stick-slip on n joints
def test_alpha5_stays_exactly_at_rest_below_its_coulomb_friction():
    spec = alpha5()
    model = SerialArmModel(spec)
    fc = _coulomb(spec)
    assert spec.has_friction and (fc > 0.0).all()
    rng = np.random.default_rng(401)
    q = _within_limits(spec, rng, 200)
    x0 = np.concatenate([q, np.zeros_like(q)], axis=1)
    G = model.gravity_vector(q)
    assert (np.abs(G) < fc).all()                        # the arm holds itself
    tau = G + rng.uniform(-0.95, 0.95, q.shape) * fc
    np.testing.assert_array_equal(model.step(x0, tau, 0.05, 5), x0)
    np.testing.assert_array_equal(model.step(x0, np.zeros(4), 0.05, 5), x0)
    # in a current the holding torque includes the drag on the arm at rest
    v = rng.normal(0.0, 0.3, (200, 3))
    tau = G + model.damping_torque(q, np.zeros_like(q), v) + rng.uniform(-0.95, 0.95, q.shape) * fc
    np.testing.assert_array_equal(model.step(x0, tau, 0.05, 5, current=v), x0)
    # single states as the batch
    np.testing.assert_array_equal(model.step(x0[0], tau[0], 0.05, 5, current=v[0]), x0[0])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_alpha5_breaks_away_beyond_friction_and_gravity(sign):
    spec = alpha5()
    model = SerialArmModel(spec)
    fc = _coulomb(spec)
    rng = np.random.default_rng(402)
    q = _within_limits(spec, rng, 100)
    x0 = np.concatenate([q, np.zeros_like(q)], axis=1)
    G = model.gravity_vector(q)
    M = model.mass_matrix(q)
    h = 1e-4
    for k in range(4):
        tau = G.copy()
        tau[:, k] += sign * 1.3 * fc[k]
        x = model.step(x0, tau, h, 1)
        assert (np.sign(x[:, k] - x0[:, k]) == sign).all() and (np.sign(x[:, 4 + k]) == sign).all()
        # where the other joints hold, joint k slides alone against its kinetic friction: qdd_k = 0.3 Fc / M_kk
        others = [j for j in range(8) if j not in (k, 4 + k)]
        held = (x[:, others] == x0[:, others]).all(axis=1)
        assert held.mean() > 0.5
        expected = sign * 0.3 * fc[k] / M[:, k, k]
        np.testing.assert_allclose(x[held, 4 + k] / h, expected[held], rtol=1e-3)


def test_alpha5_sliding_joint_comes_to_rest_and_sticks():
    spec = alpha5()
    model = SerialArmModel(spec)
    rng = np.random.default_rng(403)
    q = _within_limits(spec, rng, 40)
    qd = np.zeros_like(q)
    qd[np.arange(40), rng.integers(0, 4, 40)] = rng.choice([-1.0, 1.0], 40) * rng.uniform(0.05, 0.3, 40)
    x = model.step(np.concatenate([q, qd], axis=1), model.gravity_vector(q), 0.5, 50)
    assert (x[:, 4:] == 0.0).all()                       # exactly at rest
    assert np.abs(x[:, :4] - q).max() > 0.0              # after sliding
    np.testing.assert_array_equal(model.step(x, model.gravity_vector(x[:, :4]), 0.5, 50), x)


@pytest.mark.parametrize("seed", range(4))
def test_paper_arm_stick_slip_equals_flat_advance(seed):
    """From rest, under torques that swing past the friction levels, the joints break away, stop and stick again
    (counted); both kernels' stick-slip integrators agree to 1e-9 along the way, with the same joints at rest at
    every step. (The n-joint LCP enumerates the modes in another order than the 3-joint code; the solution is
    unique, so only a state exactly on a mode boundary could split them: these seeds stay clear of that.)"""
    p = ArmParams(coulomb_friction=(1.5, 4.0, 1.5), viscous_friction=(0.2, 0.3, 0.1), payload_mass=0.3)
    chain, closed = SerialArmModel(paper_arm(p)), ArmModel(p)
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-1.0, 1.0, 3)
    x = np.concatenate([q0, np.zeros(3)])
    flat = x.copy()
    v = np.zeros(3) if seed % 2 == 0 else rng.normal(0.0, 0.2, 3)
    G = closed.gravity_vector(q0)
    amp, phase, omega = np.array([3.0, 8.0, 3.0]), rng.uniform(0.0, 2.0 * np.pi, 3), rng.uniform(2.0, 6.0, 3)
    worst, events, resting = 0.0, 0, x[3:] == 0.0
    for k in range(150):
        tau = G + amp * np.sin(omega * 0.01 * k + phase)
        x = chain.step(x, tau, 0.01, 4, current=v)
        _kernels.flat_advance(closed.coefficients, flat, tau, v, 0.01, 4)
        worst = max(worst, float(np.abs(x - flat).max() / max(1.0, np.abs(flat).max())))
        np.testing.assert_array_equal(x[3:] == 0.0, flat[3:] == 0.0)
        events += int(((x[3:] == 0.0) != resting).sum())
        resting = x[3:] == 0.0
    assert events >= 5
    assert worst <= 1e-9                                 # measured: <= 2e-14


# ------------------------------------------------------------------------------------------------- 5. bad input
def test_bad_input_gives_clear_errors():
    model = SerialArmModel(alpha5())
    with pytest.raises(ValueError, match=r"q must have shape \(4,\) or \(N, 4\)"):
        model.mass_matrix(np.zeros(3))
    with pytest.raises(ValueError, match="q must have shape"):
        model.mass_matrix(np.zeros((2, 2, 4)))
    with pytest.raises(ValueError, match="qdd must have shape"):
        model.inverse_dynamics(np.zeros(4), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="current must have shape"):
        model.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), current=np.zeros(2))
    with pytest.raises(ValueError, match="same length"):
        model.inverse_dynamics(np.zeros((3, 4)), np.zeros((2, 4)), np.zeros(4))
    with pytest.raises(ValueError, match="x must have shape"):
        model.step(np.zeros(4), np.zeros(4), 0.01)
    with pytest.raises(ValueError, match="tau must have shape"):
        model.step(np.zeros(8), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="same batch length"):
        model.step(np.zeros((3, 8)), np.zeros((2, 4)), 0.01)
    with pytest.raises(ValueError, match="link_poses takes one q"):
        model.link_poses(np.zeros((2, 4)))
    for bad in (np.nan, np.inf):
        with pytest.raises(ValueError, match="q contains NaN or inf"):
            model.mass_matrix(np.array([0.0, bad, 0.0, 0.0]))
        with pytest.raises(ValueError, match="q contains NaN or inf"):
            model.gravity_vector(np.array([[0.0] * 4, [0.0, 0.0, bad, 0.0]]))
    with pytest.raises(ValueError, match="qd contains NaN"):
        model.forward_dynamics(np.zeros(4), np.array([0.0, 0.0, np.nan, 0.0]), np.zeros(4))
    with pytest.raises(ValueError, match="x contains NaN"):
        model.step(np.r_[np.nan, np.zeros(7)], np.zeros(4), 0.01)
    for not_a_spec in (ArmParams(), "paper_arm", None, paper_arm().links[0]):
        with pytest.raises(TypeError, match="SerialArmModel needs an ArmSpec"):
            SerialArmModel(not_a_spec)
    # an arm whose mass matrix is singular (a massless last link) is refused, not solved into NaN
    massless = SerialArmModel(ArmSpec("massless", (Joint("j"),), (Link("l", 0.0),)))
    with pytest.raises(ValueError, match="not positive definite"):
        massless.forward_dynamics(np.zeros(1), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="not positive definite"):
        massless.step(np.zeros(2), np.zeros(1), 0.01)
    # specs that are no real body are refused on construction
    with pytest.raises(ValueError, match="triangle inequality"):
        Link("l", 1.0, inertia=(1.0, 1.0, 3.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="positive semi-definite"):
        Link("l", 1.0, inertia=(1.0, 1.0, -1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="non-zero direction"):
        Joint("j", axis=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="one link per joint"):
        ArmSpec("x", (Joint("a"), Joint("b")), (Link("l", 1.0),))
    with pytest.raises(TypeError, match="Fluid"):
        ArmSpec("x", (Joint("a"),), (Link("l", 1.0),), fluid=1025.0)
    with pytest.raises(ValueError, match="Fluid.density"):
        Fluid(density=-1.0)


# ------------------------------------------------------------------------------------------------ inverse kinematics
def test_ik_puts_the_tip_on_reachable_targets_within_the_limits():
    rng = np.random.default_rng(11)
    for spec in (alpha5(), paper_arm()):
        model = SerialArmModel(spec)
        lower = np.array([max(j.lower, -np.pi) for j in spec.joints])
        upper = np.array([min(j.upper, np.pi) for j in spec.joints])
        q = rng.uniform(lower + 0.2, upper - 0.2, (50, spec.n_joints))
        targets = model.fk(q)
        start = np.clip(q + rng.normal(0.0, 0.15, q.shape), lower, upper)
        solved = model.ik(targets, start)
        assert np.abs(model.fk(solved) - targets).max() < 1e-9
        assert (solved >= np.array([j.lower for j in spec.joints])).all()
        assert (solved <= np.array([j.upper for j in spec.joints])).all()
        assert model.ik(targets[0], start[0]).shape == (spec.n_joints,)


def test_ik_refuses_a_target_out_of_reach():
    model = SerialArmModel(alpha5())
    with pytest.raises(ValueError, match="cannot reach"):
        model.ik([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="p must have shape"):
        model.ik([1.0, 0.0])


def test_the_readme_table_of_arms_is_the_commands():
    """The README's table of arms is what `python -m uwmanip_gym.arms` prints today."""
    from pathlib import Path

    from uwmanip_gym.arms.__main__ import table

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert table() in readme


# ------------------------------------------------------------------------------------------------ the drives' armature
def test_armature_adds_the_drives_inertia_to_the_diagonal_only():
    """Joint.armature (the rotor's inertia times the gear ratio squared) is on M's diagonal and nowhere else, and
    inverse dynamics carries it as armature * qdd (the bias torques do not change)."""
    spec = alpha5()
    bare = replace(spec, joints=tuple(replace(j, armature=0.0) for j in spec.joints))
    arm = np.array([j.armature for j in spec.joints])
    assert arm.min() > 0.0
    rng = np.random.default_rng(5)
    q, qd, qdd = rng.uniform(-2, 2, (3, 50, 4))
    with_, without = SerialArmModel(spec), SerialArmModel(bare)
    np.testing.assert_allclose(with_.mass_matrix(q) - without.mass_matrix(q),
                               np.broadcast_to(np.diag(arm), (50, 4, 4)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(with_.inverse_dynamics(q, qd, qdd) - without.inverse_dynamics(q, qd, qdd), arm * qdd,
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(with_.bias_torque(q, qd), without.bias_torque(q, qd), rtol=0, atol=1e-14)
    np.testing.assert_allclose(with_.kinetic_energy(q, qd) - without.kinetic_energy(q, qd),
                               0.5 * (arm * qd * qd).sum(axis=1), rtol=1e-12)


def test_the_alpha5_drives_are_the_profiles_joint_inertia_less_the_links():
    """drive_armature: the dory_alpha profile's inertia about each joint axis less the datasheet link's own; the
    wrist's (gear ratio 340.4) is the base's (1754.4) times the ratio of the squared gear ratios to within 5 %: one
    rotor, geared down twice as much (a check on the reading of the profile's frames, docs/arms.md)."""
    from uwmanip_gym.arms.alpha5 import GEAR_RATIO, PROFILE_JOINT_INERTIA, drive_armature

    drives = drive_armature()
    for total, armature in zip(PROFILE_JOINT_INERTIA, drives):
        assert 0.0 < total - armature < 0.03 * total                 # the link's own is a few percent at most
    assert drives[3] == pytest.approx(drives[0] * (GEAR_RATIO[3] / GEAR_RATIO[0]) ** 2, rel=0.05)
    assert [j.armature for j in alpha5().joints] == list(drives)
    assert [j.armature for j in alpha5(drives=False).joints] == [0.0] * 4
    with pytest.raises(ValueError, match="friction must be one of"):
        alpha5(friction="sticky")
    with pytest.raises(TypeError, match="drives must be a bool"):
        alpha5(drives=1)
    profile = alpha5(friction="profile")
    assert [j.coulomb_friction for j in profile.joints] == [0.0] * 4 and profile.joints[0].viscous_friction > 2.0


def test_the_workspace_array_outlives_its_record():
    """numba's records do not keep their array alive: the kernels take the record of a workspace array that their
    caller holds (_chain.new_workspace). Were the array freed, a new allocation of its size would reuse its memory
    and overwrite what the algorithms keep there."""
    from numba import njit

    from uwmanip_gym.layouts import CHAIN_WORKSPACE

    size = CHAIN_WORKSPACE.itemsize // 8

    @njit
    def keeps(wsa):
        ws = wsa[0]
        ws.M[0, 0] = 1.0
        other = np.zeros(size)
        other[:] = 7.0
        return ws.M[0, 0], other[0]

    wsa = _chain.new_workspace()
    assert wsa.shape == (1,) and wsa.dtype == CHAIN_WORKSPACE
    assert keeps(wsa) == (1.0, 7.0)
    for _ in range(200):                       # entry points that allocate their own, called often
        q = np.random.default_rng(0).uniform(-1, 1, (3, 4))
        SerialArmModel(alpha5()).mass_matrix(q)

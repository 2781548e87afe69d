"""Tests of uwmanip_gym.model.ArmModel against an independent rigid-body reference and physical laws.

The reference (tests/rigid_body_reference.py) is a from-scratch textbook formulation (geometric Jacobians,
cylinder inertia tensors, complex-step derivatives, many-strip integrals of the added mass and drag); it shares
no code or closed-form coefficients with the package.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import rigid_body_reference as ref
from uwmanip_gym import ArmModel, ArmParams

# ---- parameter sets and configurations -------------------------------------------------------------------------
PARAMS = {
    "water": ArmParams(),
    "air": ArmParams(fluid_density=0.0),
    "air_payload": ArmParams(fluid_density=0.0, payload_mass=1.5),
    "water_payload": ArmParams(payload_mass=1.5),
    # unusual geometry so that no coefficient can be right by coincidence of the default dimensions
    "odd_water_payload": ArmParams(lengths=(0.3, 0.6, 0.45), radii=(0.04, 0.05, 0.02), density=1500.0,
                                   added_mass_coefficient=0.8, payload_mass=0.7, fluid_density=1000.0,
                                   gravity=9.7),
}
WATER = {k: v for k, v in PARAMS.items() if v.fluid_density > 0}


def _configs(n=5, seed=20240611):
    rng = np.random.default_rng(seed)
    qs = [rng.uniform(-np.pi, np.pi, 3) for _ in range(n)]
    qds = [rng.normal(0.0, 1.5, 3) for _ in range(n)]
    # special configurations: stretched horizontal, pointing straight up, folded back, paper's q0
    qs += [np.array([0.0, 0.0, 0.0]), np.array([0.7, np.pi / 2, 0.0]), np.array([-1.2, 0.4, np.pi]),
           np.array([0.5, -0.8, 1.8])]
    qds += [np.array([0.8, -0.5, 1.1]), np.array([1.3, 0.2, -0.7]), np.array([-0.4, 0.9, 0.6]),
            np.array([0.3, 1.0, -2.0])]
    return list(zip(qs, qds))


CONFIGS = _configs()
CONFIG_IDS = [f"cfg{i}" for i in range(len(CONFIGS))]


def gravity_scale(p: ArmParams) -> float:
    """Size of the gravity torques: g * (total mass) * reach."""
    return p.gravity * (sum(p.masses) + p.payload_mass) * p.reach


def air(params: ArmParams) -> ArmParams:
    return dataclasses.replace(params, fluid_density=0.0)


def no_drag(params: ArmParams) -> ArmParams:
    return dataclasses.replace(params, drag_coefficient=0.0, skin_friction_coefficient=0.0, linear_damping=0.0)


def assert_rel(actual, expected, rtol, what="", scale=None):
    """|actual - expected|_max <= rtol * scale, by default scale = |expected|_max (relative to the size of the
    whole quantity). Quantities that can vanish analytically (dM/dq, C qd, G at special configurations) pass
    their natural scale instead."""
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    if scale is None:
        scale = np.max(np.abs(expected))
    err = np.max(np.abs(actual - expected))
    assert err <= rtol * scale, (f"{what}: max error {err:.3e} > {rtol:g} * {scale:.3e}\n"
                                 f"actual=\n{actual}\nexpected=\n{expected}")


@pytest.fixture(scope="module", params=list(PARAMS), ids=list(PARAMS))
def named_params(request):
    return request.param, PARAMS[request.param]


# ---- rigid body in air vs the textbook reference ------------------------------------------------------------
@pytest.mark.parametrize("name", list(PARAMS))
@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_air_dynamics_match_rigid_body_reference(name, q, qd):
    p = air(PARAMS[name])
    model = ArmModel(p)
    M_ref = ref.mass_matrix(p, q)
    m_scale = np.abs(M_ref).max()
    v_scale = np.abs(qd).max()
    assert_rel(model.mass_matrix(q), M_ref, 1e-9, "M (air)")
    assert_rel(model.mass_matrix_gradient(q), ref.mass_matrix_gradient(p, q), 1e-9, "dM/dq (air)", m_scale)
    assert_rel(model.coriolis_matrix(q, qd), ref.coriolis_matrix(p, q, qd), 1e-9, "C (air)",
               m_scale * v_scale)
    assert_rel(model.coriolis_torque(q, qd), ref.coriolis_torque(p, q, qd), 1e-9, "C qd (air)",
               m_scale * v_scale ** 2)
    assert_rel(model.gravity_vector(q), ref.gravity_vector(p, q), 1e-9, "G (air)", gravity_scale(p))
    assert model.kinetic_energy(q, qd) == pytest.approx(0.5 * qd @ M_ref @ qd, rel=1e-9)
    assert model.kinetic_energy(q, qd) > 0.0


@pytest.mark.parametrize("name", list(PARAMS))
@pytest.mark.parametrize("q, qd", CONFIGS[:4], ids=CONFIG_IDS[:4])
def test_air_forward_dynamics_match_reference(name, q, qd):
    p = air(PARAMS[name])
    tau = np.array([3.0, -7.0, 2.5])
    assert_rel(ArmModel(p).forward_dynamics(q, qd, tau), ref.forward_dynamics_air(p, q, qd, tau), 1e-9, "qdd")


# ---- water: added mass (many strips), Coriolis of the whole M, buoyancy -------------------------------------
@pytest.mark.parametrize("name", list(WATER))
@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_water_mass_matrix_matches_strip_integral(name, q, qd):
    p = WATER[name]
    model = ArmModel(p)
    # midpoint rule with 2000 strips: relative error ~ 1 / (4 * 2000^2) ~ 6e-8
    assert_rel(model.mass_matrix(q), ref.mass_matrix(p, q, n_strips=2000), 1e-6, "M (water)")
    # the added part on its own, so that an error in it cannot hide under the rigid mass
    added_model = model.mass_matrix(q) - ArmModel(air(p)).mass_matrix(q)
    assert_rel(added_model, ref.added_mass_matrix(p, q, n_strips=2000), 1e-6, "added mass")
    m_scale = np.abs(model.mass_matrix(q)).max()
    assert_rel(model.mass_matrix_gradient(q), ref.mass_matrix_gradient(p, q), 1e-6, "dM/dq (water)", m_scale)
    assert_rel(model.coriolis_torque(q, qd), ref.coriolis_torque(p, q, qd), 1e-6, "C qd (water)",
               m_scale * np.abs(qd).max() ** 2)


@pytest.mark.parametrize("name", list(PARAMS))
@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_gravity_and_potential_match_reference(name, q, qd):
    p = PARAMS[name]
    model = ArmModel(p)
    assert_rel(model.gravity_vector(q), ref.gravity_vector(p, q), 1e-9, "G", gravity_scale(p))
    # the potential is defined up to a constant: compare differences between two configurations
    q_b = q + np.array([0.3, -0.45, 0.8])
    dV_model = model.potential_energy(q) - model.potential_energy(q_b)
    dV_ref = ref.potential_energy(p, q) - ref.potential_energy(p, q_b)
    assert dV_model == pytest.approx(dV_ref, rel=1e-9, abs=1e-12 * gravity_scale(p))


# ---- structural properties ------------------------------------------------------------------------------------
@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_mass_matrix_symmetric_positive_definite(named_params, q, qd):
    _, p = named_params
    M = ArmModel(p).mass_matrix(q)
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0.0


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_mdot_minus_2c_is_skew_symmetric(named_params, q, qd):
    _, p = named_params
    model = ArmModel(p)
    Mdot = np.einsum("ijk,i->jk", model.mass_matrix_gradient(q), qd)
    # dM/dq against a central difference of M along qd (error ~ h^2)
    h = 1e-5
    Mdot_fd = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
    m_scale = np.abs(model.mass_matrix(q)).max()
    assert_rel(Mdot, Mdot_fd, 1e-8, "Mdot vs central difference", m_scale * np.abs(qd).max())
    # and along every coordinate direction separately
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        dM_fd = (model.mass_matrix(q + e) - model.mass_matrix(q - e)) / (2 * h)
        np.testing.assert_allclose(model.mass_matrix_gradient(q)[i], dM_fd, rtol=0,
                                   atol=1e-8 * m_scale)
    N = Mdot - 2.0 * model.coriolis_matrix(q, qd)
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-13 * m_scale * np.abs(qd).max())


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_christoffel_matrix_times_qd_is_coriolis_torque(named_params, q, qd):
    _, p = named_params
    model = ArmModel(p)
    assert_rel(model.coriolis_matrix(q, qd) @ qd, model.coriolis_torque(q, qd), 1e-12, "C(q, qd) qd",
               np.abs(model.mass_matrix(q)).max() * np.abs(qd).max() ** 2)


def test_bias_torque_is_the_equation_of_motion_less_inertia(named_params):
    """n(q, qd) = C qd + D + G bit for bit (the controllers rely on it), and M qdd + n = tau at the forward
    dynamics' qdd, in still water and in a current."""
    _, p = named_params
    model = ArmModel(p)
    rng = np.random.default_rng(4)
    q, qd, v = rng.normal(size=(64, 3)), 3 * rng.normal(size=(64, 3)), 0.5 * rng.normal(size=(64, 3))
    for current in (None, v):
        expected = model.coriolis_torque(q, qd) + model.damping_torque(q, qd, current) + model.gravity_vector(q)
        np.testing.assert_array_equal(model.bias_torque(q, qd, current), expected)
        tau = 5 * rng.normal(size=(64, 3))
        qdd = model.forward_dynamics(q, qd, tau, current)
        np.testing.assert_allclose(np.einsum("nij,nj->ni", model.mass_matrix(q), qdd)
                                   + model.bias_torque(q, qd, current), tau, rtol=0, atol=1e-9)
    assert model.bias_torque(q[0], qd[0]).shape == (3,)


# ---- energy ---------------------------------------------------------------------------------------------------
def _rk4(model, q, qd, dt, n_steps, current=None):
    """Classical RK4 with tau = 0 on a batch of states; returns the states at every step (n_steps + 1, N, 3)."""
    tau = np.zeros_like(q)
    qs, qds = [q.copy()], [qd.copy()]

    def f(q_, qd_):
        return qd_, model.forward_dynamics(q_, qd_, tau, current)

    for _ in range(n_steps):
        k1q, k1v = f(q, qd)
        k2q, k2v = f(q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v)
        k3q, k3v = f(q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v)
        k4q, k4v = f(q + dt * k3q, qd + dt * k3v)
        q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        qs.append(q)
        qds.append(qd)
    return np.array(qs), np.array(qds)


def _energy(model, qs, qds):
    n_t, n_b, _ = qs.shape
    flat_q = qs.reshape(-1, 3)
    flat_qd = qds.reshape(-1, 3)
    return (model.kinetic_energy(flat_q, flat_qd) + model.potential_energy(flat_q)).reshape(n_t, n_b)


def _energy_drift(model, q0, qd0, dt, t_end=1.0):
    qs, qds = _rk4(model, q0, qd0, dt=dt, n_steps=int(round(t_end / dt)))
    E = _energy(model, qs, qds)
    scale = np.maximum(np.abs(E[0]), model.kinetic_energy(q0, qd0))
    KE = model.kinetic_energy(qs.reshape(-1, 3), qds.reshape(-1, 3)).reshape(E.shape)
    return np.max(np.abs(E - E[0]), axis=0) / scale, np.ptp(KE, axis=0) / scale


@pytest.mark.parametrize("name", ["water", "water_payload", "odd_water_payload", "air_payload"])
def test_energy_conserved_without_drag(name):
    """Free motion (tau = 0) with gravity, buoyancy and added mass but no damping conserves KE + PE.

    The states fall and whirl up to ~40 rad/s, so the step is 0.25 ms; the RK4 drift there is ~3e-10."""
    model = ArmModel(no_drag(PARAMS[name]))
    rng = np.random.default_rng(7)
    q0 = rng.uniform(-np.pi, np.pi, (4, 3))
    qd0 = rng.normal(0.0, 1.5, (4, 3))
    # the damping really is off: no hydrodynamic torque in still water
    np.testing.assert_array_equal(model.damping_torque(q0, qd0), 0.0)
    drift, ke_swing = _energy_drift(model, q0, qd0, dt=2.5e-4)
    assert np.all(drift < 1e-8), f"relative energy drift {drift}"
    # the motion is not trivial: kinetic and potential energy exchange substantially
    assert np.all(ke_swing > 1e-2)


def test_energy_drift_is_integrator_error_only():
    """The drift falls as dt^4 (RK4), i.e. it is not a model inconsistency (which would leave a floor)."""
    model = ArmModel(no_drag(PARAMS["odd_water_payload"]))
    rng = np.random.default_rng(8)
    q0 = rng.uniform(-np.pi, np.pi, (4, 3))
    qd0 = rng.normal(0.0, 1.5, (4, 3))
    coarse, _ = _energy_drift(model, q0, qd0, dt=2e-3)
    fine, _ = _energy_drift(model, q0, qd0, dt=1e-3)
    assert np.all(coarse > 1e-11), "drift too small to measure a convergence rate"
    assert np.all(coarse / fine > 10.0), f"drift ratio for halved step {coarse / fine} (RK4: ~16)"


def test_damping_power_is_dissipative_in_still_water():
    model = ArmModel(PARAMS["water_payload"])
    rng = np.random.default_rng(11)
    q = rng.uniform(-np.pi, np.pi, (300, 3))
    qd = rng.normal(0.0, 2.0, (300, 3))
    D = model.damping_torque(q, qd)
    power = np.einsum("ni,ni->n", qd, -D)
    assert np.all(power < 0.0), f"max power {power.max()}"
    # still-water damping is odd in qd
    np.testing.assert_allclose(model.damping_torque(q, -qd), -D, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", ["water", "odd_water_payload"])
def test_energy_non_increasing_with_drag(name):
    model = ArmModel(PARAMS[name])
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-np.pi, np.pi, (4, 3))
    qd0 = rng.normal(0.0, 2.0, (4, 3))
    qs, qds = _rk4(model, q0, qd0, dt=2e-3, n_steps=750)
    E = _energy(model, qs, qds)
    scale = np.maximum(np.abs(E[0]), model.kinetic_energy(q0, qd0))
    increase = np.max(np.diff(E, axis=0), axis=0) / scale
    assert np.all(increase <= 1e-10), f"energy increased by {increase} (relative) in one step"
    assert np.all(E[-1] < E[0] - 1e-3 * scale), "drag removed almost no energy"


# ---- buoyancy -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_buoyancy_scales_gravity(q, qd):
    for base in (ArmParams(), PARAMS["odd_water_payload"]):
        water = dataclasses.replace(base, payload_mass=0.0)
        G_air = ArmModel(air(water)).gravity_vector(q)
        G_water = ArmModel(water).gravity_vector(q)
        factor = 1.0 - water.fluid_density / water.density
        assert_rel(G_water, factor * G_air, 1e-12, "G water vs (1 - rho_f/rho) G air", gravity_scale(water))
        assert abs(G_water[0]) < 1e-14 and abs(G_air[0]) < 1e-14      # yaw is not loaded by gravity


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_neutral_buoyancy_and_payload_term(q, qd):
    d1, L2, L3 = ArmParams().lengths
    g = ArmParams().gravity
    mp = 1.5
    neutral = ArmParams(density=1025.0, fluid_density=1025.0)
    G_air_scale = np.abs(ArmModel(air(neutral)).gravity_vector(q)).max()
    np.testing.assert_allclose(ArmModel(neutral).gravity_vector(q), 0.0, atol=1e-12 * max(G_air_scale, 1.0))
    # payload term: mp g dz_tip/dq from the tip height z = d1 + L2 sin q2 + L3 sin(q2 + q3); no buoyancy
    dz = np.array([0.0, L2 * np.cos(q[1]) + L3 * np.cos(q[1] + q[2]), L3 * np.cos(q[1] + q[2])])
    expected = mp * g * dz
    for base in (neutral, ArmParams(), ArmParams(fluid_density=0.0)):
        with_payload = ArmModel(dataclasses.replace(base, payload_mass=mp)).gravity_vector(q)
        without = ArmModel(dataclasses.replace(base, payload_mass=0.0)).gravity_vector(q)
        np.testing.assert_allclose(with_payload - without, expected, rtol=1e-12, atol=1e-12)


# ---- kinematics -----------------------------------------------------------------------------------------------
def _fk_spec(p, q):
    d1, L2, L3 = p.lengths
    rad = L2 * np.cos(q[1]) + L3 * np.cos(q[1] + q[2])
    return np.array([np.cos(q[0]) * rad, np.sin(q[0]) * rad,
                     d1 + L2 * np.sin(q[1]) + L3 * np.sin(q[1] + q[2])])


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_fk_matches_spec_and_chain(named_params, q, qd):
    _, p = named_params
    tip = ArmModel(p).fk(q)
    np.testing.assert_allclose(tip, _fk_spec(p, q), atol=1e-14)
    np.testing.assert_allclose(tip, ref.tip_position(p, q), atol=1e-14)


def test_q2_positive_lifts_the_arm():
    model = ArmModel()
    d1 = model.params.lengths[0]
    assert model.fk([0.0, 0.3, 0.0])[2] > d1
    assert model.fk([0.0, -0.3, 0.0])[2] < d1
    np.testing.assert_allclose(model.fk([0.0, 0.0, 0.0]), [0.7, 0.0, d1], atol=1e-15)
    np.testing.assert_allclose(model.fk([np.pi / 2, 0.0, 0.0]), [0.0, 0.7, d1], atol=1e-15)


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_jacobian_matches_finite_differences(named_params, q, qd):
    _, p = named_params
    model = ArmModel(p)
    h = 1e-6
    J_fd = np.empty((3, 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        J_fd[:, i] = (model.fk(q + e) - model.fk(q - e)) / (2 * h)
    np.testing.assert_allclose(model.jacobian(q), J_fd, rtol=0, atol=1e-7)


def _reachable_points(p, n, rng, margin=1e-3):
    d1, L2, L3 = p.lengths
    lo, hi = abs(L2 - L3) + margin, L2 + L3 - margin
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dist = rng.uniform(lo, hi, n)
    return np.array([0.0, 0.0, d1]) + dist[:, None] * dirs


@pytest.mark.parametrize("elbow", ["down", "up"])
@pytest.mark.parametrize("name", ["water", "odd_water_payload"])
def test_ik_round_trip(elbow, name):
    p = PARAMS[name]
    model = ArmModel(p)
    rng = np.random.default_rng(5)
    pts = _reachable_points(p, 200, rng)
    q = model.ik(pts, elbow=elbow)
    np.testing.assert_allclose(model.fk(q), pts, atol=1e-10)
    if elbow == "down":
        assert np.all(q[:, 2] >= 0.0)
    else:
        assert np.all(q[:, 2] <= 0.0)
    # single points give the same as the batch
    for i in range(5):
        np.testing.assert_allclose(model.ik(pts[i], elbow=elbow), q[i], atol=1e-14)


@pytest.mark.parametrize("elbow", ["down", "up"])
def test_ik_recovers_joint_angles(elbow):
    """ik(fk(q)) == q (mod 2 pi) for q on the chosen branch with the tip in front of the column."""
    model = ArmModel()
    rng = np.random.default_rng(9)
    sign = 1.0 if elbow == "down" else -1.0
    q = np.column_stack([rng.uniform(-np.pi, np.pi, 300), rng.uniform(-np.pi, np.pi, 300),
                         sign * rng.uniform(0.05, np.pi - 0.05, 300)])
    L2, L3 = model.params.lengths[1:]
    rad = L2 * np.cos(q[:, 1]) + L3 * np.cos(q[:, 1] + q[:, 2])
    q = q[rad > 0.05]
    q_ik = model.ik(model.fk(q), elbow=elbow)
    diff = np.angle(np.exp(1j * (q_ik - q)))
    np.testing.assert_allclose(diff, 0.0, atol=1e-9)


def test_ik_unreachable_and_clip():
    model = ArmModel()
    d1, L2, L3 = model.params.lengths
    shoulder = np.array([0.0, 0.0, d1])
    direction = np.array([0.3, -0.5, 0.4])
    direction /= np.linalg.norm(direction)
    far = shoulder + 0.8 * direction
    near = shoulder + 0.05 * direction
    for pt, boundary in ((far, L2 + L3), (near, abs(L2 - L3))):
        for elbow in ("down", "up"):
            with pytest.raises(ValueError):
                model.ik(pt, elbow=elbow)
            with pytest.raises(ValueError):
                model.ik(np.stack([shoulder + 0.5 * direction, pt]), elbow=elbow)
            q = model.ik(pt, elbow=elbow, clip=True)
            tip = model.fk(q)
            np.testing.assert_allclose(tip, shoulder + boundary * direction, atol=1e-9)
    with pytest.raises(ValueError):
        model.ik(shoulder + 0.5 * direction, elbow="sideways")


# ---- hydrodynamic damping ---------------------------------------------------------------------------------------
def test_damping_zero_at_rest_in_still_water():
    model = ArmModel(PARAMS["water_payload"])
    rng = np.random.default_rng(2)
    q = rng.uniform(-np.pi, np.pi, (20, 3))
    np.testing.assert_array_equal(model.damping_torque(q, np.zeros_like(q)), 0.0)
    np.testing.assert_array_equal(model.damping_torque(q, np.zeros_like(q), current=[0.0, 0.0, 0.0]), 0.0)


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_damping_from_current_at_rest_changes_sign(q, qd):
    model = ArmModel()
    v = np.array([0.25, -0.4, 0.15])
    D_plus = model.damping_torque(q, np.zeros(3), current=v)
    D_minus = model.damping_torque(q, np.zeros(3), current=-v)
    assert np.abs(D_plus).max() > 1e-3
    np.testing.assert_allclose(D_minus, -D_plus, rtol=1e-12, atol=1e-15)


def test_current_pushes_the_arm_downstream():
    """A current along +y pushes the arm (in the x-z plane) to positive yaw; an upward current lifts it."""
    model = ArmModel()
    D = model.damping_torque([0.0, 0.3, 0.4], np.zeros(3), current=[0.0, 0.5, 0.0])
    assert D[0] < 0.0            # D is on the left-hand side: generalized force = -D > 0
    D = model.damping_torque([0.0, 0.0, 0.0], np.zeros(3), current=[0.0, 0.0, 0.5])
    assert D[1] < 0.0 and D[2] < 0.0
    # with gravity compensated, the current accelerates the arm so that its force does positive work
    qdd = model.forward_dynamics([0.0, 0.0, 0.0], np.zeros(3), model.gravity_vector([0.0, 0.0, 0.0]),
                                 current=[0.0, 0.0, 0.5])
    assert qdd @ (-D) > 0.0
    assert qdd[1] > 0.0                          # the shoulder lifts
    assert (model.jacobian([0.0, 0.0, 0.0]) @ qdd)[2] > 0.0      # the tip accelerates upward


@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
@pytest.mark.parametrize("current", [(0.0, 0.0, 0.0), (0.3, -0.2, 0.1), (-0.8, 0.5, 0.0)])
def test_damping_matches_strip_integral(q, qd, current):
    """Morison drag vs a 2000-strip integral. The model uses 4 Gauss points per link, which is inexact where
    |v_normal| has a kink along a link, so the general check is loose (measured worst case ~2% of |Q|)."""
    p = PARAMS["odd_water_payload"]
    Q_ref = ref.hydro_generalized_force(p, q, qd, current, n_strips=2000)
    assert_rel(-ArmModel(p).damping_torque(q, qd, current), Q_ref, 5e-2, "damping vs strips")


@pytest.mark.parametrize("name", list(WATER))
@pytest.mark.parametrize("q, qd", [
    (np.array([0.4, 0.3, 0.0]), np.array([0.0, 1.3, 0.0])),      # straight arm pitching: |v_n| linear in s
    (np.array([-1.0, -0.5, 0.9]), np.array([0.0, -0.8, 0.0])),   # bent, q2 only: constant axial flow on link 3
    (np.array([2.0, 0.2, -0.6]), np.array([1.7, 0.0, 0.0])),     # pure yaw, whole arm in front of the column
])
def test_damping_exact_where_integrand_is_polynomial(name, q, qd):
    """Where |v_normal| is polynomial along each link the 4-point Gauss rule is exact: tight check of Cd, Cf,
    linear damping and the column skin friction."""
    p = WATER[name]
    Q_ref = ref.hydro_generalized_force(p, q, qd, n_strips=2000)
    assert_rel(-ArmModel(p).damping_torque(q, qd), Q_ref, 1e-6, "damping (polynomial case)")


# ---- forward / inverse dynamics ---------------------------------------------------------------------------------
@pytest.mark.parametrize("q, qd", CONFIGS, ids=CONFIG_IDS)
def test_forward_inverse_round_trip(named_params, q, qd):
    _, p = named_params
    model = ArmModel(p)
    current = np.array([0.2, -0.1, 0.05]) if p.fluid_density > 0 else None
    qdd = np.array([0.7, -1.9, 2.6])
    tau = model.inverse_dynamics(q, qd, qdd, current)
    assert_rel(model.forward_dynamics(q, qd, tau, current), qdd, 1e-10, "fd(id(qdd))")
    tau2 = np.array([5.0, -12.0, 3.0])
    qdd2 = model.forward_dynamics(q, qd, tau2, current)
    assert_rel(model.inverse_dynamics(q, qd, qdd2, current), tau2, 1e-10, "id(fd(tau))")
    # and the terms of the equation of motion separately
    lhs = (model.mass_matrix(q) @ qdd2 + model.coriolis_torque(q, qd) + model.damping_torque(q, qd, current)
           + model.gravity_vector(q))
    assert_rel(lhs, tau2, 1e-10, "M qdd + C qd + D + G")


# ---- batches ------------------------------------------------------------------------------------------------------
def test_batch_matches_rows():
    p = PARAMS["odd_water_payload"]
    model = ArmModel(p)
    rng = np.random.default_rng(13)
    n = 6
    q = rng.uniform(-np.pi, np.pi, (n, 3))
    qd = rng.normal(size=(n, 3))
    qdd = rng.normal(size=(n, 3))
    tau = rng.normal(0.0, 5.0, (n, 3))
    cur = rng.normal(0.0, 0.3, (n, 3))
    pts = model.fk(q)
    one_current = np.array([0.1, -0.3, 0.2])
    batched = {
        "fk": (model.fk(q), lambda i: model.fk(q[i])),
        "jacobian": (model.jacobian(q), lambda i: model.jacobian(q[i])),
        "ik_down": (model.ik(pts, "down"), lambda i: model.ik(pts[i], "down")),
        "ik_up": (model.ik(pts, "up"), lambda i: model.ik(pts[i], "up")),
        "mass_matrix": (model.mass_matrix(q), lambda i: model.mass_matrix(q[i])),
        "mass_matrix_gradient": (model.mass_matrix_gradient(q), lambda i: model.mass_matrix_gradient(q[i])),
        "coriolis_matrix": (model.coriolis_matrix(q, qd), lambda i: model.coriolis_matrix(q[i], qd[i])),
        "coriolis_torque": (model.coriolis_torque(q, qd), lambda i: model.coriolis_torque(q[i], qd[i])),
        "gravity_vector": (model.gravity_vector(q), lambda i: model.gravity_vector(q[i])),
        "damping": (model.damping_torque(q, qd, cur), lambda i: model.damping_torque(q[i], qd[i], cur[i])),
        "damping_one_current": (model.damping_torque(q, qd, one_current),
                                lambda i: model.damping_torque(q[i], qd[i], one_current)),
        "forward": (model.forward_dynamics(q, qd, tau, cur),
                    lambda i: model.forward_dynamics(q[i], qd[i], tau[i], cur[i])),
        "inverse": (model.inverse_dynamics(q, qd, qdd, cur),
                    lambda i: model.inverse_dynamics(q[i], qd[i], qdd[i], cur[i])),
        "kinetic_energy": (model.kinetic_energy(q, qd), lambda i: model.kinetic_energy(q[i], qd[i])),
        "potential_energy": (model.potential_energy(q), lambda i: model.potential_energy(q[i])),
    }
    for name, (batch, row) in batched.items():
        batch = np.asarray(batch)
        assert batch.shape[0] == n, name
        for i in range(n):
            single = np.asarray(row(i))
            assert single.shape == batch.shape[1:], name
            np.testing.assert_allclose(batch[i], single, rtol=1e-13, atol=1e-14, err_msg=name)


# ---- bad inputs ----------------------------------------------------------------------------------------------------
BAD_VECTORS = {
    "short": np.zeros(2),
    "long": np.zeros(4),
    "column": np.zeros((3, 1)),
    "3d": np.zeros((2, 3, 3)),
    "scalar": np.float64(1.0),
    "nan": np.array([0.1, np.nan, 0.2]),
    "inf": np.array([[0.1, 0.2, 0.3], [np.inf, 0.0, 0.0]]),
}


@pytest.mark.parametrize("bad", list(BAD_VECTORS))
def test_bad_inputs_raise(bad):
    model = ArmModel()
    x = BAD_VECTORS[bad]
    good = np.array([0.1, 0.2, 0.3])
    calls = {
        "fk(x)": lambda: model.fk(x),
        "jacobian(x)": lambda: model.jacobian(x),
        "ik(x)": lambda: model.ik(x),
        "mass_matrix(x)": lambda: model.mass_matrix(x),
        "mass_matrix_gradient(x)": lambda: model.mass_matrix_gradient(x),
        "gravity_vector(x)": lambda: model.gravity_vector(x),
        "potential_energy(x)": lambda: model.potential_energy(x),
        "kinetic_energy(x, qd)": lambda: model.kinetic_energy(x, good),
        "kinetic_energy(q, x)": lambda: model.kinetic_energy(good, x),
        "coriolis_matrix(x, qd)": lambda: model.coriolis_matrix(x, good),
        "coriolis_torque(q, x)": lambda: model.coriolis_torque(good, x),
        "damping_torque(x, qd)": lambda: model.damping_torque(x, good),
        "damping_torque(q, qd, current=x)": lambda: model.damping_torque(good, good, current=x),
        "forward_dynamics(q, qd, x)": lambda: model.forward_dynamics(good, good, x),
        "forward_dynamics(x, qd, tau)": lambda: model.forward_dynamics(x, good, good),
        "inverse_dynamics(q, qd, x)": lambda: model.inverse_dynamics(good, good, x),
        "inverse_dynamics(q, x, qdd)": lambda: model.inverse_dynamics(good, x, good),
    }
    accepted = []
    for name, call in calls.items():
        try:
            call()
        except ValueError:
            continue
        accepted.append(name)
    assert not accepted, f"{bad} input accepted by: {accepted}"


def test_mismatched_batch_lengths_raise():
    model = ArmModel()
    q2, q3 = np.full((2, 3), 0.3), np.full((3, 3), 0.3)
    with pytest.raises(ValueError):
        model.coriolis_torque(q2, q3)
    with pytest.raises(ValueError):
        model.coriolis_matrix(q2, q3)
    with pytest.raises(ValueError):
        model.forward_dynamics(q2, q2, np.zeros((4, 3)))
    with pytest.raises(ValueError):
        model.inverse_dynamics(q2, q2, np.zeros((4, 3)))


@pytest.mark.parametrize("n_current", [2, 4])
def test_current_batch_length_must_match(n_current):
    """A current batch whose length is neither 1 nor N must be rejected (not silently truncated or read out of
    bounds)."""
    model = ArmModel()
    q = np.full((3, 3), 0.3)
    qd = np.full((3, 3), 0.4)
    cur = np.full((n_current, 3), 0.2)
    with pytest.raises(ValueError):
        model.damping_torque(q, qd, current=cur)
    with pytest.raises(ValueError):
        model.forward_dynamics(q, qd, np.zeros((3, 3)), current=cur)


BROADCAST_CASES = {
    "coriolis_torque": lambda m, a, b: m.coriolis_torque(a, b),
    "coriolis_matrix": lambda m, a, b: m.coriolis_matrix(a, b),
    "damping_torque": lambda m, a, b: m.damping_torque(a, b),
    "forward_qd": lambda m, a, b: m.forward_dynamics(a, b, np.full(np.shape(a), 1.5)),
    "forward_tau": lambda m, a, b: m.forward_dynamics(a, np.full(np.shape(a), 0.5), b),
    "inverse_qdd": lambda m, a, b: m.inverse_dynamics(a, np.full(np.shape(a), 0.5), b),
}


@pytest.mark.parametrize("which", ["batch_then_one", "one_then_batch"])
@pytest.mark.parametrize("method", list(BROADCAST_CASES))
def test_length_one_batches_broadcast_or_raise(method, which):
    """Mixing an (N, 3) and a (1, 3) argument is accepted by the length check, so it must broadcast like numpy
    (the same as tiling the (1, 3) row) -- or raise ValueError. It must not give garbage or drop rows."""
    model = ArmModel()
    rng = np.random.default_rng(17)
    n = 5
    big = rng.uniform(-1.0, 1.0, (n, 3))
    one = rng.uniform(-1.0, 1.0, (1, 3))
    call = BROADCAST_CASES[method]
    a, b = (big, one) if which == "batch_then_one" else (one, big)
    a_full, b_full = np.broadcast_to(a, (n, 3)).copy(), np.broadcast_to(b, (n, 3)).copy()
    expected = call(model, a_full, b_full)
    try:
        got = call(model, a, b)
    except ValueError:
        return
    got = np.asarray(got)
    assert got.shape == expected.shape, f"{method}({a.shape}, {b.shape}) returned shape {got.shape}"
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("kwargs", [
    dict(lengths=(0.5, 0.4)), dict(radii=(0.05, -0.01, 0.03)), dict(density=0.0), dict(fluid_density=-1.0),
    dict(payload_mass=float("nan")), dict(torque_limits=(1.0, 0.0, 1.0)), dict(drag_coefficient=-0.1),
    dict(coulomb_friction=(0.1, -0.1, 0.0)), dict(viscous_friction=(0.1, 0.1)), dict(payload_volume=-1e-3),
    dict(payload_volume=11.0), dict(drag_factors=(1.0, 1.0, 1.0)), dict(drag_factors=(-0.1, 1.0)),
])
def test_bad_params_raise(kwargs):
    with pytest.raises(ValueError):
        ArmParams(**kwargs)

"""uwmanip_gym.arms.mjcf: the MJCF of an ArmSpec is, in MuJoCo, the same rigid-body arm as SerialArmModel's (mass
matrix, bias force, RK4 trajectories to rounding); in water it loads and steps, its buoyancy is the spec's, and its
fluid coefficients give our strips' drag in the motions they were matched on (benchmarks/mujoco_agreement.py has
the numbers of the water models' differences)."""

from __future__ import annotations

import ast
import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from arm_fixtures import rich_spec  # noqa: E402

from uwmanip_gym._kernels import GAUSS_W, GAUSS_X  # noqa: E402
from uwmanip_gym.arms import (  # noqa: E402
    ArmSpec,
    Cylinder,
    Fluid,
    Joint,
    Link,
    SerialArmModel,
    alpha5,
    paper_arm,
)
from uwmanip_gym.arms.mjcf import (  # noqa: E402
    BUOYANCY_MASS,
    MJCF_INFINITY,
    fluid_coefficients,
    to_mjcf,
    viscosity,
)
from uwmanip_gym.params import ArmParams  # noqa: E402

RTOL = 1e-10


def _rich_spec() -> ArmSpec:
    """tests/arm_fixtures.py's spec of every field, with plain names and a wrist that has mass."""
    spec = rich_spec()
    links = tuple(replace(link, name=f"link_{k}") for k, link in enumerate(spec.links))
    # MuJoCo refuses a massless moving body: the dry wrist gets a small mass and inertia
    links = links[:2] + (Link("link_2", 0.3, (0.01, 0.0, 0.0), (1e-4, 1e-4, 1e-4, 0.0, 0.0, 0.0)),) + links[3:]
    joints = tuple(replace(joint, name=f"joint_{k}") for k, joint in enumerate(spec.joints))
    return replace(spec, links=links, joints=joints)


FRICTIONLESS = {"alpha5": lambda: alpha5(friction=False), "paper": paper_arm,
                "alpha5_payload": lambda: alpha5(payload_mass=0.5, payload_volume=2e-4, friction=False)}
SPECS = {**FRICTIONLESS, "rich": _rich_spec}


def _load(spec: ArmSpec, **kwargs):
    model = mujoco.MjModel.from_xml_string(to_mjcf(spec, **kwargs))
    return model, mujoco.MjData(model)


def _full_mass(model, data) -> np.ndarray:
    M = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, M)              # MuJoCo 4: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(model, M, data.qM)           # MuJoCo 3: (m, dst, M)
    return M


def _forward(model, data, q, qd) -> None:
    data.qpos[:] = q
    data.qvel[:] = qd
    mujoco.mj_forward(model, data)


def _close(a, b, rtol=RTOL) -> None:
    a, b = np.asarray(a), np.asarray(b)
    scale = max(1.0e-300, float(np.abs(b).max()))
    assert np.abs(a - b).max() <= rtol * scale, (a, b, np.abs(a - b).max() / scale)


# ------------------------------------------------------------------------------------------------------ the document


def test_the_module_does_not_import_mujoco():
    source = Path(__file__).parents[1] / "uwmanip_gym" / "arms" / "mjcf.py"
    for node in ast.walk(ast.parse(source.read_text())):
        if isinstance(node, ast.Import):
            assert all(not a.name.startswith("mujoco") for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert not (node.module or "").startswith("mujoco")


@pytest.mark.parametrize("name", sorted(SPECS))
def test_the_document_carries_the_spec(name):
    spec = SPECS[name]()
    model, data = _load(spec, timestep=0.004, integrator="implicitfast")
    n = spec.n_joints
    assert (model.nq, model.nv, model.nu) == (n, n, n)
    assert model.opt.timestep == 0.004 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert tuple(model.opt.gravity) == (0.0, 0.0, -spec.fluid.gravity)
    assert model.opt.density == spec.fluid.density and model.opt.viscosity == viscosity(spec) > 0.0
    # the links' masses exactly (the payload in the last), nothing from the geoms; buoyancy bodies weigh 1e-16 kg
    masses = {model.body(i).name: model.body_mass[i] for i in range(model.nbody)}
    for i, link in enumerate(spec.links):
        expected = link.mass + (spec.payload_mass if i == n - 1 else 0.0)
        assert masses.pop(link.name) == pytest.approx(expected, rel=1e-15)
    assert masses.pop("world") == 0.0
    assert all(name.endswith("_buoyancy") and mass == BUOYANCY_MASS for name, mass in masses.items())
    assert (model.geom_contype == 0).all() and (model.geom_conaffinity == 0).all()
    for j, joint in enumerate(spec.joints):
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.dof_damping[j] == joint.viscous_friction
        assert model.dof_frictionloss[j] == joint.coulomb_friction
        limited = not (math.isinf(joint.lower) and math.isinf(joint.upper))
        assert bool(model.jnt_limited[j]) == limited
        if limited:
            assert tuple(model.jnt_range[j]) == tuple(math.copysign(MJCF_INFINITY, v) if math.isinf(v) else v
                                                      for v in (joint.lower, joint.upper))
        assert tuple(model.jnt_actfrcrange[j]) == (-joint.effort, joint.effort)
        assert model.actuator_gear[j, 0] == joint.effort and tuple(model.actuator_ctrlrange[j]) == (-1.0, 1.0)
    # the tip site is the kernel's tool point; an action of 1 is the full torque
    q = np.random.default_rng(3).uniform(-2.0, 2.0, n)
    data.ctrl[:] = 1.0
    _forward(model, data, q, np.zeros(n))
    np.testing.assert_allclose(data.site("tip").xpos, SerialArmModel(spec).fk(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(data.qfrc_actuator, spec.torque_limits, rtol=1e-15)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_in_air_the_document_has_no_fluid(name):
    spec = SPECS[name]()
    model, _ = _load(spec, fluid=False)
    assert model.opt.density == 0.0 and model.opt.viscosity == 0.0
    assert (model.body_gravcomp == 0.0).all() and (model.geom_fluid[:, 0] == 0.0).all()
    assert model.nbody == spec.n_joints + 1


def test_bad_arguments_and_links_mujoco_refuses():
    spec = paper_arm()
    with pytest.raises(ValueError, match="integrator"):
        to_mjcf(spec, integrator="RK45")
    with pytest.raises(ValueError, match="timestep"):
        to_mjcf(spec, timestep=0.0)
    with pytest.raises(TypeError):
        to_mjcf(spec, fluid="yes")
    massless = replace(spec, links=(*spec.links[:2], replace(spec.links[2], mass=0.0)))
    with pytest.raises(ValueError, match="mjMINVAL"):
        to_mjcf(massless)
    rod = replace(spec, links=(*spec.links[:2], replace(spec.links[2], inertia=(0.0, 0.01, 0.01, 0.0, 0.0, 0.0))))
    with pytest.raises(ValueError, match="principal moment"):            # a thin rod: MuJoCo's compiler refuses it
        to_mjcf(rod)
    ET.fromstring(to_mjcf(spec))


# --------------------------------------------------------------------------------------- (a) the rigid-body model


@pytest.mark.parametrize("name", sorted(SPECS))
def test_in_air_mass_matrix_and_bias_are_ours(name):
    """MuJoCo's M (mj_fullM) and qfrc_bias (C qd + G) are SerialArmModel(spec.in_air())'s to 1e-10 relative (measured:
    ~1e-15) at random states, so the MJCF is the same rigid-body arm; the viscous friction is MuJoCo's damping."""
    spec = SPECS[name]()
    ours = SerialArmModel(spec.in_air())
    model, data = _load(spec, fluid=False)
    rng = np.random.default_rng(11)
    fv = np.array([j.viscous_friction for j in spec.joints])
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, spec.n_joints)
        qd = rng.uniform(-2.0, 2.0, spec.n_joints)
        _forward(model, data, q, qd)
        _close(_full_mass(model, data), ours.mass_matrix(q))
        _close(data.qfrc_bias, ours.bias_torque(q, qd) - ours.friction_torque(qd))
        _close(data.qfrc_passive, -fv * qd)


# ------------------------------------------------------------------------------------------- (b) the trajectories


def _mujoco_run(spec: ArmSpec, x0, tau, h: float, seconds: float, fluid: bool = False) -> np.ndarray:
    """q at every step of MuJoCo (RK4, timestep h) from x0 = (q, qd) under the constant torque tau (as ctrl =
    tau / effort), joint limits off (the kernel has none)."""
    model, data = _load(spec, fluid=fluid, timestep=h, integrator="RK4")
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    n = spec.n_joints
    data.qpos[:], data.qvel[:] = x0[:n], x0[n:]
    data.ctrl[:] = np.asarray(tau) / np.asarray(spec.torque_limits)
    out = [data.qpos.copy()]
    for _ in range(round(seconds / h)):
        mujoco.mj_step(model, data)
        out.append(data.qpos.copy())
    return np.array(out)


def _kernel_run(spec: ArmSpec, x0, tau, h: float, seconds: float) -> np.ndarray:
    model = SerialArmModel(spec)
    x = np.array(x0, dtype=float)
    out = [x[:spec.n_joints].copy()]
    for _ in range(round(seconds / h)):
        x = model.step(x, tau, dt=h, nsub=1)
        out.append(x[:spec.n_joints].copy())
    return np.array(out)


def _scenario(spec: ArmSpec, rng) -> tuple[np.ndarray, np.ndarray]:
    """A random state and a constant torque that holds the arm's weight and accelerates each joint by up to
    3 rad/s^2 (raw random torques would spin the Alpha 5's light wrist at 1e4 rad/s^2)."""
    ours = SerialArmModel(spec)
    q0 = rng.uniform(-2.0, 2.0, spec.n_joints)
    qd0 = rng.uniform(-1.0, 1.0, spec.n_joints)
    tau = ours.gravity_vector(q0) + ours.mass_matrix(q0) @ rng.uniform(-3.0, 3.0, spec.n_joints)
    return np.concatenate([q0, qd0]), tau


@pytest.mark.parametrize("name", ["alpha5", "paper"])
def test_in_air_rk4_trajectories_agree_to_rounding(name):
    """MuJoCo's RK4 is the kernel's classical RK4 (the same tableau on the same ODE, mj_RungeKutta): over 1 s the two
    agree to rounding (measured here: 2e-15 to 6e-13 rad), so the difference does not shrink with h; it is orders of
    magnitude below either's own truncation error, which does, ~17-fold when h halves (measured at h = 2.5 ms
    against h = 0.625 ms: 3e-9 to 8e-5 rad)."""
    spec = FRICTIONLESS[name]().in_air()
    rng = np.random.default_rng(5)
    for _ in range(3):
        x0, tau = _scenario(spec, rng)
        h = 0.0025
        mj, ours = _mujoco_run(spec, x0, tau, h, 1.0), _kernel_run(spec, x0, tau, h, 1.0)
        mj_half = _mujoco_run(spec, x0, tau, h / 2, 1.0)
        fine = _kernel_run(spec, x0, tau, h / 4, 1.0)[-1]
        agreement = np.abs(mj - ours).max()
        error_h, error_half = np.abs(ours[-1] - fine).max(), np.abs(mj_half[-1] - fine).max()
        assert agreement < 1e-10
        assert agreement < 1e-3 * error_h
        assert error_half < error_h / 8.0          # fourth order: 16 in the limit


def test_viscous_friction_is_mujoco_damping():
    spec = paper_arm(ArmParams(viscous_friction=(0.5, 0.3, 0.2))).in_air()
    x0, tau = _scenario(spec, np.random.default_rng(9))
    mj, ours = _mujoco_run(spec, x0, tau, 0.0025, 1.0), _kernel_run(spec, x0, tau, 0.0025, 1.0)
    assert np.abs(mj - ours).max() < 1e-10


# ---------------------------------------------------------------------------------------------------- (c) in water


@pytest.mark.parametrize("name", sorted(SPECS))
def test_in_water_the_model_steps_and_its_buoyancy_is_the_specs(name):
    """MuJoCo's fluid model adds no force at rest (it has no buoyancy: density enters only velocity terms), so the
    buoyancy is gravcomp with the spec's volumes and centroids: MuJoCo's qfrc_bias - qfrc_passive at rest (weight
    minus buoyancy) is our G(q) to 1e-10, and the total buoyant force is rho g sum(displaced volumes).

    Measured (rho = 1025 kg/m^3, g = 9.81 m/s^2): the Reach Alpha 5 weighs 10.183 N; its datasheet's displaced
    volumes sum to 0.4160 L, a buoyant force of 4.1830 N (ours, and MuJoCo's through gravcomp); its hull cylinders
    hold 0.6087 L (6.1205 N) and MuJoCo's ellipsoids of those cylinders (semi-axes r, r, L/2) 0.4058 L (4.0803 N),
    used by MuJoCo only for the added mass and the Magnus force. The paper's arm (uniform cylinders: volume and
    centroid from the hull): 123.89 N weight, 6.3146 L, 63.495 N buoyant force; ellipsoids 4.2097 L."""
    spec = SPECS[name]()
    model, data = _load(spec)
    ours = SerialArmModel(spec)
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.uniform(-math.pi, math.pi, spec.n_joints)
        _forward(model, data, q, np.zeros(spec.n_joints))
        assert (data.qfrc_fluid == 0.0).all()
        _close(data.qfrc_bias - data.qfrc_passive, ours.gravity_vector(q))
    rho, g = spec.fluid.density, spec.fluid.gravity
    displaced = sum(link.displaced_volume for link in spec.links) + spec.payload_volume
    buoyant = g * float(model.body_gravcomp @ model.body_mass)
    assert buoyant == pytest.approx(rho * g * displaced, rel=1e-13)
    cylinders = sum(c.volume for link in spec.links for c in link.hull)
    ellipsoids = sum(4.0 / 3.0 * math.pi * r * r * h for (r, h, _), kind in zip(model.geom_size, model.geom_type)
                     if kind == mujoco.mjtGeom.mjGEOM_CYLINDER)
    assert ellipsoids == pytest.approx(2.0 / 3.0 * cylinders, rel=1e-12)
    if name == "alpha5":
        assert displaced == pytest.approx(0.416e-3, rel=1e-12)
        assert cylinders == pytest.approx(0.6087e-3, abs=1e-7)
    # it steps: 1 s from a random state under a torque, finite
    x0, tau = _scenario(spec, rng)
    q = _mujoco_run(spec, x0, tau, 0.0025, 1.0, fluid=True)
    assert np.isfinite(q).all() and np.abs(q - x0[:spec.n_joints]).max() > 1e-3


@pytest.mark.parametrize("name", sorted(FRICTIONLESS))
def test_in_water_mujocos_mass_matrix_is_the_rigid_one(name):
    """MuJoCo's ellipsoid model leaves the added mass's acceleration term out: its M in water is the rigid arm's,
    ours has the added mass (measured on the diagonal of the links' own M, the drives aside, random q: +24 to +78 %
    on the Alpha 5's E, D, C, 0 on B,
    whose cylinders lie on its axis; +21 to +51 % on the paper's arm)."""
    spec = FRICTIONLESS[name]()
    model, data = _load(spec)
    wet, dry = SerialArmModel(spec), SerialArmModel(spec.in_air())
    q = np.random.default_rng(4).uniform(-math.pi, math.pi, spec.n_joints)
    _forward(model, data, q, np.zeros(spec.n_joints))
    M = _full_mass(model, data)
    _close(M, dry.mass_matrix(q))
    added = wet.mass_matrix(q) - M
    links = np.trace(M) - sum(j.armature for j in spec.joints)         # the links' own, without the drives
    assert np.linalg.eigvalsh(added).min() > -1e-12 and np.trace(added) > 0.2 * links


# -------------------------------------------------------------------------------- the fluid coefficients' meaning


def _one_link(cyl: Cylinder, *, fluid: Fluid | None = None) -> ArmSpec:
    """One joint about z turning one link with one hull cylinder (default water: no linear damping)."""
    link = Link("l", 1.0, (0.1, 0.1, 0.1), (0.1, 0.1, 0.1, 0.0, 0.0, 0.0), (cyl,))
    return ArmSpec("one_link", (Joint("j", effort=1.0),), (link,),
                   fluid=Fluid(linear_damping=0.0) if fluid is None else fluid)


def _drag(spec: ArmSpec, qd: float) -> tuple[float, float]:
    """(MuJoCo's fluid torque, ours: minus the damping torque) on the one joint at rate qd, gravity aside."""
    model, data = _load(spec)
    _forward(model, data, [0.0], [qd])
    return float(data.qfrc_fluid[0]), float(-SerialArmModel(spec).damping_torque([0.0], [qd])[0])


def test_fluid_coefficients_give_our_drag_normal_to_the_axis():
    # a cylinder parallel to the joint axis at 0.5 m: every strip moves normal to the axis at the same speed (the
    # spin of the geom about its own axis adds MuJoCo's angular drag of ~1e-5 relative)
    spec = _one_link(Cylinder(0.02, 0.2, (0.5, 0.0, 0.0), (0.0, 0.0, 1.0), drag_factor=0.8, spin_friction=False))
    mj, ours = _drag(spec, 1.5)
    assert mj == pytest.approx(ours, rel=1e-4) and ours < 0.0


def test_fluid_coefficients_give_our_drag_turning_about_the_centre():
    # a cylinder across the joint axis, centred on it: MuJoCo's angular drag is the strips' exact integral; the
    # kernel's 4 Gauss strips integrate the |s|^3 of the torque 0.9 % low (int_{-1}^{1} |x|^3 dx = 1/2: 0.4955)
    spec = _one_link(Cylinder(0.03, 0.4, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
    mj, ours = _drag(spec, 2.0)
    gauss = float(np.sum(GAUSS_W * np.abs(GAUSS_X) ** 3))
    assert gauss == pytest.approx(0.4955, abs=1e-4)
    assert mj / ours == pytest.approx(0.5 / gauss, rel=1e-12) and ours < 0.0


def test_fluid_coefficients_give_our_spin_friction_on_the_first_axis():
    # a column on the first joint's axis: no strips in the kernel, only its spin skin friction; MuJoCo's spin drag
    # with C_angular = 15 Cf / 4 is that exactly (and the viscosity fit has no strips to fit: 0)
    spec = _one_link(Cylinder(0.05, 0.5, (0.0, 0.0, 0.25), (0.0, 0.0, 1.0)), fluid=Fluid())
    assert fluid_coefficients(spec.links[0].hull[0], strips=False) == (0.0, 0.0, 0.0375, 0.0, 0.0)
    assert viscosity(spec) == 0.0
    mj, ours = _drag(spec, -3.0)
    assert mj == pytest.approx(ours, rel=1e-12) and ours > 0.0


def test_a_link_turning_about_its_end_meets_five_eighths_of_the_strips_drag():
    # the discrepancy the lumped model cannot avoid (module docstring): strip theory integrates (h + s)^3 along the
    # link (exact with 4 Gauss strips, a cubic), 4 rho Cd r h^4 w^2; MuJoCo takes the centre's velocity w h at the
    # lever h plus the angular drag about the centre, (2 + 1/2) rho Cd r h^4 w^2
    spec = _one_link(Cylinder(0.02, 0.3, (0.15, 0.0, 0.0), (1.0, 0.0, 0.0), spin_friction=False))
    mj, ours = _drag(spec, 1.0)
    assert mj / ours == pytest.approx(5.0 / 8.0, rel=1e-12)

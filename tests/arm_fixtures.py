"""Arms the tests of uwmanip_gym.arms share: a spec that uses every field, and Pinocchio's model of a spec."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwmanip_gym.arms import ArmSpec, Cylinder, Fluid, Joint, Link
from uwmanip_gym.arms.spec import rpy_matrix


def pinocchio():
    """The pinocchio module, or skip the test."""
    return pytest.importorskip("pinocchio")


def rich_spec() -> ArmSpec:
    """Everything a spec can say: finite, one-sided and no limits, finite and infinite speeds, friction, payload,
    several cylinders per link with their own coefficients, explicit volume and centroid, rotated joint frames, an
    oblique axis, a dry massless link, names that clash with the writer's base_link / tool / tool_joint."""
    column = Link("base_link", 4.0, (0.01, -0.02, 0.2), (0.05, 0.06, 0.02, 0.001, -0.002, 0.003),
                  (Cylinder(0.06, 0.4, (0.0, 0.0, 0.2)),
                   Cylinder(0.02, 0.1, (0.05, 0.0, 0.35), (0.0, 0.6, 0.8), added_mass_coefficient=0.7,
                            drag_coefficient=0.9, drag_factor=0.8, skin_friction_coefficient=0.02,
                            spin_friction=False)),
                  volume=0.0051, centroid=(0.0, 0.001, 0.21))
    upper = Link("tool", 2.5, (0.2, 0.0, 0.01), (0.002, 0.03, 0.031, 0.0, 0.0005, 0.0),
                 (Cylinder(0.04, 0.4, (0.2, 0.0, 0.0), (1.0, 0.0, 0.0), drag_factor=0.93),
                  Cylinder(0.05, 0.08, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), spin_friction=False),
                  Cylinder(0.03, 0.05, (0.4, 0.0, 0.0), (0.0, 0.0, -1.0))),
                 volume=0.0031)
    wrist = Link("wrist", 0.0)
    fore = Link("fore", 1.2, (0.1, 0.0, 0.0), (0.0005, 0.004, 0.004, 0.0, 0.0, 0.0),
                (Cylinder(0.03, 0.25, (0.125, 0.0, 0.0), (1.0, 0.0, 0.0)),), centroid=(0.12, 0.0, 0.001))
    joints = (
        Joint("yaw", (0.0, 0.0, 0.05), (0.0, 0.0, 0.3), (0.0, 0.0, 1.0), -math.inf, math.inf, math.inf, 30.0,
              coulomb_friction=0.4, viscous_friction=0.2),
        Joint("tool_joint", (0.0, 0.0, 0.4), (0.1, -0.2, 0.05), (0.0, -1.0, 0.0), -1.5, 2.0, 1.2, 25.0,
              coulomb_friction=0.1, armature=0.05),
        Joint("roll", (0.4, 0.0, 0.0), (0.0, 0.0, 0.0), (0.6, 0.8, 0.0), -math.inf, 3.0, 4.0, 5.0,
              viscous_friction=0.05),
        Joint("pitch", (0.02, 0.0, 0.0), (0.0, 1.5707963267948966, 0.0), (0.0, 1.0, 0.0), -2.0, math.inf,
              math.inf, 8.0, armature=0.002),
    )
    return ArmSpec("rich_arm", joints, (column, upper, wrist, fore), tip=(0.25, 0.01, -0.02), payload_mass=0.7,
                   payload_volume=0.0002, fluid=Fluid(1000.0, 9.80665, 2e-3),
                   source='handcrafted: "all" the fields\n\ttab & <angle> brackets')


def pinocchio_model(spec: ArmSpec):
    """A Pinocchio model built by code from the spec's joints and inertials (the payload a point mass at the tip)."""
    pin = pinocchio()
    model = pin.Model()
    parent = 0
    for joint, link in zip(spec.joints, spec.links):
        placement = pin.SE3(rpy_matrix(joint.origin_rpy), np.array(joint.origin_xyz))
        parent = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.array(joint.axis)), placement, joint.name)
        model.appendBodyToJoint(parent, pin.Inertia(link.mass, np.array(link.com), link.inertia_tensor),
                                pin.SE3.Identity())
    if spec.payload_mass:
        model.appendBodyToJoint(parent, pin.Inertia(spec.payload_mass, np.array(spec.tip), np.zeros((3, 3))),
                                pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -spec.fluid.gravity]), np.zeros(3))
    model.armature = np.array([j.armature for j in spec.joints])      # the drives' rotors (crba, aba, rnea)
    return model


def pinocchio_q(model, angles) -> np.ndarray:
    """Pinocchio's configuration of joint angles (a continuous joint's is cos, sin)."""
    out = []
    for joint, angle in zip(list(model.joints)[1:], angles):
        out.extend([math.cos(angle), math.sin(angle)] if joint.nq == 2 else [angle])
    return np.array(out)


def warm_chain_kernels() -> None:
    """Compile (or load) every entry point of the chain kernel (uwmanip_gym._chain) into numba's cache: each
    SerialArmModel method, with and without joint friction (conftest.py runs it beside the env kernels' warm-up)."""
    from uwmanip_gym.arms import SerialArmModel, alpha5

    for spec in (alpha5(), alpha5(friction=False)):
        model = SerialArmModel(spec)
        q = np.full(4, 0.5)
        model.mass_matrix(q)
        model.forward_dynamics(q, q, q, current=(0.1, 0.0, 0.0))
        model.inverse_dynamics(q, q, q)
        model.potential_energy(q)
        model.fk(q)
        model.jacobian(q)
        model.link_poses(q)
        model.ik(model.fk(q), q)
        model.step(np.zeros(8), q, 0.01, 2)
    # the arm env's step and the tasks' reference (uwmanip_gym._arm_env, _arm_reference), in both the single and the
    # batched env, with the ocean physics' paths
    import gymnasium as gym

    import uwmanip_gym  # noqa: F401  (registers the ids)

    for env_id in ("UWManip-Alpha5-Position-v0", "UWManip-Alpha5-Track-v0"):
        for disturbance in ("paper", "ocean"):
            env = gym.make(env_id, disturbance=disturbance)
            env.reset(seed=0)
            env.step(np.zeros(4, dtype=np.float32))
            venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", disturbance=disturbance)
            venv.reset(seed=0)
            venv.step(np.zeros((2, 4), dtype=np.float32))

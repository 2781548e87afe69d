"""The Reach Robotics Reach Alpha 5 as an :class:`~uwmanip_gym.arms.spec.ArmSpec` (docs/arms.md, "The Reach
Alpha 5", has every number with its source).

The Alpha 5 has four revolute joints and a jaw: axis E turns the whole arm about the base (yaw), axis D is the
shoulder and axis C the elbow (both pitch, parallel axes), axis B turns the forearm and the jaws about the forearm
axis (wrist roll), and axis A is the linear push rod that opens and closes the jaws. The spec models E, D, C, B;
the jaws are a fixed part of the last link (closed, as Reach's datasheet gives that link), the tip point is the
jaws' centre, and a payload held in the jaws is ``ArmSpec.payload_mass`` / ``payload_volume`` at the tip.

Numbers, by source (details, units and commits in docs/arms.md):

- [DS] Reach Robotics, "Reach Alpha MKII Kinematic and Dynamic Properties", version 7 (August 2022): the standard
  Denavit-Hartenberg table (Table 1), the inertial properties of each link (Table 2), the displaced volume and
  centre of buoyancy of each link (Table 3) and the actuator data (Table 4).
- [SDK] Reach Robotics' own URDF of the arm (reach_robotics_sdk, ROS2/reach_alpha_description): joint position
  ranges, torque limits, and the collision cylinders that give the hull.
- [PR] the "dory_alpha" dynamics profile of a real Alpha 5 in Edward Morgan's UVMS simulator
  (edxmorgan/uvms-simlab, resource/dynamics_profiles/dory_alpha.json): the joints' effective inertia, from which
  the drives' reflected rotor inertia follows, and a viscous friction reading.
- [IM] Reach Alpha Integration Manual joint speeds (30 deg/s for E, D, C; 50 deg/s for B), as quoted by the
  maintainer of the Alpha 5 ROS 2 driver (Robotic-Decision-Making-Lab/alpha, issue 44).

Frames. The base frame is the datasheet's DH frame {0}: origin on axis E at the base's joint face, z along axis E
(up: the arm stands on its base; ``inverted=True`` hangs it from a vehicle, z down). Link i's frame is the
datasheet's inertial frame {i} (i = 1..4): DH frame {i-1} turned about its z by the joint angle plus the table's
constant offset. So each joint sits at the previous row's translation and twist, Tz(d) Tx(a) Rx(alpha), followed by
its own offset Rz(theta_offset), and turns about its z axis; the datasheet's masses, centres of mass, inertias and
centres of buoyancy are used in the frames they are given in. The joint angles q are the device's own joint
positions: Reach's URDF, with the same q, puts the jaws within 0.8 mm of where the DH table does over the whole
range (its base-to-shoulder height is 47 mm to the table's 46.2 mm).

What is derived rather than read (docs/arms.md lists each):

- the URDF inertia tensors: the datasheet's products of inertia are in SolidWorks' sign convention (+integral of
  xy dm), so ixy = -Lxy etc. (checked: the datasheet's own link-frame tensors follow from its COM-frame ones by
  the parallel axis theorem only with that reading);
- joint Coulomb friction: the datasheet's input (motor-side) friction F times the gear ratio Gr, the torque it
  takes at the output just to turn the gearbox; no viscous friction is published (0);
- link 3's centre of buoyancy: the datasheet's (2, -4, 29) mm lies 29 mm along the elbow axis, outside the 40 mm
  wide part and unlike its centre of mass, so it is taken at the centre of mass;
- the hull: Reach's collision cylinders (radius 20 mm, the arm's 40 mm tubes) carried into the datasheet frames
  (link 1's starting at the base's joint face rather than half inside the base), plus one cylinder for the closed
  jaws (30 mm wide, 90 mm long, after the jaws' collision boxes); drag factors
  of finite cylinders (:func:`uwmanip_gym.model.finite_cylinder_drag_ratio`) from the length of each straight run
  of the arm.
"""

from __future__ import annotations

import math

import numpy as np

from uwmanip_gym import portable as pm

from uwmanip_gym.arms.spec import ArmSpec, Cylinder, Fluid, Joint, Link, matrix_rpy
from uwmanip_gym.model import finite_cylinder_drag_ratio

__all__ = ["BASE_MASS", "BASE_VOLUME", "alpha5"]

MM = 1e-3                           # [m] per mm
KG_MM2 = 1e-6                       # [kg m^2] per kg mm^2
LITRE = 1e-3                        # [m^3] per L

# ---- [DS] Table 1: the standard DH parameters (mm, rad); theta_c = atan(40 / 145.3), a1 = sqrt(40^2 + 145.3^2) ---
D0 = 46.2 * MM                      # base joint face to the shoulder's common normal, along axis E
A0 = 20.0 * MM                      # axis E to axis D
THETA_C = pm.atan2(40.0, 145.3)     # the upper arm's dog-leg: 40 mm across over 145.3 mm along
A1 = math.sqrt(40.0 ** 2 + 145.3 ** 2) * MM       # axis D to axis C (150.7 mm)
A2 = 20.0 * MM                      # axis C to the forearm axis (axis B)
D3 = -180.0 * MM                    # along the forearm, the elbow's common normal to the jaws' centre
# (d, a, alpha) of rows 0..2, each row's constant theta offset (rows 0..3), and row 3's d (the tip)
DH_ROWS = ((D0, A0, math.pi / 2), (0.0, A1, math.pi), (0.0, A2, -math.pi / 2))
THETA_OFFSETS = (math.pi, THETA_C - math.pi / 2, THETA_C - math.pi / 2, math.pi / 2)

# ---- [DS] Tables 2 and 3: link 0 (the fixed base tube) is not part of the moving chain -----------------------------
BASE_MASS = 0.234                   # [kg]
BASE_VOLUME = 0.157 * LITRE         # [m^3]

# links 1..4: mass [kg], COM [mm], inertia about the COM in link axes [kg mm^2] as the datasheet prints it
# (Lxx, Lyy, Lzz, Lxy, Lxz, Lyz; SolidWorks' positive products), displaced volume [L], centre of buoyancy [mm]
# (None: at the centre of mass). Link 4 is the forearm with the wrist and the closed standard jaws.
LINK_TABLE = (
    ("link1", 0.161, (7.746, 0.112, 25.038), (109.469, 122.362, 43.987, 0.808, 29.828, 0.544), 0.032, (2, -4, 31)),
    ("link2", 0.38, (73.563, -0.091, -0.734), (82.697, 847.148, 868.483, -74.836, -1.866, 0.317), 0.218,
     (76, 0, -1)),
    ("link3", 0.142, (11.188, -16.660, 0.148), (63.596, 40.651, 75.158, -21.363, -0.802, 0.337), 0.032, None),
    ("link4", 0.355, (-0.030, -1.482, -100.881), (615.921, 625.307, 62.574, 0.067, -7.916, -0.428), 0.134,
     (0, 0, -97)),
)

# ---- [DS] Table 4: actuators 0..3 (axes E, D, C, B): input friction F [N m] and gear ratio Gr --------------------
INPUT_FRICTION = (3.752 * MM, 3.752 * MM, 3.752 * MM, 0.469 * MM)
GEAR_RATIO = (1754.4, 1754.4, 1754.4, 340.4)

# ---- [PR] the "dory_alpha" dynamics profile of edxmorgan/uvms-simlab: a real Alpha 5's joint-level dynamics ---------
# Each link's inertia about its joint's axis there (the axis is y, z, y, y of that profile's DH link frames: its
# link_inertias (xx, yy, zz, ...) entries 1, 2 + 6, 1 + 12, 1 + 18) [kg m^2]; the drives' rotors reflected through
# the gearboxes dominate them (the datasheet's link alone: < 0.01 kg m^2 about its axis)
PROFILE_JOINT_INERTIA = (0.710109586, 0.104292121, 0.122363853, 0.025654846)
PROFILE_VISCOUS_FRICTION = (2.39569756, 2.23596482, 0.819671021, 0.357249665)     # [N m s/rad]; its Coulomb: 0
FRICTION_READINGS = ("datasheet", "profile", "none")

# ---- [SDK] joint ranges [rad] and torque limits [N m]; [IM] speeds [rad/s] ----------------------------------------
JOINT_NAMES = ("axis_e", "axis_d", "axis_c", "axis_b")
POSITION_LIMITS = ((0.0, 6.3), (0.0, 3.8), (0.0, 3.5), (0.0, 6.2))
TORQUE_LIMITS = (9.0, 9.0, 9.0, 9.0)
SPEED_LIMITS = tuple(math.radians(v) for v in (30.0, 30.0, 30.0, 50.0))

# ---- the hull ([SDK] collision cylinders; the jaws after [SDK]'s jaw collision boxes) -----------------------------
R_TUBE = 20.0 * MM                  # every tube and joint housing: 40 mm diameter
L_TURRET = 66.0 * MM                # link 1, on axis E, from the base's joint face up past the shoulder
L_UPPER = 145.0 * MM                # link 2's tube
L_HOUSING = 40.0 * MM               # link 2's joint housings on axes D and C
L_ELBOW = 33.0 * MM                 # link 3, from the elbow's common normal along the forearm to axis B's flange
L_FOREARM = 109.75 * MM             # link 4's tube, from axis B's flange (it ends 10 mm into the jaws' base)
JAW_MOUNT = 99.75 * MM              # axis B's flange to the jaws' mount
JAW_OFFSET = 6.9 * MM               # jaws' mount to their pivots
R_JAWS, L_JAWS = 15.0 * MM, 90.0 * MM   # the two closed jaws as one cylinder: 30 mm wide, 90 mm long
FOREARM_RUN = L_ELBOW + JAW_MOUNT + JAW_OFFSET + L_JAWS     # elbow to the jaw tips, one straight run: 229.65 mm


# ---- the hull's coefficients, as on the paper's arm (docs/model.md): potential-flow added mass, subcritical drag of a
# circular cylinder (times each cylinder's finite-length factor), skin friction
CA, CD, CF = 1.0, 1.2, 0.01


# Portable sin, cos and atan2 and plain-Python products throughout (no libm variant, no BLAS): the spec has the same
# bits on every CPU, and so have the env's episodes (tests/test_golden.py's cross-CPU test)
def _rx(t: float) -> np.ndarray:
    c, s = pm.cos(t), pm.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(t: float) -> np.ndarray:
    c, s = pm.cos(t), pm.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a b of 3 x 3 matrices, summed in a fixed order."""
    return np.array([[a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j] for j in range(3)] for i in range(3)])


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF's (roll, pitch, yaw) of a rotation (:func:`~uwmanip_gym.arms.spec.matrix_rpy`), without the -0.0 and
    1e-16 of rounding."""
    return tuple(0.0 if abs(v) < 1e-12 else v for v in matrix_rpy(R))


def _urdf_inertia(lxx, lyy, lzz, lxy, lxz, lyz) -> tuple[float, ...]:
    """(ixx, iyy, izz, ixy, ixz, iyz) [kg m^2] of a datasheet tensor [kg mm^2] with SolidWorks' positive products."""
    return tuple(KG_MM2 * v for v in (lxx, lyy, lzz, -lxy, -lxz, -lyz))


def _hull(coeffs: dict) -> tuple[tuple[Cylinder, ...], ...]:
    """Each link's cylinders in its (datasheet inertial) frame, with the drag factor of the straight run it is part
    of, taken as a finite cylinder with two free ends."""
    def factor(run: float, radius: float = R_TUBE) -> float:
        return finite_cylinder_drag_ratio(run / (2.0 * radius))

    z, y = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    tube = (pm.cos(THETA_C), -pm.sin(THETA_C), 0.0)     # link 2's tube: through the middle of D-C, at theta_c
    forearm = factor(FOREARM_RUN)
    turret = (Cylinder(R_TUBE, L_TURRET, (0.0, 0.0, 0.5 * L_TURRET), z, drag_factor=factor(L_TURRET), **coeffs),)
    upper = (Cylinder(R_TUBE, L_UPPER, (0.5 * A1, 0.0, 0.0), tube, drag_factor=factor(L_UPPER), **coeffs),
             Cylinder(R_TUBE, L_HOUSING, (0.0, 0.0, 0.0), z, drag_factor=factor(L_HOUSING), **coeffs),
             Cylinder(R_TUBE, L_HOUSING, (A1, 0.0, 0.0), z, drag_factor=factor(L_HOUSING), **coeffs))
    elbow = (Cylinder(R_TUBE, L_ELBOW, (A2, -0.5 * L_ELBOW, 0.0), y, drag_factor=forearm, **coeffs),)
    jaws_at = L_ELBOW + JAW_MOUNT + JAW_OFFSET + 0.5 * L_JAWS
    wrist = (Cylinder(R_TUBE, L_FOREARM, (0.0, 0.0, -(L_ELBOW + 0.5 * L_FOREARM)), z, drag_factor=forearm, **coeffs),
             Cylinder(R_JAWS, L_JAWS, (0.0, 0.0, -jaws_at), z, drag_factor=forearm, **coeffs))
    return turret, upper, elbow, wrist


def drive_armature() -> tuple[float, ...]:
    """Each joint's reflected rotor inertia [kg m^2]: the profile's inertia of the link about its joint axis [PR]
    less the datasheet link's own (its inertia about the axis through the joint origin, from Table 2)."""
    out = []
    for (name, mass, com, inertia, _, _), total in zip(LINK_TABLE, PROFILE_JOINT_INERTIA):
        cx, cy, _ = (MM * x for x in com)
        izz = _urdf_inertia(*inertia)[2]
        own = izz + mass * (cx * cx + cy * cy)        # about the joint's axis, its link's z (parallel axis theorem)
        if own > total:
            raise ValueError(f"{name}: the datasheet's inertia about the joint axis exceeds the profile's")
        out.append(float(total - own))
    return tuple(out)


def alpha5(payload_mass: float = 0.0, payload_volume: float = 0.0, *, friction: bool | str = True,
           drives: bool = True, inverted: bool = False, fluid: Fluid | None = None) -> ArmSpec:
    """The Reach Alpha 5 (joints E, D, C, B; closed standard jaws) as a spec.

    Args:
        payload_mass: a point mass held at the jaws' centre [kg] (the datasheet's lift capacity is 2 kg at full
            reach, docs/arms.md).
        payload_volume: its displaced volume [m^3] (buoyancy at the tip).
        friction: the joints' friction: "datasheet" (or True): Coulomb friction from the datasheet's actuator
            friction (F Gr: 6.58 N m on E, D, C, 0.16 N m on B); "profile": the viscous friction of the
            "dory_alpha" dynamics profile (2.40, 2.24, 0.82, 0.36 N m s/rad, no Coulomb friction); "none" (or
            False): frictionless joints.
        drives: give each joint its drive's reflected rotor inertia (:func:`drive_armature`: 0.710, 0.101,
            0.122, 0.0256 kg m^2 on E, D, C, B); False: the bare links (a direct-drive arm, far lighter).
        inverted: hang the arm from its base (a vehicle's underside): base z axis, axis E, pointing down.
        fluid: the water (default :class:`Fluid`: seawater, 1025 kg/m^3).
    """
    coeffs = {"added_mass_coefficient": CA, "drag_coefficient": CD, "skin_friction_coefficient": CF}
    links = tuple(
        Link(name, mass, tuple(MM * c for c in com), _urdf_inertia(*inertia), hull, volume * LITRE,
             tuple(MM * c for c in (com if cob is None else cob)))
        for (name, mass, com, inertia, volume, cob), hull in zip(LINK_TABLE, _hull(coeffs)))
    mount = _rx(math.pi) if inverted else np.eye(3)
    origins = [((0.0, 0.0, 0.0), _mul(mount, _rz(THETA_OFFSETS[0])))]
    for (d, a, alpha), offset in zip(DH_ROWS, THETA_OFFSETS[1:]):
        origins.append(((a, 0.0, d), _mul(_rx(alpha), _rz(offset))))
    reading = {True: "datasheet", False: "none"}.get(friction, friction) if isinstance(friction, (bool, str)) \
        else None
    if reading not in FRICTION_READINGS:
        raise ValueError(f"friction must be one of {list(FRICTION_READINGS)} (or True / False), got {friction!r}")
    if not isinstance(drives, bool):
        raise TypeError(f"drives must be a bool, got {drives!r}")
    coulomb = [f * gr if reading == "datasheet" else 0.0 for f, gr in zip(INPUT_FRICTION, GEAR_RATIO)]
    viscous = PROFILE_VISCOUS_FRICTION if reading == "profile" else (0.0,) * 4
    armature = drive_armature() if drives else (0.0,) * 4
    joints = tuple(
        Joint(name, xyz, _rpy(R), (0.0, 0.0, 1.0), lower, upper, velocity=speed, effort=effort,
              coulomb_friction=fc, viscous_friction=fv, armature=arm)
        for name, (xyz, R), (lower, upper), speed, effort, fc, fv, arm in zip(
            JOINT_NAMES, origins, POSITION_LIMITS, SPEED_LIMITS, TORQUE_LIMITS, coulomb, viscous, armature))
    return ArmSpec("reach_alpha5", joints, links, tip=(0.0, 0.0, D3), payload_mass=payload_mass,
                   payload_volume=payload_volume, fluid=Fluid() if fluid is None else fluid,
                   source="Reach Robotics: Reach Alpha MKII Kinematic and Dynamic Properties v7 (2022), Tables 1-4; "
                          "reach_robotics_sdk URDF (limits, hull); Reach Alpha Integration Manual speeds; the drives' "
                          "inertia from the dory_alpha profile of edxmorgan/uvms-simlab (docs/arms.md)")

"""An underwater arm as data: :class:`ArmSpec`, a serial chain of revolute joints, links and their hulls.

The conventions are URDF's, so a spec goes to and from a URDF file without loss (:mod:`uwmanip_gym.arms.urdf`):

- the base frame is the world frame, z up, gravity along -z;
- joint i sits in the frame of link i - 1 (link -1: the base) at ``origin_xyz`` turned by ``origin_rpy`` (fixed
  axes roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)); at q_i = 0 the frame of link i is that joint frame, and
  q_i turns it about ``axis`` (a unit vector in the joint frame, right-handed);
- a link's centre of mass, inertia tensor (about the centre of mass, in link axes), hull and tip are in its frame.

The hydrodynamics are those of docs/model.md for the paper's arm, per hull cylinder (docs/arms.md): added mass of
strips normal to the axis, buoyancy at the centroid of the displaced volume, Morison drag and skin friction per
strip against the water, linear damping, the skin friction of a cylinder spinning about its axis. All SI units.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields, replace

import numpy as np

from uwmanip_gym import portable as pm
from uwmanip_gym.layouts import MAX_CHAIN_CYLINDERS, MAX_CHAIN_JOINTS
from uwmanip_gym.validation import check_real, check_reals

__all__ = ["MAX_CYLINDERS", "MAX_JOINTS", "ArmSpec", "Cylinder", "Fluid", "Joint", "Link", "matrix_rpy", "rpy_matrix"]

MAX_JOINTS = MAX_CHAIN_JOINTS        # joints of a chain the compiled kernel takes (its CHAIN record's widths)
MAX_CYLINDERS = MAX_CHAIN_CYLINDERS  # hull cylinders of a whole arm the compiled kernel takes
Vec3 = tuple[float, float, float]
# the largest values of the fields that a true plant's factors scale (uwmanip_gym.arms.plant refuses the same)
MAX_LINK_MASS = 1e4                  # Link.mass [kg]
MAX_LINK_INERTIA = 1e4               # |Link.inertia| entries [kg m^2]
MAX_ADDED_MASS_COEFFICIENT = 10.0    # Cylinder.added_mass_coefficient
MAX_DRAG_COEFFICIENT = 100.0         # Cylinder.drag_coefficient
MAX_SKIN_FRICTION_COEFFICIENT = 100.0  # Cylinder.skin_friction_coefficient
MAX_LINEAR_DAMPING = 1e3             # Fluid.linear_damping [m^2/s]
MAX_PAYLOAD_MASS = 1e4               # ArmSpec.payload_mass [kg]
MAX_PAYLOAD_VOLUME = 10.0            # ArmSpec.payload_volume [m^3]
MAX_JOINT_FRICTION = 1e4             # Joint.coulomb_friction [N m], Joint.viscous_friction [N m s/rad]


def rpy_matrix(rpy) -> np.ndarray:
    """The rotation of URDF's roll-pitch-yaw (fixed axes x, y, z): Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    r, p, y = rpy
    # portable sin and cos: the same bits on every CPU (glibc's sin and cos pick an FMA variant by CPU)
    cr, sr, cp, sp, cy, sy = pm.cos(r), pm.sin(r), pm.cos(p), pm.sin(p), pm.cos(y), pm.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(R) -> Vec3:
    """The (roll, pitch, yaw) of :func:`rpy_matrix` for a rotation matrix (yaw 0 at gimbal lock)."""
    c = math.sqrt(R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0])
    pitch = pm.atan2(-R[2, 0], c)
    if c > 1e-12:
        return (pm.atan2(R[2, 1], R[2, 2]), pitch, pm.atan2(R[1, 0], R[0, 0]))
    return (pm.atan2(-R[1, 2], R[1, 1]), pitch, 0.0)


def _unit(name: str, value) -> Vec3:
    v = check_reals(name, value, 3, -1e3, 1e3)
    n = math.sqrt(sum(x * x for x in v))
    if n < 1e-9:
        raise ValueError(f"{name} must be a non-zero direction, got {value!r}")
    if abs(n - 1.0) <= 4.0 * sys.float_info.epsilon:     # a unit vector stays as given (exact round trips)
        return v
    return tuple(x / n for x in v)


def _name(owner: str, value) -> str:
    if not isinstance(value, str) or not value or any(ch.isspace() for ch in value):
        raise ValueError(f"{owner}.name must be a non-empty string without spaces, got {value!r}")
    return value


@dataclass(frozen=True)
class Cylinder:
    """One cylinder of a link's hull, with the coefficients of its strips (docs/arms.md).

    Attributes:
        radius, length: [m].
        center: the cylinder's centre in the link frame [m].
        axis: the direction of its axis in the link frame (normalised on construction).
        added_mass_coefficient: Ca, the added mass Ca rho pi r^2 per length of a strip moving normal to the axis
            (1: the potential-flow value of a circular cylinder); no added mass along the axis.
        drag_coefficient: Cd of quadratic drag normal to the axis, 0.5 rho Cd 2r |w_n| w_n per length.
        drag_factor: multiplier of Cd for the finite length (1: strip theory; see
            :func:`uwmanip_gym.model.finite_cylinder_drag_ratio`).
        skin_friction_coefficient: Cf of quadratic skin friction along the axis, 0.5 rho Cf 2 pi r |w_a| w_a per
            length, and of the spin torque pi rho Cf L r^4 |w| w of the cylinder turning about its axis.
        spin_friction: whether the spin torque acts (the paper's model has it on its column only).
    """

    radius: float
    length: float
    center: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    added_mass_coefficient: float = 1.0
    drag_coefficient: float = 1.2
    drag_factor: float = 1.0
    skin_friction_coefficient: float = 0.01
    spin_friction: bool = True

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "radius", check_real("Cylinder.radius", self.radius, 0.0, 1.0, lo_open=True))
        set_(self, "length", check_real("Cylinder.length", self.length, 0.0, 10.0, lo_open=True))
        set_(self, "center", check_reals("Cylinder.center", self.center, 3, -10.0, 10.0))
        set_(self, "axis", _unit("Cylinder.axis", self.axis))
        set_(self, "added_mass_coefficient", check_real("Cylinder.added_mass_coefficient",
                                                        self.added_mass_coefficient, 0.0, MAX_ADDED_MASS_COEFFICIENT))
        set_(self, "drag_coefficient", check_real("Cylinder.drag_coefficient", self.drag_coefficient, 0.0,
                                                  MAX_DRAG_COEFFICIENT))
        set_(self, "drag_factor", check_real("Cylinder.drag_factor", self.drag_factor, 0.0, 10.0))
        set_(self, "skin_friction_coefficient", check_real("Cylinder.skin_friction_coefficient",
                                                           self.skin_friction_coefficient, 0.0,
                                                           MAX_SKIN_FRICTION_COEFFICIENT))
        if not isinstance(self.spin_friction, (bool, np.bool_)):
            raise TypeError(f"Cylinder.spin_friction must be a bool, got {self.spin_friction!r}")

    @property
    def volume(self) -> float:
        """Displaced volume [m^3]."""
        return math.pi * self.radius ** 2 * self.length


@dataclass(frozen=True)
class Link:
    """A rigid link: its inertial and its hull, in its own frame.

    Attributes:
        name: unique in the arm.
        mass: [kg].
        com: centre of mass [m].
        inertia: (ixx, iyy, izz, ixy, ixz, iyz) about the centre of mass in link axes [kg m^2] (URDF's order);
            positive semi-definite with the triangle inequality of a real body.
        hull: the cylinders that displace water and meet drag (none: a dry link).
        volume: displaced volume [m^3]; None: the hull's.
        centroid: centre of the displaced volume [m]; None: the hull's (volume-weighted centres).
    """

    name: str
    mass: float
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    hull: tuple[Cylinder, ...] = ()
    volume: float | None = None
    centroid: Vec3 | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "name", _name("Link", self.name))
        set_(self, "mass", check_real(f"Link {self.name!r} mass", self.mass, 0.0, MAX_LINK_MASS))
        set_(self, "com", check_reals(f"Link {self.name!r} com", self.com, 3, -10.0, 10.0))
        inertia = check_reals(f"Link {self.name!r} inertia", self.inertia, 6, -MAX_LINK_INERTIA, MAX_LINK_INERTIA)
        set_(self, "inertia", inertia)
        tensor = self.inertia_tensor
        eig = np.linalg.eigvalsh(tensor)
        scale = max(1e-12, float(np.abs(eig).max()))
        if eig.min() < -1e-9 * scale:
            raise ValueError(f"Link {self.name!r} inertia {inertia} is not positive semi-definite "
                             f"(eigenvalues {eig.tolist()})")
        a, b, c = np.sort(eig)
        if c > a + b + 1e-9 * scale:
            raise ValueError(f"Link {self.name!r} inertia {inertia} breaks the triangle inequality of a real body "
                             f"(principal moments {[a, b, c]}: the largest exceeds the sum of the others)")
        hull = tuple(self.hull)
        for cyl in hull:
            if not isinstance(cyl, Cylinder):
                raise TypeError(f"Link {self.name!r} hull must hold Cylinder objects, got {cyl!r}")
        set_(self, "hull", hull)
        if self.volume is not None:
            set_(self, "volume", check_real(f"Link {self.name!r} volume", self.volume, 0.0, 10.0))
        if self.centroid is not None:
            set_(self, "centroid", check_reals(f"Link {self.name!r} centroid", self.centroid, 3, -10.0, 10.0))

    @property
    def inertia_tensor(self) -> np.ndarray:
        """The 3x3 inertia tensor about the centre of mass [kg m^2]."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    @property
    def displaced_volume(self) -> float:
        """The volume that gives the link its buoyancy [m^3]."""
        return sum(c.volume for c in self.hull) if self.volume is None else self.volume

    @property
    def buoyancy_centroid(self) -> Vec3:
        """Where the buoyancy acts [m]: the given centroid, or the hull's volume-weighted centre (the centre of mass
        for a link without hull)."""
        if self.centroid is not None:
            return self.centroid
        total = sum(c.volume for c in self.hull)
        if total == 0.0:
            return self.com
        return tuple(sum(c.volume * c.center[k] for c in self.hull) / total for k in range(3))


@dataclass(frozen=True)
class Joint:
    """A revolute joint (URDF's revolute: origin in the parent link's frame, axis in the joint frame, limits).

    Attributes:
        name: unique in the arm.
        origin_xyz, origin_rpy: the joint frame in the parent link's frame [m, rad].
        axis: the rotation axis in the joint frame (normalised on construction).
        lower, upper: position limits [rad] (lower < upper; -inf, inf for a continuous joint).
        velocity: speed limit [rad/s] (inf: none, as on the paper's arm).
        effort: torque limit [N m]: the env scales its action in [-1, 1] by it.
        coulomb_friction: Coulomb (dry) friction torque of the bearings and seals [N m]; a joint at rest sticks
            while the torque on it stays below it (docs/model.md, 12.1).
        viscous_friction: viscous friction coefficient [N m s/rad].
        armature: the inertia of the joint's drive as seen at the joint, the rotor's inertia times the gear ratio
            squared (MuJoCo's ``armature``, Pinocchio's rotor inertia x ratio^2); added to M's diagonal [kg m^2].
    """

    name: str
    origin_xyz: Vec3 = (0.0, 0.0, 0.0)
    origin_rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    lower: float = -math.pi
    upper: float = math.pi
    velocity: float = 1.0
    effort: float = 10.0
    coulomb_friction: float = 0.0
    viscous_friction: float = 0.0
    armature: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "name", _name("Joint", self.name))
        who = f"Joint {self.name!r}"
        set_(self, "origin_xyz", check_reals(f"{who} origin_xyz", self.origin_xyz, 3, -10.0, 10.0))
        set_(self, "origin_rpy", check_reals(f"{who} origin_rpy", self.origin_rpy, 3, -10.0, 10.0))
        set_(self, "axis", _unit(f"{who} axis", self.axis))
        for name in ("lower", "upper"):
            value = getattr(self, name)
            if isinstance(value, float) and math.isinf(value):
                continue
            set_(self, name, check_real(f"{who} {name}", value, -100.0, 100.0))
        if not self.lower < self.upper:
            raise ValueError(f"{who} needs lower < upper, got [{self.lower}, {self.upper}]")
        if not (isinstance(self.velocity, float) and self.velocity == math.inf):
            set_(self, "velocity", check_real(f"{who} velocity", self.velocity, 0.0, 1e3, lo_open=True))
        set_(self, "effort", check_real(f"{who} effort", self.effort, 0.0, 1e5, lo_open=True))
        set_(self, "coulomb_friction", check_real(f"{who} coulomb_friction", self.coulomb_friction, 0.0,
                                                  MAX_JOINT_FRICTION))
        set_(self, "viscous_friction", check_real(f"{who} viscous_friction", self.viscous_friction, 0.0,
                                                  MAX_JOINT_FRICTION))
        set_(self, "armature", check_real(f"{who} armature", self.armature, 0.0, 1e4))


@dataclass(frozen=True)
class Fluid:
    """The water around the arm (density 0: air, no fluid effects at all).

    Attributes:
        density: [kg/m^3].
        gravity: gravitational acceleration [m/s^2] (along -z of the base frame).
        linear_damping: linear (laminar) damping per unit length and unit density [m^2/s]: a strip meets
            density * linear_damping * w per length at relative velocity w.
    """

    density: float = 1025.0
    gravity: float = 9.81
    linear_damping: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "density", check_real("Fluid.density", self.density, 0.0, 1e5))
        object.__setattr__(self, "gravity", check_real("Fluid.gravity", self.gravity, 0.0, 100.0))
        object.__setattr__(self, "linear_damping", check_real("Fluid.linear_damping", self.linear_damping, 0.0,
                                                              MAX_LINEAR_DAMPING))


@dataclass(frozen=True)
class ArmSpec:
    """A serial arm of revolute joints: ``joints[i]`` moves ``links[i]`` relative to ``links[i - 1]`` (the base for
    i = 0). Validated on construction; frozen.

    Attributes:
        name: the arm's name (the URDF robot name).
        joints, links: as many of each, 1 to :data:`MAX_JOINTS`.
        tip: the tool point in the last link's frame [m] (the tasks' end effector).
        payload_mass: a point mass at the tip [kg] (no drag or added mass of its own).
        payload_volume: its displaced volume [m^3]: buoyancy at the tip.
        fluid: the water.
        source: where the numbers come from (docs/arms.md).
    """

    name: str
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    tip: Vec3 = (0.0, 0.0, 0.0)
    payload_mass: float = 0.0
    payload_volume: float = 0.0
    fluid: Fluid = field(default_factory=Fluid)
    source: str = ""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "name", _name("ArmSpec", self.name))
        joints, links = tuple(self.joints), tuple(self.links)
        if not 1 <= len(joints) <= MAX_JOINTS:
            raise ValueError(f"ArmSpec {self.name!r} must have 1 to {MAX_JOINTS} joints, got {len(joints)}")
        if len(links) != len(joints):
            raise ValueError(f"ArmSpec {self.name!r} needs one link per joint, got {len(joints)} joints and "
                             f"{len(links)} links")
        for j in joints:
            if not isinstance(j, Joint):
                raise TypeError(f"ArmSpec joints must be Joint objects, got {j!r}")
        for link in links:
            if not isinstance(link, Link):
                raise TypeError(f"ArmSpec links must be Link objects, got {link!r}")
        for kind, items in (("joint", joints), ("link", links)):
            names = [x.name for x in items]
            if len(set(names)) != len(names):
                raise ValueError(f"ArmSpec {self.name!r} has repeated {kind} names: {names}")
        n_cyl = sum(len(link.hull) for link in links)
        if n_cyl > MAX_CYLINDERS:
            raise ValueError(f"ArmSpec {self.name!r} has {n_cyl} hull cylinders; the kernel takes at most "
                             f"{MAX_CYLINDERS}")
        set_(self, "joints", joints)
        set_(self, "links", links)
        set_(self, "tip", check_reals("ArmSpec.tip", self.tip, 3, -10.0, 10.0))
        set_(self, "payload_mass", check_real("ArmSpec.payload_mass", self.payload_mass, 0.0, MAX_PAYLOAD_MASS))
        set_(self, "payload_volume", check_real("ArmSpec.payload_volume", self.payload_volume, 0.0,
                                                MAX_PAYLOAD_VOLUME))
        if not isinstance(self.fluid, Fluid):
            raise TypeError(f"ArmSpec.fluid must be a Fluid, got {self.fluid!r}")
        if not isinstance(self.source, str):
            raise TypeError(f"ArmSpec.source must be a string, got {self.source!r}")

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def torque_limits(self) -> tuple[float, ...]:
        """Each joint's effort limit [N m]."""
        return tuple(j.effort for j in self.joints)

    @property
    def speed_limits(self) -> tuple[float, ...]:
        """Each joint's speed limit [rad/s]."""
        return tuple(j.velocity for j in self.joints)

    @property
    def position_limits(self) -> tuple[tuple[float, float], ...]:
        """Each joint's (lower, upper) [rad]."""
        return tuple((j.lower, j.upper) for j in self.joints)

    @property
    def has_friction(self) -> bool:
        return any(j.coulomb_friction or j.viscous_friction for j in self.joints)

    def in_air(self) -> ArmSpec:
        """The same arm with no fluid: no added mass, buoyancy, drag or damping (fluid density 0)."""
        return replace(self, fluid=replace(self.fluid, density=0.0))

    def with_changes(self, **changes) -> ArmSpec:
        """A copy with top-level fields changed (``payload_mass=0.5``), validated again."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"ArmSpec has no fields {sorted(unknown)}")
        return replace(self, **changes)

    def to_urdf(self) -> str:
        """The arm as a URDF document (:func:`uwmanip_gym.arms.urdf.to_urdf`)."""
        from uwmanip_gym.arms.urdf import to_urdf
        return to_urdf(self)

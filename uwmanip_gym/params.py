"""Physical parameters of the underwater arm.

All parameters are in SI units. The geometry defaults are the paper's (Table I); the paper gives no masses,
so the links are uniform solid cylinders whose radii and mean density are chosen to give the masses of a
small electric underwater arm (see docs/model.md, "Parameters").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from uwmanip_gym.validation import check_real, check_reals

__all__ = ["ArmParams"]


# Admissible ranges (SI units): generous for any arm, and narrow enough that no coefficient of the model
# overflows. A field not listed here has none (all are listed).
BOUNDS: dict[str, tuple[float, float, bool]] = {      # name: (low, high, low excluded)
    "lengths": (0.0, 10.0, True),
    "radii": (0.0, 1.0, True),
    "density": (0.0, 1e5, True),
    "payload_mass": (0.0, 1e4, False),
    "fluid_density": (0.0, 1e5, False),
    "gravity": (0.0, 100.0, False),
    "added_mass_coefficient": (0.0, 10.0, False),
    "drag_coefficient": (0.0, 100.0, False),
    "skin_friction_coefficient": (0.0, 100.0, False),
    "linear_damping": (0.0, 1e3, False),
    "torque_limits": (0.0, 1e5, True),
    "coulomb_friction": (0.0, 1e4, False),
    "viscous_friction": (0.0, 1e4, False),
    "payload_volume": (0.0, 10.0, False),
    "drag_factors": (0.0, 10.0, False),
}
TRIPLES = ("lengths", "radii", "torque_limits", "coulomb_friction", "viscous_friction")
PAIRS = ("drag_factors",)


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the 3-DOF underwater arm (SI units).

    Link 1 is the vertical column (joint 1, yaw), links 2 and 3 the two pitch links. Every link is a uniform solid
    cylinder of the given length and radius; the payload is a point mass at the tip whose volume gives it buoyancy
    (no added mass or drag of its own). The defaults are the paper's arm; the fields after ``torque_limits`` are
    off by default (docs/model.md, section 12).

    Attributes:
        lengths: (d1, L2, L3) [m]: column height and the two link lengths (Table I of the paper).
        radii: (r1, r2, r3) [m]: cylinder radii.
        density: mean density of the link material [kg/m^3] (aluminium housing with electronics and oil).
        payload_mass: point mass at the tip [kg].
        fluid_density: density of the surrounding fluid [kg/m^3]; 0 gives the arm in air with no fluid effects.
        gravity: gravitational acceleration [m/s^2].
        added_mass_coefficient: transverse added-mass coefficient Ca of a strip (1 for a circular cylinder).
        drag_coefficient: quadratic normal drag coefficient Cd of a strip (subcritical cylinder).
        skin_friction_coefficient: quadratic tangential (skin friction) coefficient Cf along each link and on the
            rotating column.
        linear_damping: linear (low-speed, laminar) damping per unit length and unit fluid density [m^2/s]: the
            force per unit length is fluid_density * linear_damping * v_rel.
        torque_limits: actuator torque limits of the three joints [N m]; the action in [-1, 1] is scaled by them.
        coulomb_friction: Coulomb (dry) friction torque of each joint's bearings and seals [N m]; it also holds a
            joint at rest while the net torque on it stays below this level (stiction at the Coulomb level).
        viscous_friction: viscous friction coefficient of each joint [N m s/rad].
        payload_volume: displaced volume of the payload [m^3]: its buoyancy fluid_density * gravity * volume acts
            upwards at the tip.
        drag_factors: multipliers of drag_coefficient on links 2 and 3 (1: infinitely long cylinders, the
            strip-theory value; finite-length cylinders with a free end have less drag, see
            :func:`uwmanip_gym.model.finite_length_drag_factors`).

    Every field is a real number (numpy scalars accepted, bools not: TypeError) within its range in
    :data:`BOUNDS` (ValueError outside it).
    """

    lengths: tuple[float, float, float] = (0.5, 0.4, 0.3)
    radii: tuple[float, float, float] = (0.05, 0.035, 0.03)
    density: float = 2000.0
    payload_mass: float = 0.0
    fluid_density: float = 1025.0
    gravity: float = 9.81
    added_mass_coefficient: float = 1.0
    drag_coefficient: float = 1.2
    skin_friction_coefficient: float = 0.01
    linear_damping: float = 1e-3
    torque_limits: tuple[float, float, float] = (20.0, 40.0, 10.0)
    coulomb_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    viscous_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload_volume: float = 0.0
    drag_factors: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            lo, hi, lo_open = BOUNDS[f.name]
            name = f"ArmParams.{f.name}"
            value = getattr(self, f.name)
            if f.name in TRIPLES:
                checked = check_reals(name, value, 3, lo, hi, lo_open=lo_open)
            elif f.name in PAIRS:
                checked = check_reals(name, value, 2, lo, hi, lo_open=lo_open)
            else:
                checked = check_real(name, value, lo, hi, lo_open=lo_open)
            object.__setattr__(self, f.name, checked)

    @property
    def volumes(self) -> tuple[float, float, float]:
        """Displaced volume of each link [m^3]."""
        return tuple(math.pi * r * r * L for r, L in zip(self.radii, self.lengths))

    @property
    def masses(self) -> tuple[float, float, float]:
        """Mass of each link in air [kg]."""
        return tuple(self.density * v for v in self.volumes)

    @property
    def has_friction(self) -> bool:
        """Whether any joint has Coulomb or viscous friction."""
        return any(self.coulomb_friction) or any(self.viscous_friction)

    @property
    def reach(self) -> float:
        """Largest distance of the tip from the shoulder (joint 2) [m]."""
        return self.lengths[1] + self.lengths[2]

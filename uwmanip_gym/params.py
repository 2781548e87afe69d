"""Physical parameters of the underwater arm.

All parameters are in SI units. The geometry defaults are the paper's (Table I); the paper gives no masses,
so the links are uniform solid cylinders whose radii and mean density are chosen to give the masses of a
small electric underwater arm (see docs/model.md, "Parameters").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["ArmParams"]


def _as_triple(name: str, value) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"ArmParams.{name} must have 3 entries (column, link 2, link 3), got shape {arr.shape}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the 3-DOF underwater arm (SI units).

    Link 1 is the vertical column (joint 1, yaw), links 2 and 3 the two pitch links. Every link is a uniform solid
    cylinder of the given length and radius; the payload is a point mass at the tip (no volume, so no buoyancy,
    added mass or drag of its own).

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

    def __post_init__(self) -> None:
        for name in ("lengths", "radii", "torque_limits"):
            object.__setattr__(self, name, _as_triple(name, getattr(self, name)))
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"ArmParams.{f.name} must be finite numbers, got {value!r}")
        if min(self.lengths) <= 0 or min(self.radii) <= 0:
            raise ValueError(f"ArmParams lengths and radii must be positive, got {self.lengths}, {self.radii}")
        if self.density <= 0:
            raise ValueError(f"ArmParams.density must be positive, got {self.density}")
        if min(self.torque_limits) <= 0:
            raise ValueError(f"ArmParams.torque_limits must be positive, got {self.torque_limits}")
        for name in ("payload_mass", "fluid_density", "gravity", "added_mass_coefficient", "drag_coefficient",
                     "skin_friction_coefficient", "linear_damping"):
            if getattr(self, name) < 0:
                raise ValueError(f"ArmParams.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def volumes(self) -> tuple[float, float, float]:
        """Displaced volume of each link [m^3]."""
        return tuple(math.pi * r * r * L for r, L in zip(self.radii, self.lengths))

    @property
    def masses(self) -> tuple[float, float, float]:
        """Mass of each link in air [kg]."""
        return tuple(self.density * v for v in self.volumes)

    @property
    def reach(self) -> float:
        """Largest distance of the tip from the shoulder (joint 2) [m]."""
        return self.lengths[1] + self.lengths[2]

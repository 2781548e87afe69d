"""An :class:`~uwmanip_gym.arms.spec.ArmSpec` as a MuJoCo model (MJCF), written with the standard library's ElementTree.

    xml = to_mjcf(spec)                            # water: MuJoCo's ellipsoid fluid model, buoyancy by gravcomp
    xml = to_mjcf(spec, fluid=False)               # air: density 0, viscosity 0 (the arm of spec.in_air())
    model = mujoco.MjModel.from_xml_string(xml)    # (benchmarks/mujoco_agreement.py; this module needs no mujoco)

The document:

- ``<compiler angle="radian" inertiafromgeom="false">``: angles in radians, and the geoms give no mass or inertia
  (each geom also says ``mass="0"``), so every body's inertia is its ``<inertial>``: MuJoCo's ``body_mass`` is the
  spec's link mass exactly (tests/test_arms_mujoco.py);
- ``<option timestep integrator gravity="0 0 -g" density viscosity>``;
- per link, nested as the chain, a ``<body name=link.name pos=origin_xyz quat=origin_rpy>`` (the quaternion of
  URDF's fixed-axis roll-pitch-yaw, Rz Ry Rx) holding

  - a ``<joint type="hinge" axis range limited damping frictionloss armature actuatorfrcrange actuatorfrclimited>``
    (damping: the viscous friction, frictionloss: the Coulomb friction, armature: the drive's reflected rotor
    inertia, ``Joint.armature``; a one-sided limit writes its open side as +-:data:`MJCF_INFINITY`, MuJoCo has no
    infinite range),
  - an ``<inertial pos=com mass fullinertia>`` (the last link's holds the payload too: its point mass at the tip
    merged by the parallel axis theorem),
  - per hull cylinder a ``<geom type="cylinder" size="radius half_length" pos=centre quat>`` (the quaternion turns z
    onto the cylinder's axis) with ``contype="0" conaffinity="0"`` (no contacts) and ``mass="0"``; in water also
    ``fluidshape="ellipsoid" fluidcoef=...`` (:func:`fluid_coefficients`),
  - in water, the link's buoyancy (below);

- a ``<site name="tip">`` at the tool point in the last link;
- per joint a ``<motor joint gear=effort ctrlrange="-1 1" ctrllimited="true">``: ``ctrl`` is the env's action in
  [-1, 1], the torque ``effort * ctrl``.

What maps one to one:

The rigid-body arm: the frames, joint axes, masses, centres of mass and inertia tensors (MuJoCo diagonalises
``fullinertia`` into principal axes, exact to rounding), the payload, gravity, the torque limits and the action's
scale. So in air MuJoCo's mass matrix and bias force (``qfrc_bias`` = C qd + G) are :class:`SerialArmModel`'s to
rounding (measured: 2e-15 relative), and MuJoCo's ``RK4`` integrator is the same classical Runge-Kutta scheme as
``SerialArmModel.step(x, tau, dt=h, nsub=1)``: trajectories agree to rounding (below 1e-12 rad over a second),
far below either's own truncation error (benchmarks/mujoco_agreement.py).
Viscous joint friction is MuJoCo's joint ``damping`` exactly (explicit in ``RK4``; MuJoCo's ``Euler`` integrates it
implicitly).

What differs:

- **Coulomb friction**: ``frictionloss`` is a soft constraint of MuJoCo's solver (regularised by ``solreffriction``,
  solved per RK4 stage), not the env's exact stick-slip law (docs/model.md 12.1): a joint at rest creeps under a
  torque below its friction (the Alpha 5's axis D, 6.58 N m of friction, held at rest against 3 N m beyond its
  weight: 0.39 rad in 1 s in MuJoCo, none in the kernel); they agree only in sliding.
- **Limits**: MuJoCo's ``range`` is a soft contact-like constraint; the kernel has none (the env handles limits).
  MuJoCo has no joint speed limit (``Joint.velocity`` is not written).
- **Buoyancy**: MuJoCo's fluid models have no buoyancy at all (``density`` only enters the velocity-dependent
  forces of ``mj_fluid``; the geoms' volumes displace nothing: at rest ``qfrc_fluid`` is 0, checked on MuJoCo
  4.2). The buoyancy is written with ``gravcomp``, MuJoCo's upward force of ``gravcomp * body mass * g`` at a
  body's centre of mass, with the *spec's* displaced volume and centroid (``Link.displaced_volume``,
  ``Link.buoyancy_centroid``, plus the payload's volume at the tip on the last link), so MuJoCo's weight minus
  buoyancy is the kernel's G(q) to rounding. When the centroid is the link's centre of mass, the link body gets
  ``gravcomp = rho V / m``; otherwise a welded child body ``<link>_buoyancy`` at the centroid, of mass
  :data:`BUOYANCY_MASS` (1e-16 kg: it changes the mass matrix by ~1e-17 relative, and being below MuJoCo's
  mjMINVAL it gets no fluid forces), carries ``gravcomp = rho V / BUOYANCY_MASS``. The hull cylinders' own volume
  is not used: for the Reach Alpha 5 the datasheet's volumes (0.416 L, 4.183 N of buoyancy) are 68 % of its hull
  cylinders' (0.609 L), and MuJoCo's ellipsoids inscribed in them hold 2/3 of that (0.406 L, used only for its
  added mass and Magnus force; tests/test_arms_mujoco.py measures these).
- **Added mass**: ours is in the mass matrix (strips normal to each cylinder, Ca rho pi r^2 per length, none along
  the axis: docs/arms.md), so M(q) includes it and the Kirchhoff terms follow from it. MuJoCo's ellipsoid model
  takes the potential-flow added mass of the ellipsoid with the geom's semi-axes (r, r, L/2) (Tuckerman's
  coefficients: transverse ~0.5-0.9 rho V_ellipsoid for these aspect ratios), but only its velocity terms
  ``(m_A v) x w`` and the Munk moment ``(m_A v) x v + (I_A w) x w``: the acceleration term ``-m_A dv/dt`` is left
  out (MuJoCo's ``mj_addedMassForces`` is called without accelerations), so MuJoCo's mass matrix in water is the
  rigid one. Ours adds 24-78 % to the diagonal of the Alpha 5's M on axes E, D, C (none on B, whose cylinders lie
  on its axis), 21-51 % on the paper's arm. No MJCF attribute adds an anisotropic added mass to M.
- **Drag**: ours is strip theory, four Gauss strips per cylinder, each with the cross-flow drag
  0.5 rho Cd f 2r |w_n| w_n of the velocity normal to the axis at the strip, skin friction along it and linear
  damping. MuJoCo's lumps each geom: the quadratic drag of the velocity of the geom's centre on the ellipsoid's
  projected area, and a separate angular drag. With :func:`fluid_coefficients` the two agree for a cylinder
  translating normal to its axis and for one turning about a transverse axis through its centre; they differ
  for combined motion, since |v + w x s| (v + w x s) integrated along the cylinder is not the sum of the two:
  a link turning about a joint at its end meets 5/8 of strip theory's drag torque in MuJoCo (splitting a cylinder
  into many geoms would approach strip theory; one geom per cylinder is written). MuJoCo's drag is along the
  velocity, ours normal to the axis (cross-flow principle), so at an angle alpha to the axis MuJoCo's drag scales
  as sin(alpha), ours as sin^3(alpha) along the velocity plus a sin^2(alpha) cos(alpha) side force; moving along
  its axis a MuJoCo cylinder meets the pressure drag of its blunt ends, ours only skin friction.
- **Lift**: Kutta lift and Magnus force are off (``C_K = C_M = 0``): the kernel's ``step`` has neither.
- **Linear damping**: ours is rho * linear_damping per length, on translation and rotation of every strip;
  MuJoCo's is Stokes' law for the sphere of the mean semi-axis, 6 pi r_D beta v and 8 pi r_D^3 beta w, with one
  global viscosity beta: :func:`viscosity` fits beta to the translational damping of the hull (least squares
  over the cylinders; 0.17 Pa s for the Alpha 5, 0.24 for the paper's arm: our linear damping is ~200 times
  water's viscous drag). The torque is isotropic, so a slender geom spinning about its own axis is damped far
  more than by our strips, which do not move there: the Alpha 5's wrist (axis B) turning alone at 1 rad/s meets
  2.1e-4 N m in MuJoCo, 7e-7 N m in the kernel, against a rigid inertia of 6e-5 kg m^2 about it.
- **Spin friction**: the cylinders on the first joint's axis (a column or turret turning about its own axis) have
  no strips in the kernel, only the spin skin friction pi rho Cf L r^4 |w| w: their angular coefficient is
  chosen to give exactly that; for the other cylinders, one angular coefficient cannot match both the transverse
  rotation and the spin (MuJoCo's quadratic spin drag of a slender geom is 6-10 times ours; tiny at these
  radii).
- **Current**: a steady current is MuJoCo's ``opt.wind`` (it is subtracted from each geom's velocity), not
  written here (the document is of still water).
- A link without hull meets no water in the kernel, but MuJoCo would give it the body-level inertia-box fluid
  model: in water it gets a null fluid geom (radius :data:`NULL_GEOM_RADIUS`, all coefficients 0) that turns that
  model off for its body.

MuJoCo refuses a moving body whose mass or any principal moment of inertia is below 1e-15 (mjMINVAL): such a link
(a massless wrist frame, a point mass) is refused here with a ValueError, as MuJoCo would.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from uwmanip_gym.arms.spec import ArmSpec, Cylinder, Link
from uwmanip_gym.validation import check_flag, check_real

__all__ = ["BUOYANCY_MASS", "INTEGRATORS", "MJCF_INFINITY", "MJMINVAL", "NULL_GEOM_RADIUS", "fluid_coefficients",
           "to_mjcf", "viscosity"]

INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")     # MuJoCo's <option integrator>
MJMINVAL = 1e-15                 # MuJoCo's mjMINVAL: the least mass and principal moment of a moving body
BUOYANCY_MASS = 1e-16            # [kg] of a buoyancy body: below mjMINVAL, so MuJoCo's fluid model skips it
MJCF_INFINITY = 1e10             # [rad] written for the open side of a one-sided joint limit
NULL_GEOM_RADIUS = 1e-6          # [m] of the fluid geom that keeps a dry link out of MuJoCo's inertia-box model
_SAME_POINT = 1e-12              # [m] a centroid this close to the centre of mass is at it


# ---- numbers and rotations ------------------------------------------------------------------------------------
def _num(x: float) -> str:
    return repr(float(x))


def _nums(values) -> str:
    return " ".join(_num(v) for v in values)


def _qmul(a, b) -> tuple[float, float, float, float]:
    """The Hamilton product a b of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _rpy_quat(rpy) -> tuple[float, float, float, float]:
    """MuJoCo's quaternion (w, x, y, z) of URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * float(v) for v in rpy)
    qx = (math.cos(r), math.sin(r), 0.0, 0.0)
    qy = (math.cos(p), 0.0, math.sin(p), 0.0)
    qz = (math.cos(y), 0.0, 0.0, math.sin(y))
    return _qmul(qz, _qmul(qy, qx))


def _axis_quat(axis) -> tuple[float, float, float, float]:
    """The quaternion of the shortest rotation that takes z onto the unit vector ``axis``: (1 + z.e, z x e),
    normalised (a half turn about x when e is -z)."""
    ex, ey, ez = (float(v) for v in axis)
    w = 1.0 + ez
    if w < 1e-12:
        return (0.0, 1.0, 0.0, 0.0)
    n = math.sqrt(w * w + ex * ex + ey * ey)
    return (w / n, -ey / n, ex / n, 0.0)


def _is_identity(q) -> bool:
    return q[0] == 1.0 and q[1] == 0.0 and q[2] == 0.0 and q[3] == 0.0


def _parallel(mass: float, d) -> np.ndarray:
    """mass (|d|^2 1 - d d^T): the inertia of a point mass at d about the origin."""
    d = np.asarray(d, dtype=float)
    return mass * (float(d @ d) * np.eye(3) - np.outer(d, d))


def _on_axis(cyl: Cylinder, axis) -> bool:
    """As the kernel (uwmanip_gym.arms.model._on_axis): a cylinder along the first joint's axis through its
    origin, whose strips the kernel leaves out."""
    e, c, a = np.asarray(cyl.axis), np.asarray(cyl.center), np.asarray(axis)
    return bool(np.linalg.norm(np.cross(e, a)) < 1e-12 and np.linalg.norm(np.cross(c, a)) < 1e-12)


# ---- the fluid parameters ------------------------------------------------------------------------------------
def fluid_coefficients(cyl: Cylinder, strips: bool = True) -> tuple[float, float, float, float, float]:
    """MuJoCo's ``fluidcoef`` (blunt drag, slender drag, angular drag, Kutta lift, Magnus lift) of a hull cylinder,
    chosen so that its ellipsoid (semi-axes r, r, h = L/2) meets the drag of our strips in two motions:

    - translation normal to the axis: ours 0.5 rho Cd f (2r)(2h) |v| v, MuJoCo's rho C_blunt (pi r h) |v| v
      (the ellipsoid's projected area; its largest, so the slender term adds nothing): C_blunt = 2 Cd f / pi;
    - rotation about a transverse axis through the centre: ours int_{-h}^{h} 0.5 rho Cd f 2r |w s| w s s ds =
      rho Cd f r h^4 / 2 |w| w, MuJoCo's rho C_angular (8 pi / 15) r max(r, h)^4 |w| w:
      C_angular = 15 Cd f h^4 / (16 pi max(r, h)^4) (15 Cd f / (16 pi) for a cylinder longer than wide);
    - C_slender = 0: it would add to the blunt ends' pressure drag along the axis and to the spin about it, both of
      which MuJoCo already overstates against our skin friction;
    - no Kutta or Magnus lift (the kernel's ``step`` has none): 0, 0.

    A cylinder without strips (``strips=False``: on the first joint's axis, where the kernel keeps only the spin
    friction pi rho Cf L r^4 |w| w) gets (0, 0, 15 Cf / 4, 0, 0): MuJoCo's spin drag rho C_angular (8 pi / 15) h r^4
    |w| w is then ours exactly (0 without ``spin_friction``). (f: ``drag_factor``, Cd, Cf the cylinder's.)
    """
    r, h = cyl.radius, 0.5 * cyl.length
    if not strips:
        return (0.0, 0.0, 3.75 * cyl.skin_friction_coefficient if cyl.spin_friction else 0.0, 0.0, 0.0)
    cdf = cyl.drag_coefficient * cyl.drag_factor
    return (2.0 * cdf / math.pi, 0.0, 15.0 * cdf * h ** 4 / (16.0 * math.pi * max(r, h) ** 4), 0.0, 0.0)


def _hull_strips(spec: ArmSpec):
    """(link index, cylinder, whether the kernel gives it strips) of every hull cylinder."""
    for i, (joint, link) in enumerate(zip(spec.joints, spec.links)):
        for cyl in link.hull:
            yield i, cyl, not (i == 0 and _on_axis(cyl, joint.axis))


def viscosity(spec: ArmSpec) -> float:
    """MuJoCo's ``viscosity`` beta [Pa s] that fits the hull's linear damping: ours rho * linear_damping * L on a
    cylinder translating (any direction), MuJoCo's Stokes drag 6 pi r_D beta with r_D = (2r + h) / 3 the mean
    semi-axis; least squares over the cylinders with strips (0 without water)."""
    rho, ld = spec.fluid.density, spec.fluid.linear_damping
    num = den = 0.0
    for _, cyl, strips in _hull_strips(spec):
        if strips:
            a = 2.0 * math.pi * (2.0 * cyl.radius + 0.5 * cyl.length)
            num += a * rho * ld * cyl.length
            den += a * a
    return num / den if den > 0.0 else 0.0


# ---- the document ----------------------------------------------------------------------------------------------
def _inertial(spec: ArmSpec, i: int) -> tuple[float, np.ndarray, np.ndarray, float, np.ndarray]:
    """Link i's (mass, centre of mass, inertia about it, displaced volume, centroid), the payload merged into the
    last link (as the kernel's chain_coefficients)."""
    link: Link = spec.links[i]
    mass, com, inertia = link.mass, np.array(link.com, dtype=float), link.inertia_tensor
    volume, cob = link.displaced_volume, np.array(link.buoyancy_centroid, dtype=float)
    if i == spec.n_joints - 1 and (spec.payload_mass or spec.payload_volume):
        mp, vp, tip = spec.payload_mass, spec.payload_volume, np.array(spec.tip, dtype=float)
        if mass + mp > 0.0:
            merged = (mass * com + mp * tip) / (mass + mp)
            inertia = inertia + _parallel(mass, com - merged) + _parallel(mp, tip - merged)
            com = merged
        if volume + vp > 0.0:
            cob = (volume * cob + vp * tip) / (volume + vp)
        mass, volume = mass + mp, volume + vp
    return mass, com, inertia, volume, cob


def _check_moving_body(name: str, mass: float, inertia: np.ndarray) -> None:
    principal = np.linalg.eigvalsh(inertia)
    if mass < MJMINVAL or principal.min() < MJMINVAL:
        raise ValueError(f"MuJoCo refuses a moving body with a mass or a principal moment of inertia below "
                         f"{MJMINVAL:g} (mjMINVAL): link {name!r} has mass {mass!r} and principal moments "
                         f"{principal.tolist()}")


def _fresh(name: str, taken: set[str]) -> str:
    candidate, k = name, 0
    while candidate in taken:
        k += 1
        candidate = f"{name}_{k}"
    taken.add(candidate)
    return candidate


def _limit(value: float) -> float:
    return math.copysign(MJCF_INFINITY, value) if math.isinf(value) else value


def to_mjcf(spec: ArmSpec, *, fluid: bool = True, timestep: float = 0.0025, integrator: str = "RK4") -> str:
    """The arm as an MJCF document (module docstring).

    Args:
        spec: the arm.
        fluid: True: the spec's water (MuJoCo's ellipsoid fluid model on every hull cylinder, buoyancy by
            ``gravcomp``); False: in air (density 0, viscosity 0, no buoyancy), the arm of ``spec.in_air()``.
        timestep: MuJoCo's ``opt.timestep`` [s].
        integrator: MuJoCo's ``opt.integrator``, one of :data:`INTEGRATORS` (``RK4``: the kernel's scheme).

    Raises:
        ValueError: for a link MuJoCo would refuse (mass or a principal moment of inertia below 1e-15), or bad
            options.
    """
    if not isinstance(spec, ArmSpec):
        raise TypeError(f"to_mjcf takes an ArmSpec, got {spec!r}")
    fluid = check_flag("fluid", fluid)
    timestep = check_real("timestep", timestep, 0.0, 1.0, lo_open=True)
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    rho = spec.fluid.density if fluid else 0.0
    g = spec.fluid.gravity

    root = ET.Element("mujoco", model=spec.name)
    root.append(ET.Comment(f" generated by uwmanip_gym.arms.mjcf.to_mjcf (fluid={fluid}) from ArmSpec "
                           f"{spec.name!r}; see that module's docstring for what maps and what differs "))
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false")
    ET.SubElement(root, "option", timestep=_num(timestep), integrator=integrator, gravity=_nums((0.0, 0.0, -g)),
                  density=_num(rho), viscosity=_num(viscosity(spec) if rho > 0.0 else 0.0))
    world = ET.SubElement(root, "worldbody")
    body_names = {link.name for link in spec.links}
    strips = {id(cyl): s for _, cyl, s in _hull_strips(spec)}

    parent = world
    for i, (joint, link) in enumerate(zip(spec.joints, spec.links)):
        body = ET.SubElement(parent, "body", name=link.name, pos=_nums(joint.origin_xyz))
        quat = _rpy_quat(joint.origin_rpy)
        if not _is_identity(quat):
            body.set("quat", _nums(quat))
        limited = not (math.isinf(joint.lower) and math.isinf(joint.upper))
        ET.SubElement(body, "joint", name=joint.name, type="hinge", pos="0 0 0", axis=_nums(joint.axis),
                      limited="true" if limited else "false",
                      range=_nums((_limit(joint.lower), _limit(joint.upper))) if limited else "0 0",
                      damping=_num(joint.viscous_friction), frictionloss=_num(joint.coulomb_friction),
                      armature=_num(joint.armature), actuatorfrclimited="true", actuatorfrcrange=_nums((-joint.effort, joint.effort)))
        mass, com, inertia, volume, cob = _inertial(spec, i)
        _check_moving_body(link.name, mass, inertia)
        ET.SubElement(body, "inertial", pos=_nums(com), mass=_num(mass),
                      fullinertia=_nums((inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                                         inertia[1, 2])))
        for k, cyl in enumerate(link.hull):
            geom = ET.SubElement(body, "geom", name=f"{link.name}_hull{k}", type="cylinder",
                                 size=_nums((cyl.radius, 0.5 * cyl.length)), pos=_nums(cyl.center))
            quat = _axis_quat(cyl.axis)
            if not _is_identity(quat):
                geom.set("quat", _nums(quat))
            geom.set("mass", "0")
            geom.set("contype", "0")
            geom.set("conaffinity", "0")
            if fluid:
                geom.set("fluidshape", "ellipsoid")
                geom.set("fluidcoef", _nums(fluid_coefficients(cyl, strips[id(cyl)])))
        if fluid and not link.hull and rho > 0.0:
            ET.SubElement(body, "geom", name=f"{link.name}_nofluid", type="sphere", size=_num(NULL_GEOM_RADIUS),
                          mass="0", contype="0", conaffinity="0", group="5", fluidshape="ellipsoid",
                          fluidcoef="0 0 0 0 0")
        if rho > 0.0 and volume > 0.0 and g > 0.0:
            if float(np.linalg.norm(cob - com)) <= _SAME_POINT:
                body.set("gravcomp", _num(rho * volume / mass))
            else:
                float_ = ET.SubElement(body, "body", name=_fresh(f"{link.name}_buoyancy", body_names),
                                       pos=_nums(cob), gravcomp=_num(rho * volume / BUOYANCY_MASS))
                ET.SubElement(float_, "inertial", pos="0 0 0", mass=_num(BUOYANCY_MASS), diaginertia="0 0 0")
        if i == spec.n_joints - 1:
            ET.SubElement(body, "site", name="tip", pos=_nums(spec.tip), size="0.005")
        parent = body

    actuators = ET.SubElement(root, "actuator")
    for joint in spec.joints:
        ET.SubElement(actuators, "motor", name=joint.name, joint=joint.name, gear=_num(joint.effort),
                      ctrllimited="true", ctrlrange="-1 1")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"

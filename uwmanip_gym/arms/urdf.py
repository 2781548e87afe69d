"""An :class:`~uwmanip_gym.arms.spec.ArmSpec` to and from URDF, with the standard library's ElementTree.

    xml = to_urdf(spec)                     # a URDF document (str) for Pinocchio, urdfdom/ROS, MuJoCo (*)
    spec == from_urdf(xml)                  # exactly: every float is written with repr
    arm = from_urdf("ur5.urdf", tip_link="tool0", fluid=Fluid(), radii={"forearm_link": 0.04})

The document :func:`to_urdf` writes
------------------------------------
- ``<robot name=spec.name>`` holding a ``base_link`` (no inertial; its frame is the spec's base frame), then per
  joint i the ``<joint>`` (``revolute``, or ``continuous`` when both position limits are infinite) with ``<origin>``,
  ``<axis>``, ``<limit [lower upper] effort velocity>`` and ``<dynamics friction=coulomb damping=viscous>``, and
  the ``<link>`` it moves: an ``<inertial>`` (origin at the centre of mass, no rotation, mass, inertia) and, per
  hull cylinder, a ``<visual>`` and a ``<collision>`` with ``<origin xyz=centre rpy>`` (the rpy turns the z axis
  onto the cylinder's axis: roll 0) and ``<cylinder radius length>``;
- a ``tool`` link on a ``fixed`` joint at the tip. When the spec has a payload, the tool link's ``<inertial>`` is
  the payload's point mass, so a URDF consumer (Pinocchio, a simulator) sees the arm's real rigid-body dynamics;
- link and joint names that would clash with ``base_link``, ``tool`` or ``tool_joint`` get a suffix ``_1``, ...

(*) MuJoCo's URDF import refuses a moving link of zero mass, which a spec allows.

URDF has no infinity (urdfdom, and so Pinocchio, rejects ``inf``): an infinite limit or speed is written as
:data:`URDF_INFINITY` (``1e+308``), and any limit or speed of magnitude >= 1e300 reads back as infinite.

The extension (namespace :data:`NAMESPACE`, prefix ``uwmanip``)
---------------------------------------------------------------
What URDF has no element for goes in namespaced elements, which URDF parsers skip (urdfdom looks only for the
children it knows, by name; Pinocchio reads the file as any other):

- ``<uwmanip:arm version="1" source="..."/>`` and ``<uwmanip:fluid density gravity linear_damping/>``, children
  of ``<robot>``;
- ``<uwmanip:hydro axis added_mass_coefficient drag_coefficient drag_factor skin_friction_coefficient
  spin_friction/>`` inside each cylinder's ``<collision>`` (``axis``: the exact axis, which the rpy gives only to
  rounding; it must agree with the rpy to 1e-6 rad);
- ``<uwmanip:buoyancy [volume] [centroid]/>`` inside a ``<link>`` whose volume or centroid is given;
- ``<uwmanip:payload mass volume/>`` inside the tool link (its mass must equal the tool link's inertial mass);
- ``<uwmanip:drive armature/>`` inside a ``<joint>`` whose drive has a reflected rotor inertia (URDF has no tag).

Every attribute of an extension element is optional on reading: a missing one takes :func:`from_urdf`'s default
(its override if given, else the default of Cylinder, Fluid or ArmSpec). A file without any extension is a plain
URDF: its cylinders get the default coefficients, the fluid is ``Fluid()`` (sea water), there is no payload.

Reading (:func:`from_urdf`)
---------------------------
The chain runs from the base link (the URDF's root) to the tip link (the tree's single leaf). ``revolute`` and
``continuous`` joints become :class:`~uwmanip_gym.arms.spec.Joint` objects; ``fixed`` joints are merged: the
fixed child's inertial (parallel axis theorem, rotated into the moving link's axes), collision cylinders and
buoyancy go into the moving link they hang from, with their poses transformed, fixed frames between two joints
fold into the next joint's origin, and fixed links on the base belong to the world. The tip is the origin of the
tip link in the last moving link's frame; when the tip link carries <uwmanip:payload>, its inertial is the
payload, else it merges like any fixed link. Subtrees off the chain that hang on moving (or prismatic, ...) joints
are left out with a warning. Only ``<collision>`` cylinders make the hull (``<visual>`` is ignored); other
collision geometry is ignored with a warning. A link without ``<inertial>`` has no mass.
"""

from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from uwmanip_gym.arms.spec import ArmSpec, Cylinder, Fluid, Joint, Link, matrix_rpy, rpy_matrix

__all__ = ["FORMAT_VERSION", "NAMESPACE", "OVERRIDES", "URDF_INFINITY", "from_urdf", "to_urdf"]

NAMESPACE = "urn:uwmanip-gym:urdf:1"        # of the extension elements (prefix "uwmanip")
PREFIX = "uwmanip"
FORMAT_VERSION = "1"                         # of the extension scheme (<uwmanip:arm version>)
URDF_INFINITY = 1e308                        # written for an infinite limit or speed
_INFINITE_FROM = 1e300                       # a limit or speed this large reads as infinite
_AXIS_TOLERANCE = 1e-6                       # [rad] between <uwmanip:hydro axis> and the collision's rpy

_COEFFICIENTS = ("added_mass_coefficient", "drag_coefficient", "drag_factor", "skin_friction_coefficient",
                 "spin_friction")
_JOINT_OVERRIDES = ("lower", "upper", "velocity", "effort", "coulomb_friction", "viscous_friction", "armature")
_SPEC_OVERRIDES = ("name", "source", "fluid", "payload_mass", "payload_volume")
_LINK_OVERRIDES = ("radii", "hulls")
OVERRIDES = _SPEC_OVERRIDES + _JOINT_OVERRIDES + _COEFFICIENTS + _LINK_OVERRIDES   # what from_urdf(**) takes
_XACRO = ("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro")

ET.register_namespace(PREFIX, NAMESPACE)


def _ext(tag: str) -> str:
    return f"{{{NAMESPACE}}}{tag}"


# ------------------------------------------------------------------------------------------------------- writing


def _num(x: float) -> str:
    x = float(x)
    if math.isinf(x):
        return repr(math.copysign(URDF_INFINITY, x))
    return repr(x)


def _nums(values) -> str:
    return " ".join(_num(v) for v in values)


def _xml_safe(owner: str, text: str) -> str:
    bad = [ch for ch in text if (ord(ch) < 0x20 and ch not in "\t\n\r") or 0xD800 <= ord(ch) <= 0xDFFF
           or ord(ch) in (0xFFFE, 0xFFFF)]
    if bad:
        raise ValueError(f"{owner} holds characters XML cannot carry: {sorted(set(bad))!r}")
    return text


def _fresh(name: str, taken: set[str]) -> str:
    candidate, k = name, 0
    while candidate in taken:
        k += 1
        candidate = f"{name}_{k}"
    return candidate


def _axis_rpy(axis) -> tuple[float, float, float]:
    """An rpy (roll 0) whose rotation takes z onto ``axis`` (a unit vector)."""
    ax, ay, az = axis
    horizontal = math.hypot(ax, ay)
    yaw = math.atan2(ay, ax) if horizontal > 0.0 else 0.0
    return (0.0, math.atan2(horizontal, az), yaw)


def _origin(parent: ET.Element, xyz, rpy) -> None:
    ET.SubElement(parent, "origin", xyz=_nums(xyz), rpy=_nums(rpy))


def _write_link(robot: ET.Element, link: Link) -> None:
    el = ET.SubElement(robot, "link", name=link.name)
    inertial = ET.SubElement(el, "inertial")
    _origin(inertial, link.com, (0.0, 0.0, 0.0))
    ET.SubElement(inertial, "mass", value=_num(link.mass))
    ixx, iyy, izz, ixy, ixz, iyz = link.inertia
    ET.SubElement(inertial, "inertia", ixx=_num(ixx), ixy=_num(ixy), ixz=_num(ixz), iyy=_num(iyy), iyz=_num(iyz),
                  izz=_num(izz))
    for kind in ("visual", "collision"):
        for cyl in link.hull:
            shape = ET.SubElement(el, kind)
            _origin(shape, cyl.center, _axis_rpy(cyl.axis))
            ET.SubElement(ET.SubElement(shape, "geometry"), "cylinder", radius=_num(cyl.radius),
                          length=_num(cyl.length))
            if kind == "collision":
                ET.SubElement(shape, _ext("hydro"), axis=_nums(cyl.axis),
                              added_mass_coefficient=_num(cyl.added_mass_coefficient),
                              drag_coefficient=_num(cyl.drag_coefficient), drag_factor=_num(cyl.drag_factor),
                              skin_friction_coefficient=_num(cyl.skin_friction_coefficient),
                              spin_friction="true" if cyl.spin_friction else "false")
    if link.volume is not None or link.centroid is not None:
        buoyancy = ET.SubElement(el, _ext("buoyancy"))
        if link.volume is not None:
            buoyancy.set("volume", _num(link.volume))
        if link.centroid is not None:
            buoyancy.set("centroid", _nums(link.centroid))


def _write_joint(robot: ET.Element, joint: Joint, parent: str, child: str) -> None:
    continuous = math.isinf(joint.lower) and math.isinf(joint.upper)
    el = ET.SubElement(robot, "joint", name=joint.name, type="continuous" if continuous else "revolute")
    ET.SubElement(el, "parent", link=parent)
    ET.SubElement(el, "child", link=child)
    _origin(el, joint.origin_xyz, joint.origin_rpy)
    ET.SubElement(el, "axis", xyz=_nums(joint.axis))
    limit = ET.SubElement(el, "limit")
    if not continuous:
        limit.set("lower", _num(joint.lower))
        limit.set("upper", _num(joint.upper))
    limit.set("effort", _num(joint.effort))
    limit.set("velocity", _num(joint.velocity))
    ET.SubElement(el, "dynamics", damping=_num(joint.viscous_friction), friction=_num(joint.coulomb_friction))
    if joint.armature:
        ET.SubElement(el, _ext("drive"), armature=_num(joint.armature))


def to_urdf(spec: ArmSpec) -> str:
    """The arm as a URDF document (module docstring): ``from_urdf(to_urdf(spec)) == spec`` exactly."""
    if not isinstance(spec, ArmSpec):
        raise TypeError(f"to_urdf takes an ArmSpec, got {spec!r}")
    robot = ET.Element("robot", name=spec.name)
    ET.SubElement(robot, _ext("arm"), version=FORMAT_VERSION, source=_xml_safe("ArmSpec.source", spec.source))
    ET.SubElement(robot, _ext("fluid"), density=_num(spec.fluid.density), gravity=_num(spec.fluid.gravity),
                  linear_damping=_num(spec.fluid.linear_damping))
    link_names = {link.name for link in spec.links}
    base = _fresh("base_link", link_names)
    tool = _fresh("tool", link_names | {base})
    tool_joint = _fresh("tool_joint", {joint.name for joint in spec.joints})
    ET.SubElement(robot, "link", name=base)
    parent = base
    for joint, link in zip(spec.joints, spec.links):
        _write_joint(robot, joint, parent, link.name)
        _write_link(robot, link)
        parent = link.name
    fixed = ET.SubElement(robot, "joint", name=tool_joint, type="fixed")
    ET.SubElement(fixed, "parent", link=parent)
    ET.SubElement(fixed, "child", link=tool)
    _origin(fixed, spec.tip, (0.0, 0.0, 0.0))
    tool_el = ET.SubElement(robot, "link", name=tool)
    if spec.payload_mass > 0.0:
        inertial = ET.SubElement(tool_el, "inertial")
        _origin(inertial, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        ET.SubElement(inertial, "mass", value=_num(spec.payload_mass))
        ET.SubElement(inertial, "inertia", ixx="0.0", ixy="0.0", ixz="0.0", iyy="0.0", iyz="0.0", izz="0.0")
    ET.SubElement(tool_el, _ext("payload"), mass=_num(spec.payload_mass), volume=_num(spec.payload_volume))
    ET.indent(robot, space="  ")
    return ET.tostring(robot, encoding="unicode", xml_declaration=True) + "\n"


# ------------------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class _Pose:
    """A frame in another: x_outer = p + R x_inner. ``exact``: the identity, kept so that values pass unchanged."""

    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    exact: bool = True

    @staticmethod
    def of(xyz, rpy) -> _Pose:
        if not any(xyz) and not any(rpy):
            return _Pose()
        return _Pose(np.array(xyz, dtype=float), rpy_matrix(rpy), False)

    def then(self, other: _Pose) -> _Pose:
        """This pose followed by ``other`` (expressed in this one's inner frame)."""
        if self.exact:
            return other
        if other.exact:
            return self
        return _Pose(self.p + self.R @ other.p, self.R @ other.R, False)

    def point(self, v) -> tuple[float, ...]:
        return tuple(v) if self.exact else tuple(float(x) for x in self.p + self.R @ np.asarray(v, dtype=float))

    def direction(self, v) -> tuple[float, ...]:
        return tuple(v) if self.exact else tuple(float(x) for x in self.R @ np.asarray(v, dtype=float))


@dataclass
class _JointEl:
    name: str
    type: str
    parent: str
    child: str
    el: ET.Element


class _Document:
    """The links and joints of a URDF tree, checked."""

    def __init__(self, robot: ET.Element, where: str) -> None:
        self.where = where
        self.links: dict[str, ET.Element] = {}
        self.joints: dict[str, _JointEl] = {}
        for el in robot.findall("link"):
            name = _required(el, "name", "a <link>")
            if name in self.links:
                raise ValueError(f"{where}: link {name!r} is defined twice")
            self.links[name] = el
        for el in robot.findall("joint"):
            name = _required(el, "name", "a <joint>")
            if name in self.joints:
                raise ValueError(f"{where}: joint {name!r} is defined twice")
            who = f"joint {name!r}"
            kind = _required(el, "type", who)
            if kind not in ("revolute", "continuous", "prismatic", "fixed", "floating", "planar"):
                raise ValueError(f"{where}: {who} has unknown type {kind!r}")
            ends = []
            for end in ("parent", "child"):
                sub = el.find(end)
                if sub is None:
                    raise ValueError(f"{where}: {who} has no <{end}> element")
                link = _required(sub, "link", f"the <{end}> of {who}")
                if link not in self.links:
                    raise ValueError(f"{where}: {who} names {end} link {link!r}, which is not defined")
                ends.append(link)
            self.joints[name] = _JointEl(name, kind, ends[0], ends[1], el)
        if not self.links:
            raise ValueError(f"{where}: the URDF has no <link>")
        self.parent_joint: dict[str, _JointEl] = {}
        self.children: dict[str, list[_JointEl]] = {name: [] for name in self.links}
        for joint in self.joints.values():
            if joint.child in self.parent_joint:
                raise ValueError(f"{where}: link {joint.child!r} is the child of two joints, "
                                 f"{self.parent_joint[joint.child].name!r} and {joint.name!r}: not a tree")
            self.parent_joint[joint.child] = joint
            self.children[joint.parent].append(joint)
        roots = [name for name in self.links if name not in self.parent_joint]
        if len(roots) != 1:
            raise ValueError(f"{where}: a URDF tree has one root link, found {roots or 'none (a cycle)'}")
        self.root = roots[0]
        seen, stack = set(), [self.root]
        while stack:
            link = stack.pop()
            seen.add(link)
            stack.extend(j.child for j in self.children[link])
        if len(seen) != len(self.links):
            raise ValueError(f"{where}: links {sorted(set(self.links) - seen)} form a cycle, apart from the tree")

    def cluster(self, body: str) -> list[tuple[str, _Pose]]:
        """The links rigidly attached to ``body`` by fixed joints (``body`` first), each with its pose in body."""
        out, stack = [], [(body, _Pose())]
        while stack:
            link, pose = stack.pop(0)
            out.append((link, pose))
            for joint in self.children[link]:
                if joint.type == "fixed":
                    stack.append((joint.child, pose.then(_Pose.of(*_origin_of(joint.el, f"joint {joint.name!r}")))))
        return out

    def leaves(self, link: str) -> list[str]:
        out, stack = [], [link]
        while stack:
            name = stack.pop(0)
            kids = self.children[name]
            if not kids:
                out.append(name)
            stack.extend(j.child for j in kids)
        return out


def _required(el: ET.Element, name: str, who: str) -> str:
    value = el.get(name)
    if value is None:
        raise ValueError(f"{who} lacks the required attribute {name!r} (<{el.tag} {' '.join(el.keys())}>)")
    return value


def _float(text: str, who: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{who} must be a number, got {text!r}") from None
    if math.isnan(x):
        raise ValueError(f"{who} must be a number, got {text!r}")
    return x


def _float_attr(el: ET.Element, name: str, who: str, default: float | None = None) -> float:
    text = el.get(name)
    if text is None:
        if default is None:
            raise ValueError(f"{who} lacks the required attribute {name!r}")
        return default
    return _float(text, f"{who} {name}")


def _vec(text: str, who: str) -> tuple[float, float, float]:
    parts = text.split()
    if len(parts) != 3:
        raise ValueError(f"{who} must be three numbers, got {text!r}")
    return tuple(_float(p, who) for p in parts)


def _origin_of(el: ET.Element, who: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    origin = el.find("origin")
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    xyz = _vec(origin.get("xyz", "0 0 0"), f"the origin xyz of {who}")
    rpy = _vec(origin.get("rpy", "0 0 0"), f"the origin rpy of {who}")
    return xyz, rpy


def _bool(text: str, who: str) -> bool:
    value = text.strip().lower()
    if value in ("true", "1"):
        return True
    if value in ("false", "0"):
        return False
    raise ValueError(f"{who} must be true or false, got {text!r}")


def _infinite(x: float) -> float:
    return math.copysign(math.inf, x) if abs(x) >= _INFINITE_FROM else x


def _parse(source) -> tuple[ET.Element, str, str | None]:
    """The <robot> element, a description of where it comes from, and the file path (if any)."""
    path = None
    if isinstance(source, (bytes, bytearray)):
        text, where = bytes(source), "the URDF text"
    elif isinstance(source, os.PathLike):
        path = os.fspath(source)
        text, where = Path(path).read_bytes(), f"URDF file {path!r}"
    elif isinstance(source, str):
        stripped = source.lstrip("\ufeff \t\r\n")
        if stripped.startswith("<"):
            text, where = stripped, "the URDF text"
        elif "\n" not in source and os.path.isfile(source):
            path = source
            text, where = Path(path).read_bytes(), f"URDF file {path!r}"
        else:
            shown = source if len(source) <= 60 else source[:57] + "..."
            raise ValueError(f"from_urdf takes URDF text or a file path; {shown!r} is neither XML (it does not "
                             f"start with '<') nor an existing file")
    else:
        raise TypeError(f"from_urdf takes URDF text (str, bytes) or a file path (str, os.PathLike), got {source!r}")
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as e:
        line, column = getattr(e, "position", (None, None))
        at = f" at line {line}, column {column}" if line is not None else ""
        reason = str(e).rsplit(": line ", 1)[0]
        raise ValueError(f"{where} is not well-formed XML{at}: {reason}") from None
    for el in robot.iter():
        if isinstance(el.tag, str) and el.tag.startswith("{") and el.tag[1:].split("}")[0] in _XACRO:
            raise ValueError(f"{where} is a xacro file (it has <xacro:{el.tag.split('}')[1]}>): expand it first "
                             f"(xacro file.urdf.xacro > file.urdf)")
    if robot.tag != "robot":
        raise ValueError(f"{where}: a URDF's root element is <robot>, got <{robot.tag}>")
    return robot, where, path


class _Overrides:
    """The keyword overrides of :func:`from_urdf`, checked."""

    def __init__(self, given: dict) -> None:
        unknown = sorted(set(given) - set(OVERRIDES))
        if unknown:
            raise ValueError(f"from_urdf has no override {unknown}; valid overrides: {list(OVERRIDES)} "
                             f"(and the keywords base, tip_link, tip)")
        self.given = dict(given)
        for name in _LINK_OVERRIDES:
            value = given.get(name)
            if value is not None and not isinstance(value, Mapping):
                raise TypeError(f"from_urdf {name}= takes a mapping of link names, got {value!r}")
        both = set(given.get("radii") or {}) & set(given.get("hulls") or {})
        if both:
            raise ValueError(f"from_urdf: links {sorted(both)} are given both radii= and hulls=; give one")

    def joint_values(self, name: str, joint_names: list[str]) -> list | None:
        """Per joint, the override of Joint field ``name`` (None: keep the URDF's)."""
        if name not in self.given:
            return None
        value = self.given[name]
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - set(joint_names))
            if unknown:
                raise ValueError(f"from_urdf {name}= names joints {unknown} that are not in the chain "
                                 f"{joint_names}")
            return [value.get(j) for j in joint_names]
        if isinstance(value, Sequence) and not isinstance(value, str):
            if len(value) != len(joint_names):
                raise ValueError(f"from_urdf {name}= needs one value per joint of the chain {joint_names}, got "
                                 f"{len(value)}")
            return list(value)
        return [value] * len(joint_names)

    def link_map(self, name: str, link_names: list[str]) -> dict:
        value = dict(self.given.get(name) or {})
        unknown = sorted(set(value) - set(link_names))
        if unknown:
            raise ValueError(f"from_urdf {name}= names links {unknown} that are not moving links of the chain "
                             f"{link_names} (fixed links merge into these)")
        return value


def _context(who: str, e: Exception) -> Exception:
    return type(e)(f"{who}: {e}")


def _choose_tip_link(doc: _Document, base: str, tip_given: bool) -> str:
    body = base
    while True:
        cluster = doc.cluster(body)
        moving = [j for link, _ in cluster for j in doc.children[link] if j.type != "fixed"]
        if len(moving) > 1:
            branches = "; ".join(f"joint {j.name!r} to link {j.child!r} (leaves {doc.leaves(j.child)})"
                                 for j in moving)
            raise ValueError(f"{doc.where}: the tree branches at link {body!r}: {branches}; pass tip_link= one of "
                             f"{doc.leaves(base)}")
        if moving:
            body = moving[0].child
            continue
        if body == base:
            raise ValueError(f"{doc.where}: no joint moves any link below the base link {base!r}")
        leaves = [link for link, _ in cluster if not doc.children[link]]
        if len(leaves) == 1:
            return leaves[0]
        if tip_given:
            return body
        raise ValueError(f"{doc.where}: the chain ends in link {body!r} with several fixed frames {leaves}; pass "
                         f"tip_link= one of them (or tip=)")


@dataclass
class _Body:
    joint: _JointEl
    name: str
    origin_xyz: tuple
    origin_rpy: tuple
    next_origin: tuple | None = None        # the next joint's origin (or the tip) in this link's frame


def _inertial(el: ET.Element, who: str):
    """(mass, com, inertia tuple, rpy) of a link's <inertial>, or None."""
    inertial = el.find("inertial")
    if inertial is None:
        return None
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise ValueError(f"the <inertial> of {who} has no <mass>")
    mass = _float_attr(mass_el, "value", f"the <mass> of {who}")
    tensor_el = inertial.find("inertia")
    if tensor_el is None:
        raise ValueError(f"the <inertial> of {who} has no <inertia>")
    inertia = tuple(_float_attr(tensor_el, k, f"the <inertia> of {who}")
                    for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
    com, rpy = _origin_of(inertial, f"the <inertial> of {who}")
    return mass, com, inertia, rpy


def _tensor(inertia) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


def _merge_inertials(parts) -> tuple[float, tuple, tuple]:
    """(mass, com, inertia) of rigidly joined parts [(mass, com, 3x3 tensor about com), in one frame]."""
    total = sum(m for m, _, _ in parts)
    if total > 0.0:
        com = sum(m * np.asarray(c) for m, c, _ in parts) / total
    else:
        com = np.asarray(parts[0][1], dtype=float)
    tensor = np.zeros((3, 3))
    for m, c, inertia in parts:
        d = np.asarray(c) - com
        tensor += inertia + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    tensor = 0.5 * (tensor + tensor.T)
    return float(total), tuple(float(x) for x in com), (float(tensor[0, 0]), float(tensor[1, 1]),
                                                        float(tensor[2, 2]), float(tensor[0, 1]),
                                                        float(tensor[0, 2]), float(tensor[1, 2]))


def _cylinders(el: ET.Element, who: str, pose: _Pose, defaults: dict, ignored: list) -> list[Cylinder]:
    out = []
    for k, collision in enumerate(el.findall("collision")):
        what = f"collision {k} of {who}"
        geometry = collision.find("geometry")
        if geometry is None or len(geometry) == 0:
            raise ValueError(f"the {what} has no <geometry> shape")
        shape = geometry[0]
        if shape.tag != "cylinder":
            ignored.append(shape.tag if isinstance(shape.tag, str) else "?")
            continue
        radius = _float_attr(shape, "radius", f"the cylinder of {what}")
        length = _float_attr(shape, "length", f"the cylinder of {what}")
        xyz, rpy = _origin_of(collision, what)
        axis = tuple(float(x) for x in rpy_matrix(rpy)[:, 2])
        hydro = collision.find(_ext("hydro"))
        coeffs = dict(defaults)
        if hydro is not None:
            if hydro.get("axis") is not None:
                given = np.array(_vec(hydro.get("axis"), f"the uwmanip:hydro axis of {what}"))
                norm = float(np.linalg.norm(given))
                angle = (math.acos(max(-1.0, min(1.0, float(given @ np.array(axis)) / norm)))
                         if norm > 0.0 else math.inf)
                if angle > _AXIS_TOLERANCE:
                    raise ValueError(f"the uwmanip:hydro axis {tuple(given)} of {what} is {angle:.3g} rad off "
                                     f"the cylinder's axis {axis} (its origin rpy {rpy}): edit both or neither")
                axis = tuple(float(x) for x in given)
            for name in _COEFFICIENTS:
                text = hydro.get(name)
                if text is not None:
                    label = f"the uwmanip:hydro {name} of {what}"
                    coeffs[name] = _bool(text, label) if name == "spin_friction" else _float(text, label)
        try:
            out.append(Cylinder(radius, length, pose.point(xyz), pose.direction(axis), **coeffs))
        except (TypeError, ValueError) as e:
            raise _context(f"the {what}", e) from e
    return out


def _buoyancy(el: ET.Element, who: str):
    """(volume or None, centroid or None) of a link's <uwmanip:buoyancy>, or None."""
    buoyancy = el.find(_ext("buoyancy"))
    if buoyancy is None:
        return None
    volume = buoyancy.get("volume")
    centroid = buoyancy.get("centroid")
    return (None if volume is None else _float(volume, f"the uwmanip:buoyancy volume of {who}"),
            None if centroid is None else _vec(centroid, f"the uwmanip:buoyancy centroid of {who}"))


def from_urdf(path_or_xml, *, base: str | None = None, tip_link: str | None = None, tip=None,
              **overrides) -> ArmSpec:
    """An :class:`~uwmanip_gym.arms.spec.ArmSpec` from a URDF file (str or os.PathLike) or its text (str, bytes).

    The chain and the merging of fixed joints are in the module docstring; a file :func:`to_urdf` wrote comes back
    equal to its spec. Errors (ValueError) name the link, joint or attribute at fault: malformed XML (with its line
    and column), a missing required attribute, a tree that branches when no tip_link is given, a prismatic,
    floating or planar joint in the chain, a mimic joint in the chain, a spec the arm's limits refuse.

    Args:
        base: the link whose frame is the base (world) frame (default: the root link); links above it are left out.
        tip_link: the last link of the chain (default: the single leaf of the tree below ``base``); the tip is its
            frame origin in the last moving link's frame. Subtrees off the chain on moving joints are left out
            (with a warning), so a gripper's prismatic fingers beyond ``tip_link`` are fine.
        tip: the tool point in the last moving link's frame [m], instead of tip_link's origin.

    Overrides (each replaces what the file says, or the default when it says nothing):
        name, source: of the spec (default: the robot name; the <uwmanip:arm source>, or ``"URDF file <path>"``).
        fluid: a :class:`~uwmanip_gym.arms.spec.Fluid` (default: <uwmanip:fluid>, or ``Fluid()``: sea water).
        payload_mass, payload_volume: of the payload at the tip (default: the tip link's <uwmanip:payload>, else 0;
            the payload's inertial on that link is then the payload, not part of the last link).
        lower, upper, velocity, effort, coulomb_friction, viscous_friction, armature: Joint fields, each a scalar (every
            joint), a sequence (one per joint of the chain) or a mapping {joint name: value} (those joints);
            they replace the URDF's <limit> and <dynamics> values (a URDF with ``effort="0"`` needs effort=).
        added_mass_coefficient, drag_coefficient, drag_factor, skin_friction_coefficient, spin_friction: the
            coefficients of every hull cylinder whose <uwmanip:hydro> does not give them (defaults: Cylinder's).
        radii: {moving link name: radius [m]}: the link's hull cylinders get that radius; a link without collision
            cylinders (a mesh) gets one cylinder from its frame origin to the next joint's origin (the tip for the
            last link), with the coefficients above.
        hulls: {moving link name: sequence of Cylinder}: the link's hull, in its frame (after any merging).
    """
    opts = _Overrides(overrides)
    robot, where, path = _parse(path_or_xml)
    doc = _Document(robot, where)
    arm_ext = robot.find(_ext("arm"))
    if arm_ext is not None and arm_ext.get("version", FORMAT_VERSION) != FORMAT_VERSION:
        warnings.warn(f"{where} has uwmanip extension version {arm_ext.get('version')!r}; this reader knows "
                      f"version {FORMAT_VERSION!r} and reads it as such", UserWarning, stacklevel=2)

    base = doc.root if base is None else base
    if base not in doc.links:
        raise ValueError(f"{where}: base link {base!r} is not defined; links: {sorted(doc.links)}")
    if tip_link is None:
        tip_link = _choose_tip_link(doc, base, tip is not None)
    elif tip_link not in doc.links:
        raise ValueError(f"{where}: tip_link {tip_link!r} is not defined; links: {sorted(doc.links)}")
    path_joints, bodies, tip_point = _chain(doc, base, tip_link)
    if tip is not None:
        tip_point = tip
    bodies[-1].next_origin = tip_point

    joint_names = [b.joint.name for b in bodies]
    joint_overrides = {name: opts.joint_values(name, joint_names) for name in _JOINT_OVERRIDES}
    joints = [_read_joint(where, body, {name: values[k] for name, values in joint_overrides.items()
                                        if values is not None and values[k] is not None})
              for k, body in enumerate(bodies)]

    payload_link, payload_mass, payload_volume = _payload(doc, tip_link, bodies[-1].name)

    link_names = [b.name for b in bodies]
    radii, hulls = opts.link_map("radii", link_names), opts.link_map("hulls", link_names)
    defaults = {name: opts.given[name] for name in _COEFFICIENTS if name in opts.given}
    on_chain = {j.name for j in path_joints}
    dropped: list[str] = []
    ignored: dict[str, dict[str, list[str]]] = {}
    links = []
    for body in bodies:
        mass, com, inertia, hull, volume, centroid = _merged_link(doc, body.name, payload_link, defaults,
                                                                  ignored.setdefault(body.name, {}))
        if body.name in hulls:
            hull = list(hulls[body.name])
            ignored.pop(body.name)
        elif body.name in radii:
            ignored.pop(body.name)
            hull = _radius_hull(body, hull, radii[body.name], defaults, where)
        try:
            links.append(Link(body.name, mass, com, inertia, tuple(hull), volume, centroid))
        except (TypeError, ValueError) as e:
            raise _context(f"{where}: link {body.name!r} (with its fixed links merged)", e) from e
    for body in [base] + link_names:
        dropped.extend(j.child for name, _ in doc.cluster(body) for j in doc.children[name]
                       if j.type != "fixed" and j.name not in on_chain)
    if dropped:
        left_out = sorted({name for d in dropped for name in _subtree(doc, d)})
        warnings.warn(f"{where}: links {left_out} hang off the chain {base!r} -> {tip_link!r} on moving joints "
                      f"and are left out (their mass too); pass tip_link= to choose another chain",
                      UserWarning, stacklevel=2)
    listed = ", ".join(f"{name} ({', '.join(sorted(set(kinds)))}{'' if name == body else f', merged into {body}'})"
                       for body, per_link in ignored.items() for name, kinds in per_link.items())
    if listed:
        warnings.warn(f"{where}: collision geometry other than cylinders is ignored, on links {listed}; a link "
                      f"without cylinders is dry unless from_urdf gets radii= or hulls= for it",
                      UserWarning, stacklevel=2)

    fields_ = {"fluid": _fluid(robot), "payload_mass": payload_mass, "payload_volume": payload_volume}
    if arm_ext is not None and arm_ext.get("source") is not None:
        fields_["source"] = arm_ext.get("source")
    else:
        fields_["source"] = f"URDF file {path}" if path is not None else ""
    fields_.update({k: opts.given[k] for k in _SPEC_OVERRIDES if k in opts.given})
    if "name" not in fields_:
        fields_["name"] = _required(robot, "name", "<robot>")
    try:
        return ArmSpec(fields_.pop("name"), tuple(joints), tuple(links), tip=tip_point, **fields_)
    except (TypeError, ValueError) as e:
        raise _context(f"{where}: the arm (override with from_urdf's {', '.join(_SPEC_OVERRIDES)}, tip)", e) from e


def _chain(doc: _Document, base: str, tip_link: str) -> tuple[list[_JointEl], list[_Body], tuple]:
    """The joints from base to tip_link, the moving links with their joint origins (the fixed frames between
    them folded in), and the tip link's origin in the last moving link's frame."""
    where = doc.where
    path_joints, link = [], tip_link
    while link != base:
        joint = doc.parent_joint.get(link)
        if joint is None:
            raise ValueError(f"{where}: tip_link {tip_link!r} is not below the base link {base!r}")
        path_joints.append(joint)
        link = joint.parent
    path_joints.reverse()
    bodies: list[_Body] = []
    pending = _Pose()                   # the current link's pose in the last moving link's frame
    for joint in path_joints:
        who = f"joint {joint.name!r}"
        if joint.el.find("mimic") is not None and joint.type != "fixed":
            raise ValueError(f"{where}: {who} mimics another joint; mimic joints are not supported (a spec's "
                             f"joints are independent)")
        if joint.type not in ("revolute", "continuous", "fixed"):
            raise ValueError(f"{where}: {who} is {joint.type}; only chains of revolute (and continuous) joints, "
                             f"with fixed joints merged, are supported")
        xyz, rpy = _origin_of(joint.el, who)
        if joint.type == "fixed":
            pending = pending.then(_Pose.of(xyz, rpy))
            continue
        if not pending.exact:
            composed = pending.then(_Pose.of(xyz, rpy))
            xyz, rpy = tuple(float(x) for x in composed.p), matrix_rpy(composed.R)
        if bodies:
            bodies[-1].next_origin = xyz
        bodies.append(_Body(joint, joint.child, xyz, rpy))
        pending = _Pose()
    if not bodies:
        raise ValueError(f"{where}: no revolute or continuous joint between base {base!r} and tip {tip_link!r}")
    return path_joints, bodies, tuple(float(x) for x in pending.p)


def _read_joint(where: str, body: _Body, overrides: dict) -> Joint:
    jel, kind, who = body.joint.el, body.joint.type, f"joint {body.joint.name!r}"
    axis_el = jel.find("axis")
    axis = (1.0, 0.0, 0.0) if axis_el is None else _vec(axis_el.get("xyz", "1 0 0"), f"the axis of {who}")
    values: dict = {}
    limit = jel.find("limit")
    if limit is not None:
        for name in ("effort", "velocity") + (("lower", "upper") if kind == "revolute" else ()):
            if limit.get(name) is not None:
                values[name] = _infinite(_float_attr(limit, name, f"the <limit> of {who}"))
    if kind == "continuous":
        values["lower"], values["upper"] = -math.inf, math.inf
    dynamics = jel.find("dynamics")
    if dynamics is not None:
        values["coulomb_friction"] = _float_attr(dynamics, "friction", f"the <dynamics> of {who}", 0.0)
        values["viscous_friction"] = _float_attr(dynamics, "damping", f"the <dynamics> of {who}", 0.0)
    drive = jel.find(_ext("drive"))
    if drive is not None:
        values["armature"] = _float_attr(drive, "armature", f"the uwmanip:drive of {who}", 0.0)
    values.update(overrides)
    missing = [n for n in ("lower", "upper", "effort", "velocity") if n not in values]
    if missing:
        raise ValueError(f"{where}: {who} has no <limit> {' or '.join(missing)} (URDF requires them for a {kind} "
                         f"joint); give them in the file or as from_urdf overrides")
    try:
        return Joint(body.joint.name, body.origin_xyz, body.origin_rpy, axis, **values)
    except (TypeError, ValueError) as e:
        raise _context(f"{where}: {who} (override with from_urdf's {', '.join(_JOINT_OVERRIDES)})", e) from e


def _payload(doc: _Document, tip_link: str, last_body: str) -> tuple[str | None, float, float]:
    """(the link that is the payload or None, payload mass, payload volume): the tip link's <uwmanip:payload>,
    when the tip link is a fixed frame. Its mass is the ext's (or the link's inertial mass, the same)."""
    payload = doc.links[tip_link].find(_ext("payload"))
    if payload is None or tip_link == last_body:
        return None, 0.0, 0.0
    who = f"the uwmanip:payload of link {tip_link!r}"
    inertial = _inertial(doc.links[tip_link], f"link {tip_link!r}")
    link_mass = 0.0 if inertial is None else inertial[0]
    mass = _float_attr(payload, "mass", who, link_mass)
    if mass != link_mass:
        raise ValueError(f"{doc.where}: {who} has mass {mass!r} but the link's <inertial> {link_mass!r}: "
                         f"edit both or neither")
    return tip_link, mass, _float_attr(payload, "volume", who, 0.0)


def _merged_link(doc: _Document, body: str, payload_link: str | None, defaults: dict, ignored: dict):
    """(mass, com, inertia, hull, volume, centroid) of a moving link with its fixed links merged, in its frame.
    ``ignored`` collects the non-cylinder collision shapes per link."""
    parts, hull, buoyant, exact = [], [], [], None
    for name, pose in doc.cluster(body):
        if name == payload_link:
            continue
        el, who = doc.links[name], f"link {name!r}"
        inertial = _inertial(el, who)
        if inertial is not None:
            mass, com, inertia, rpy = inertial
            if name == body or mass != 0.0 or any(inertia):         # massless frames add nothing
                frame = pose.then(_Pose.of((0.0, 0.0, 0.0), rpy))
                parts.append((mass, pose.point(com), frame.R @ _tensor(inertia) @ frame.R.T))
                if frame.exact:
                    exact = (mass, com, inertia)
        shapes: list[str] = []
        cylinders = _cylinders(el, who, pose, defaults, shapes)
        if shapes:
            ignored.setdefault(name, []).extend(shapes)
        hull.extend(cylinders)
        given = _buoyancy(el, who)
        if cylinders or given is not None:
            volume = sum(c.volume for c in cylinders)
            centroid = (tuple(sum(c.volume * c.center[i] for c in cylinders) / volume for i in range(3))
                        if volume > 0.0 else None)
            buoyant.append((pose, given, volume, centroid))
    if not parts:
        mass, com, inertia = 0.0, (0.0, 0.0, 0.0), (0.0,) * 6
    elif len(parts) == 1 and exact is not None:
        mass, com, inertia = exact                                   # the values as written
    else:
        mass, com, inertia = _merge_inertials(parts)
    return (mass, com, inertia, hull, *_merge_buoyancy(buoyant))


def _merge_buoyancy(buoyant) -> tuple:
    """(volume, centroid) of a merged link, each None unless some link of it gives it explicitly: then the sum of
    the volumes (explicit, or the hull's) and their volume-weighted centroid."""
    if len(buoyant) == 1 and buoyant[0][0].exact:
        given = buoyant[0][1]
        return (None, None) if given is None else given
    if not any(b[1] is not None for b in buoyant):
        return None, None
    volumes, centroids = [], []
    for pose, given, hull_volume, hull_centroid in buoyant:
        volumes.append(given[0] if given is not None and given[0] is not None else hull_volume)
        c = given[1] if given is not None and given[1] is not None else hull_centroid
        centroids.append(None if c is None else np.array(pose.point(c)))
    volume = centroid = None
    if any(b[1] is not None and b[1][0] is not None for b in buoyant):
        volume = float(sum(volumes))
    if any(b[1] is not None and b[1][1] is not None for b in buoyant):
        weighted = [(v, c) for v, c in zip(volumes, centroids) if c is not None]
        total = sum(v for v, _ in weighted)
        centroid = tuple(float(x) for x in (sum(v * c for v, c in weighted) / total if total > 0.0
                                            else weighted[0][1]))
    return volume, centroid


def _fluid(robot: ET.Element) -> Fluid:
    fluid, ext = Fluid(), robot.find(_ext("fluid"))
    if ext is None:
        return fluid
    who = "the uwmanip:fluid"
    try:
        return Fluid(_float_attr(ext, "density", who, fluid.density), _float_attr(ext, "gravity", who, fluid.gravity),
                     _float_attr(ext, "linear_damping", who, fluid.linear_damping))
    except (TypeError, ValueError) as e:
        raise _context(who, e) from e


def _subtree(doc: _Document, link: str) -> list[str]:
    out, stack = [], [link]
    while stack:
        name = stack.pop()
        out.append(name)
        stack.extend(j.child for j in doc.children[name])
    return out


def _radius_hull(body: _Body, hull: list[Cylinder], radius, defaults: dict, where: str) -> list[Cylinder]:
    """radii=: the hull's cylinders with that radius, or a stick from the link origin to the next joint."""
    who = f"{where}: radii= for link {body.name!r}"
    try:
        if hull:
            return [replace(c, radius=radius) for c in hull]
        span = np.asarray(body.next_origin, dtype=float)
        length = float(np.linalg.norm(span))
        if length < 1e-9:
            raise ValueError("the link's frame origin and the next joint's (or the tip) coincide, so no cylinder "
                             "can span the link; give hulls= for it")
        return [Cylinder(radius, length, tuple(float(x) for x in 0.5 * span),
                         tuple(float(x) for x in span / length), **defaults)]
    except (TypeError, ValueError) as e:
        raise _context(who, e) from e

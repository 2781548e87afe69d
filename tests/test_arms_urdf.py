"""uwmanip_gym.arms.urdf: an ArmSpec to URDF and back, exactly; Pinocchio reads the URDF as the same rigid-body arm;
plain URDFs with fixed joints, rotated inertials and foreign geometry read as the arm Pinocchio sees."""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from arm_fixtures import pinocchio, pinocchio_model, pinocchio_q, rich_spec  # noqa: E402

from uwmanip_gym.arms import ArmSpec, Cylinder, Fluid, Joint, Link, paper_arm
from uwmanip_gym.arms.spec import matrix_rpy, rpy_matrix
from uwmanip_gym.arms.urdf import (
    NAMESPACE,
    OVERRIDES,
    URDF_INFINITY,
    from_urdf,
    to_urdf,
)

# ------------------------------------------------------------------------------------------------------ fixtures


def _rich_spec() -> ArmSpec:
    return rich_spec()


def _small_spec() -> ArmSpec:
    return ArmSpec("one", (Joint("j"),), (Link("l", 1.0, (0.0, 0.0, 0.1), (0.01, 0.01, 0.001, 0.0, 0.0, 0.0)),))


SPECS = {"paper": paper_arm, "rich": _rich_spec, "small": _small_spec}


# a link split in two by a fixed joint, inertials with rpy, fixed frames on the base, a side frame with mass, a
# non-unit axis, a box collision, a tool frame: what a URDF exported from CAD looks like
SPLIT_URDF = """<?xml version="1.0"?>
<robot name="split_arm">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="pedestal"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="pedestal">
    <inertial><mass value="5"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="pedestal"/><child link="a"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="30" velocity="2"/>
    <dynamics damping="0.1" friction="0.3"/>
  </joint>
  <link name="a">
    <inertial>
      <origin xyz="0.05 0.01 0.1" rpy="0.3 -0.2 0.7"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" iyy="0.03" izz="0.04" ixy="0.002" ixz="-0.001" iyz="0.003"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="a_split" type="fixed">
    <parent link="a"/><child link="a_outer"/>
    <origin xyz="0.3 0.05 0.1" rpy="0.4 -0.3 0.2"/>
  </joint>
  <link name="a_outer">
    <inertial>
      <origin xyz="0.1 0 -0.02" rpy="-0.5 0.1 1.1"/>
      <mass value="1.5"/>
      <inertia ixx="0.01" iyy="0.015" izz="0.012" ixy="-0.001" ixz="0.0005" iyz="0.0"/>
    </inertial>
    <collision>
      <origin xyz="0.1 0 0" rpy="0.2 1.4 -0.3"/>
      <geometry><cylinder radius="0.04" length="0.25"/></geometry>
    </collision>
    <collision>
      <geometry><box size="0.1 0.1 0.1"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="continuous">
    <parent link="a_outer"/><child link="b"/>
    <origin xyz="0.2 0 0" rpy="1.2 0 0"/>
    <axis xyz="0 2 0"/>
    <limit effort="10" velocity="3"/>
  </joint>
  <link name="b">
    <inertial>
      <origin xyz="0.1 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="b_camera" type="fixed">
    <parent link="b"/><child link="camera"/>
    <origin xyz="0.05 0.03 0.02" rpy="0 0.4 0"/>
  </joint>
  <link name="camera">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0.3 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" iyy="0.0002" izz="0.0002" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="b"/><child link="c"/>
    <origin xyz="0.25 0 0" rpy="0 0 -0.4"/>
    <axis xyz="3 4 0"/>
    <limit lower="-1" upper="1.5" effort="4" velocity="5"/>
  </joint>
  <link name="c">
    <inertial>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <collision>
      <origin xyz="0.06 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="c_tool" type="fixed">
    <parent link="c"/><child link="tool0"/>
    <origin xyz="0.12 0.01 0" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="tool0"/>
</robot>
"""


def _plain(*, joints: str, links: str, name: str = "plain") -> str:
    return f'<robot name="{name}">\n<link name="base"/>\n{links}\n{joints}\n</robot>\n'


def _link(name: str, mass: float = 1.0, extra: str = "") -> str:
    return (f'<link name="{name}"><inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="0.001" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{extra}</link>')


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.2 0 0"/><axis xyz="0 0 1"/>'
            f'<limit lower="-1" upper="1" effort="5" velocity="2"/>{extra}</joint>')


def _quiet(xml, **kwargs) -> ArmSpec:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return from_urdf(xml, **kwargs)


# ---------------------------------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("which", sorted(SPECS))
def test_round_trip_is_exact(which):
    spec = SPECS[which]()
    xml = to_urdf(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")              # a file we wrote reads back without any warning
        back = from_urdf(xml)
    assert back == spec
    assert to_urdf(back) == xml
    assert spec.to_urdf() == xml


def test_round_trip_of_an_oblique_axis():
    # a unit axis stays as given (normalising it again would move it by an ulp for a third of unit vectors)
    spec = ArmSpec("oblique", (Joint("j", axis=(1.0, 1.0, 0.0)),), (Link("l", 1.0),))
    assert from_urdf(to_urdf(spec)) == spec


def test_round_trip_through_a_file(tmp_path):
    spec = _rich_spec()
    path = tmp_path / "rich.urdf"
    path.write_text(to_urdf(spec))
    assert from_urdf(path) == spec
    assert from_urdf(str(path)) == spec
    assert from_urdf(path.read_bytes()) == spec


def test_written_document_layout():
    spec = _rich_spec()
    robot = ET.fromstring(to_urdf(spec))
    links = [el.get("name") for el in robot.findall("link")]
    joints = {el.get("name"): el for el in robot.findall("joint")}
    # the writer's own names step aside for the spec's
    assert links[0] == "base_link_1" and links[-1] == "tool_1" and "tool_joint_1" in joints
    assert [joints[j.name].get("type") for j in spec.joints] == ["continuous", "revolute", "revolute", "revolute"]
    assert joints["tool_joint_1"].get("type") == "fixed"
    # URDF has no infinity: a huge number stands for it, readable by urdfdom
    assert joints["yaw"].find("limit").get("velocity") == repr(URDF_INFINITY)
    assert joints["roll"].find("limit").get("lower") == repr(-URDF_INFINITY)
    assert joints["yaw"].find("limit").get("lower") is None                   # continuous: no position limits
    assert joints["yaw"].find("dynamics").attrib == {"damping": "0.2", "friction": "0.4"}
    upper = robot.find("link[@name='tool']")
    assert len(upper.findall("collision")) == len(upper.findall("visual")) == 3
    for collision, cyl in zip(upper.findall("collision"), spec.links[1].hull):
        rpy = [float(x) for x in collision.find("origin").get("rpy").split()]
        np.testing.assert_allclose(rpy_matrix(rpy)[:, 2], cyl.axis, atol=1e-15)
        assert collision.find(f"{{{NAMESPACE}}}hydro") is not None
    assert robot.find(f"{{{NAMESPACE}}}fluid").get("density") == "1000.0"


# ------------------------------------------------------------------------------------------------------ pinocchio


def _pin():
    return pinocchio()


def _reference_model(spec: ArmSpec):
    """A Pinocchio model built by code from the spec's inertials (the payload a point mass at the tip), with
    Pinocchio's default gravity, as a model read from URDF has."""
    model = pinocchio_model(spec)
    model.gravity = pinocchio().Model().gravity
    return model


def _q(model, angles) -> np.ndarray:
    return pinocchio_q(model, angles)


def _crba(pin, model, q) -> np.ndarray:
    m = pin.crba(model, model.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


def _rnea(pin, model, q, qd, qdd) -> np.ndarray:
    return pin.rnea(model, model.createData(), q, qd, qdd)


@pytest.mark.parametrize("which", sorted(SPECS))
def test_pinocchio_reads_the_arm(which):
    pin = _pin()
    spec = SPECS[which]()
    model = pin.buildModelFromXML(to_urdf(spec))
    model.armature = np.array([j.armature for j in spec.joints])   # URDF has no tag for it (our uwmanip:drive)
    reference = _reference_model(spec)
    n = spec.n_joints
    assert model.njoints == n + 1 and model.nv == n
    masses = [link.mass for link in spec.links]
    masses[-1] += spec.payload_mass                  # the tool link's inertial is the payload, merged by Pinocchio
    np.testing.assert_allclose([model.inertias[i].mass for i in range(1, n + 1)], masses, rtol=1e-15)
    np.testing.assert_allclose(model.effortLimit, spec.torque_limits)
    np.testing.assert_allclose(model.friction, [j.coulomb_friction for j in spec.joints])
    np.testing.assert_allclose(model.damping, [j.viscous_friction for j in spec.joints])
    np.testing.assert_allclose(model.velocityLimit, [min(v, URDF_INFINITY) for v in spec.speed_limits])
    # in air: the mass matrix at q = 0 and the inverse dynamics at random states are the spec's
    np.testing.assert_allclose(_crba(pin, model, _q(model, np.zeros(n))), _crba(pin, reference, np.zeros(n)),
                               rtol=1e-12, atol=1e-14)
    rng = np.random.default_rng(7)
    for _ in range(5):
        angles, qd, qdd = rng.uniform(-1.0, 1.0, (3, n))
        np.testing.assert_allclose(_crba(pin, model, _q(model, angles)), _crba(pin, reference, angles),
                                   rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(_rnea(pin, model, _q(model, angles), qd, qdd),
                                   _rnea(pin, reference, angles, qd, qdd), rtol=1e-12, atol=1e-12)


def _assert_same_dynamics(pin, xml_a: str, xml_b: str, n: int) -> None:
    a, b = pin.buildModelFromXML(xml_a), pin.buildModelFromXML(xml_b)
    assert (a.nq, a.nv) == (b.nq, b.nv) and a.nv == n
    rng = np.random.default_rng(3)
    for _ in range(8):
        angles, qd, qdd = rng.uniform(-1.5, 1.5, (3, n))
        np.testing.assert_allclose(_crba(pin, a, _q(a, angles)), _crba(pin, b, _q(b, angles)), rtol=0, atol=1e-10)
        np.testing.assert_allclose(_rnea(pin, a, _q(a, angles), qd, qdd), _rnea(pin, b, _q(b, angles), qd, qdd),
                                   rtol=0, atol=1e-10)


def test_fixed_joints_merge_into_the_moving_links():
    pin = _pin()
    with pytest.warns(UserWarning, match=r"a_outer \(box, merged into a\)"):
        spec = from_urdf(SPLIT_URDF)
    assert [j.name for j in spec.joints] == ["j1", "j2", "j3"]
    assert [link.name for link in spec.links] == ["a", "b", "c"]
    assert spec.links[0].mass == 3.5 and spec.links[1].mass == pytest.approx(1.2)
    assert [len(link.hull) for link in spec.links] == [2, 0, 1]
    assert spec.joints[2].axis == (0.6, 0.8, 0.0)                                       # normalised
    assert (spec.joints[1].lower, spec.joints[1].upper) == (-math.inf, math.inf)
    assert (spec.joints[0].coulomb_friction, spec.joints[0].viscous_friction) == (0.3, 0.1)
    assert spec.tip == (0.12, 0.01, 0.0)
    assert spec.source == "" and spec.fluid == Fluid() and spec.payload_mass == 0.0
    xml = to_urdf(spec)
    _assert_same_dynamics(pin, SPLIT_URDF, xml, 3)
    assert from_urdf(xml) == spec

    # the tool point and the collision cylinders sit where they sat
    original, merged = pin.buildModelFromXML(SPLIT_URDF), pin.buildModelFromXML(xml)
    angles = np.array([0.3, -0.7, 1.1])
    poses = {}
    for key, model, urdf, tool in (("original", original, SPLIT_URDF, "tool0"), ("merged", merged, xml, "tool")):
        data = model.createData()
        q = _q(model, angles)
        pin.framesForwardKinematics(model, data, q)
        geometry = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION)
        geometry_data = pin.GeometryData(geometry)
        pin.updateGeometryPlacements(model, data, geometry, geometry_data, q)
        cylinders = []
        for obj, placement in zip(geometry.geometryObjects, geometry_data.oMg):
            if type(obj.geometry).__name__ == "Cylinder":
                axis = placement.rotation[:, 2]
                cylinders.append((*np.round(placement.translation, 9), *np.round(axis, 9),
                                  round(obj.geometry.radius, 9), round(2 * obj.geometry.halfLength, 9)))
        poses[key] = (data.oMf[model.getFrameId(tool)].translation.copy(), sorted(cylinders))
    np.testing.assert_allclose(poses["original"][0], poses["merged"][0], atol=1e-12)
    np.testing.assert_allclose(poses["original"][1], poses["merged"][1], atol=2e-9)
    assert len(poses["merged"][1]) == 3


def test_inertial_rotation_is_applied():
    pin = _pin()
    rpy = (0.4, -0.9, 2.2)
    tensor = ("0.02", "0.03", "0.04", "0.004", "-0.002", "0.003")
    inertial = (f'<inertial><origin xyz="0.1 0.02 -0.03" rpy="{" ".join(map(str, rpy))}"/><mass value="2"/>'
                f'<inertia ixx="{tensor[0]}" iyy="{tensor[1]}" izz="{tensor[2]}" ixy="{tensor[3]}" '
                f'ixz="{tensor[4]}" iyz="{tensor[5]}"/></inertial>')
    xml = _plain(links=f'<link name="a">{inertial}</link>' + _link("b"),
                 joints=_joint("j1", "base", "a") + _joint("j2", "a", "b", extra='<axis xyz="0 1 0"/>'))
    spec = from_urdf(xml)
    ixx, iyy, izz, ixy, ixz, iyz = map(float, tensor)
    body = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    R = rpy_matrix(rpy)
    np.testing.assert_allclose(spec.links[0].inertia_tensor, R @ body @ R.T, atol=1e-16)
    assert spec.links[0].com == (0.1, 0.02, -0.03)
    _assert_same_dynamics(pin, xml, to_urdf(spec), 2)


def test_fixed_frames_fold_into_the_next_joint_origin():
    pin = _pin()
    rng = np.random.default_rng(0)
    for rpy in [*rng.uniform(-3.0, 3.0, (20, 3)), (0.3, math.pi / 2, -0.2), (0.3, -math.pi / 2, 1.0)]:
        np.testing.assert_allclose(rpy_matrix(matrix_rpy(rpy_matrix(rpy))), rpy_matrix(rpy), atol=1e-14)
    # at gimbal lock (pitch 90 degrees after composition) and in general
    for mount in ("0.2 1.5707963267948966 0.1", "0.7 -0.4 2.5"):
        xml = _plain(links='<link name="m1"/><link name="m2"/>' + _link("a") + _link("b"),
                     joints=_joint("f1", "base", "m1", kind="fixed").replace('<origin xyz="0.2 0 0"/>',
                                                                            f'<origin xyz="0 0.1 0" rpy="{mount}"/>')
                     + _joint("f2", "m1", "m2", kind="fixed").replace('<origin xyz="0.2 0 0"/>',
                                                                      '<origin xyz="0.05 0 0.1" rpy="0 0 0.3"/>')
                     + _joint("j1", "m2", "a").replace('<origin xyz="0.2 0 0"/>',
                                                       '<origin xyz="0.2 0 0" rpy="0.3 0 0"/>')
                     + _joint("j2", "a", "b"))
        spec = from_urdf(xml)
        assert [j.name for j in spec.joints] == ["j1", "j2"]
        _assert_same_dynamics(pin, xml, to_urdf(spec), 2)


def test_base_link_below_the_root():
    spec = _quiet(SPLIT_URDF)
    moved = _quiet(SPLIT_URDF, base="pedestal")
    assert moved.joints[1:] == spec.joints[1:] and moved.links == spec.links
    assert moved.joints[0].origin_xyz == (0.0, 0.0, 0.2)          # pedestal's frame is now the base frame
    assert _quiet(SPLIT_URDF, base="a_outer").joints[0].name == "j2"


# ----------------------------------------------------------------------------------------- plain URDF, overrides


def test_plain_urdf_defaults():
    xml = _plain(links='<link name="a"/>' + _link("b", extra='<collision><origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>'
                                                   '<geometry><cylinder radius="0.03" length="0.2"/></geometry>'
                                                   '</collision>'),
                 joints=_joint("j1", "base", "a", extra='<dynamics friction="0.5" damping="0.25"/>')
                 .replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 3"/>')
                 + _joint("j2", "a", "b").replace('<axis xyz="0 0 1"/>', ""))
    spec = from_urdf(xml)
    a, b = spec.links
    assert (a.mass, a.com, a.inertia, a.hull) == (0.0, (0.0, 0.0, 0.0), (0.0,) * 6, ())   # no inertial
    assert spec.joints[0].axis == (0.0, 0.0, 1.0)                                          # normalised
    assert spec.joints[1].axis == (1.0, 0.0, 0.0)                                          # URDF's default
    assert (spec.joints[0].coulomb_friction, spec.joints[0].viscous_friction) == (0.5, 0.25)
    assert (spec.joints[1].coulomb_friction, spec.joints[1].viscous_friction) == (0.0, 0.0)
    (cyl,) = b.hull
    assert cyl == Cylinder(0.03, 0.2, (0.1, 0.0, 0.0), tuple(rpy_matrix((0, math.pi / 2, 0))[:, 2]))
    assert spec.tip == (0.0, 0.0, 0.0) and spec.payload_mass == 0.0 and spec.fluid == Fluid()
    assert spec.name == "plain" and spec.source == ""

    custom = from_urdf(xml, drag_coefficient=0.8, spin_friction=False, fluid=Fluid(density=0.0), name="renamed",
                       payload_mass=0.3, tip=(0.1, 0.0, 0.0))
    assert custom.links[1].hull[0].drag_coefficient == 0.8 and not custom.links[1].hull[0].spin_friction
    assert (custom.fluid.density, custom.name, custom.payload_mass, custom.tip) == (0.0, "renamed", 0.3,
                                                                                  (0.1, 0.0, 0.0))


def test_coefficient_defaults_leave_the_extension_alone():
    spec = paper_arm()
    back = from_urdf(to_urdf(spec), drag_coefficient=0.5, added_mass_coefficient=0.2)
    assert back == spec                        # every cylinder of the file has its <uwmanip:hydro>
    robot = ET.fromstring(to_urdf(spec))
    hydro = robot.find("link[@name='link2']/collision").find(f"{{{NAMESPACE}}}hydro")
    del hydro.attrib["drag_coefficient"]
    partial = from_urdf(ET.tostring(robot), drag_coefficient=0.5)
    assert partial.links[1].hull[0].drag_coefficient == 0.5
    assert partial.links[1].hull[0].drag_factor == spec.links[1].hull[0].drag_factor
    assert partial.links[2] == spec.links[2]


def test_joint_overrides_scalar_sequence_mapping():
    spec = from_urdf(to_urdf(paper_arm()), velocity=3.0, effort=[1.0, 2.0, 3.0], coulomb_friction={"joint2": 0.7},
                     lower={"joint3": -1.0}, upper={"joint3": 1.0})
    assert spec.speed_limits == (3.0, 3.0, 3.0) and spec.torque_limits == (1.0, 2.0, 3.0)
    assert [j.coulomb_friction for j in spec.joints] == [0.0, 0.7, 0.0]
    assert spec.position_limits[2] == (-1.0, 1.0) and spec.position_limits[0] == (-math.inf, math.inf)
    with pytest.raises(ValueError, match="one value per joint"):
        from_urdf(to_urdf(paper_arm()), effort=[1.0, 2.0])
    with pytest.raises(ValueError, match="not in the chain"):
        from_urdf(to_urdf(paper_arm()), effort={"elbow": 1.0})
    # a URDF's effort="0" (no limit given) fails with a hint, and effort= fixes it
    xml = _plain(links=_link("a"), joints=_joint("j", "base", "a").replace('effort="5"', 'effort="0"'))
    with pytest.raises(ValueError, match="joint 'j'.*effort"):
        from_urdf(xml)
    assert from_urdf(xml, effort=12.0).torque_limits == (12.0,)


def test_radii_and_hulls_for_mesh_links():
    mesh = '<collision><geometry><mesh filename="package://arm/upper.stl"/></geometry></collision>'
    xml = _plain(links=_link("a", extra=mesh) + _link("b", extra=mesh),
                 joints=_joint("j1", "base", "a") + _joint("j2", "a", "b"))
    with pytest.warns(UserWarning, match=r"a \(mesh\), b \(mesh\).*radii= or hulls="):
        dry = from_urdf(xml)
    assert all(link.hull == () for link in dry.links)
    hull = (Cylinder(0.02, 0.1, (0.05, 0.0, 0.0), (1.0, 0.0, 0.0)),)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wet = from_urdf(xml, radii={"a": 0.04}, hulls={"b": hull}, tip=(0.3, 0.0, 0.0), drag_coefficient=1.0)
    (stick,) = wet.links[0].hull                   # from a's origin to j2's origin (0.2, 0, 0)
    assert (stick.radius, stick.length, stick.center, stick.axis) == (0.04, 0.2, (0.1, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert stick.drag_coefficient == 1.0
    assert wet.links[1].hull == hull
    resized = from_urdf(to_urdf(paper_arm()), radii={"link3": 0.05})
    assert resized.links[2].hull[0].radius == 0.05 and resized.links[1] == paper_arm().links[1]
    with pytest.raises(ValueError, match="coincide"):
        _quiet(xml, radii={"b": 0.04})             # b's tip is its own origin
    with pytest.raises(ValueError, match="not moving links"):
        from_urdf(to_urdf(paper_arm()), radii={"tool": 0.05})


def test_payload_and_buoyancy_extension():
    spec = _rich_spec()
    robot = ET.fromstring(to_urdf(spec))
    tool = robot.find("link[@name='tool_1']")
    assert float(tool.find("inertial/mass").get("value")) == spec.payload_mass
    # read with the chain ending at the last moving link, the payload's mass merges into it
    merged = from_urdf(to_urdf(spec), tip_link="fore")
    assert merged.payload_mass == 0.0 and merged.links[-1].mass == pytest.approx(1.2 + 0.7)
    assert merged.tip == (0.0, 0.0, 0.0)
    # explicit volumes and centroids of a merged cluster combine
    xml = _plain(links=_link("a", extra=f'<uwmanip:buoyancy xmlns:uwmanip="{NAMESPACE}" volume="0.002" '
                                        f'centroid="0.1 0 0"/>')
                 + _link("a2", extra=f'<uwmanip:buoyancy xmlns:uwmanip="{NAMESPACE}" volume="0.001" '
                                     f'centroid="0 0 0.3"/>'),
                 joints=_joint("j", "base", "a") + _joint("f", "a", "a2", kind="fixed"))
    (link,) = from_urdf(xml).links
    assert link.volume == pytest.approx(0.003)
    np.testing.assert_allclose(link.centroid, ((2 * 0.1 + 0.2) / 3, 0.0, 0.1), atol=1e-15)


def test_payload_mass_must_agree_with_the_tool_inertial():
    edited = to_urdf(_rich_spec()).replace('<mass value="0.7" />', '<mass value="0.9" />')
    with pytest.raises(ValueError, match="uwmanip:payload .* has mass 0.7 but the link's <inertial> 0.9"):
        from_urdf(edited)


# -------------------------------------------------------------------------------------------------------- errors


def test_branching_tree_needs_a_tip_link():
    fingers = (_joint("left", "hand", "left_finger", kind="prismatic") +
               _joint("right", "hand", "right_finger", kind="prismatic"))
    xml = _plain(links=_link("arm") + _link("hand") + _link("left_finger") + _link("right_finger"),
                 joints=_joint("j1", "base", "arm") + _joint("j2", "arm", "hand") + fingers)
    with pytest.raises(ValueError, match=r"branches at link 'hand'.*'left'.*'left_finger'.*'right'.*tip_link="):
        from_urdf(xml)
    # with the tip at the hand, the prismatic fingers beyond it are left out, with a warning
    with pytest.warns(UserWarning, match=r"\['left_finger', 'right_finger'\].*left out"):
        spec = from_urdf(xml, tip_link="hand")
    assert [j.name for j in spec.joints] == ["j1", "j2"]
    with pytest.raises(ValueError, match="joint 'left' is prismatic; only chains of revolute"):
        from_urdf(xml, tip_link="left_finger")
    with pytest.raises(ValueError, match="not defined"):
        from_urdf(xml, tip_link="palm")
    # two fixed frames at the end are ambiguous too, unless the tip point is given
    frames = _plain(links=_link("a") + '<link name="tool0"/><link name="camera"/>',
                    joints=_joint("j", "base", "a") + _joint("t", "a", "tool0", kind="fixed")
                    + _joint("c", "a", "camera", kind="fixed"))
    with pytest.raises(ValueError, match=r"several fixed frames \['a', 'tool0', 'camera'\]|"
                                         r"several fixed frames \['tool0', 'camera'\]"):
        from_urdf(frames)
    assert from_urdf(frames, tip_link="camera").tip == (0.2, 0.0, 0.0)
    assert from_urdf(frames, tip=(0.1, 0.0, 0.0)).tip == (0.1, 0.0, 0.0)


def test_unsupported_joints():
    slide = _plain(links=_link("a") + _link("b"),
                   joints=_joint("j", "base", "a") + _joint("slide", "a", "b", kind="prismatic"))
    with pytest.raises(ValueError, match="joint 'slide' is prismatic"):
        from_urdf(slide)
    mimic = _plain(links=_link("a") + _link("b"),
                   joints=_joint("j", "base", "a") + _joint("m", "a", "b", extra='<mimic joint="j"/>'))
    with pytest.raises(ValueError, match="joint 'm' mimics"):
        from_urdf(mimic)
    with pytest.raises(ValueError, match="no joint moves"):
        from_urdf(_plain(links='<link name="a"/>', joints=_joint("f", "base", "a", kind="fixed")))
    with pytest.raises(ValueError, match="unknown type 'hinge'"):
        from_urdf(_plain(links=_link("a"), joints=_joint("j", "base", "a", kind="hinge")))


def test_malformed_input():
    with pytest.raises(ValueError, match="neither XML"):
        from_urdf("this is not a URDF")
    with pytest.raises(ValueError, match="not well-formed XML at line 4, column 2: mismatched tag"):
        from_urdf('<robot name="r">\n<link name="a"/>\n<link name="b">\n</robot>')
    with pytest.raises(ValueError, match="root element is <robot>"):
        from_urdf("<sdf/>")
    with pytest.raises(ValueError, match="xacro"):
        from_urdf('<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:macro name="m"/></robot>')
    with pytest.raises(FileNotFoundError):
        from_urdf(Path("/nonexistent/arm.urdf"))
    with pytest.raises(TypeError):
        from_urdf(42)
    no_radius = _plain(links=_link("a", extra='<collision><geometry><cylinder length="0.2"/></geometry>'
                                              '</collision>'), joints=_joint("j", "base", "a"))
    with pytest.raises(ValueError, match="cylinder of collision 0 of link 'a' lacks the required attribute 'radius'"):
        from_urdf(no_radius)
    no_effort = _plain(links=_link("a"), joints=_joint("j", "base", "a").replace('effort="5" ', ""))
    with pytest.raises(ValueError, match="joint 'j' has no <limit> effort"):
        from_urdf(no_effort)
    bad_number = _plain(links=_link("a"), joints=_joint("j", "base", "a").replace('upper="1"', 'upper="one"'))
    with pytest.raises(ValueError, match="upper must be a number, got 'one'"):
        from_urdf(bad_number)
    zero_axis = _plain(links=_link("a"), joints=_joint("j", "base", "a").replace('"0 0 1"', '"0 0 0"'))
    with pytest.raises(ValueError, match="non-zero direction"):
        from_urdf(zero_axis)
    with pytest.raises(ValueError, match="not defined"):
        from_urdf(_plain(links=_link("a"), joints=_joint("j", "base", "b")))
    with pytest.raises(ValueError, match="one root link"):
        from_urdf(_plain(links=_link("a") + _link("b"), joints=_joint("j", "base", "a")))
    # an edited rpy that no longer matches the exact axis of the extension
    edited = to_urdf(paper_arm()).replace('rpy="0.0 1.5707963267948966 0.0"', 'rpy="0.0 1.0 0.0"', 2)
    with pytest.raises(ValueError, match="uwmanip:hydro axis"):
        from_urdf(edited)


def test_unknown_override_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"no override \['drag'\].*'drag_coefficient'.*'radii'"):
        from_urdf(to_urdf(paper_arm()), drag=1.0)
    assert {"name", "fluid", "payload_mass", "velocity", "effort", "radii", "hulls"} <= set(OVERRIDES)
    with pytest.raises(TypeError, match="fluid"):
        from_urdf(to_urdf(paper_arm()), fluid="sea water")
    with pytest.raises(ValueError, match="both radii= and hulls="):
        from_urdf(to_urdf(paper_arm()), radii={"link2": 0.1}, hulls={"link2": ()})

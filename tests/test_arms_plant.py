"""uwmanip_gym.arms.plant: scaled_spec scales what it says; PlantBasis.coefficients equals
chain_coefficients(scaled_spec(...)) field by field and through the chain kernel's dynamics, writes ``out`` in place,
and refuses what scaled_spec refuses.

A float field agrees when ``max |a - ref| / max |ref| <= 1e-14`` over the field (exactly when the reference is all
zeros); the integer, geometry and friction fields must be equal bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from arm_fixtures import rich_spec

from uwmanip_gym import _chain
from uwmanip_gym.arms import (
    ArmSpec,
    Cylinder,
    Fluid,
    Joint,
    Link,
    PlantBasis,
    SerialArmModel,
    alpha5,
    chain_coefficients,
    paper_arm,
    scaled_spec,
)
from uwmanip_gym.arms import plant as plant_module
from uwmanip_gym.layouts import CHAIN, MAX_CHAIN_CYLINDERS, N_STRIPS, words

RTOL = 1e-14
EXACT = ("n", "ncyl", "joint_R", "joint_p", "axis", "joint_B1", "joint_B2", "cyl_link", "cyl_strips", "cyl_center",
         "cyl_axis", "cyl_half", "coulomb", "viscous", "tip")
SPECS = {
    "paper": paper_arm,
    "alpha5": alpha5,
    "alpha5_payload": lambda: alpha5(0.5, 2e-4),
    "rich": rich_spec,
    "rich_in_air": lambda: rich_spec().in_air(),
}


# ---------------------------------------------------------------------------------------------------------- helpers
def _field_errors(buf, ref) -> dict[str, float]:
    """Per CHAIN field: 0 when equal, else max |a - ref| / max |ref| (inf when ref is all zeros or the field must
    be exact)."""
    a, r = np.asarray(buf).view(CHAIN)[0], np.asarray(ref).view(CHAIN)[0]
    errors = {}
    for name in CHAIN.names:
        x, y = np.asarray(a[name]), np.asarray(r[name])
        if np.array_equal(x, y):
            errors[name] = 0.0
        elif name in EXACT or not np.abs(y).max() > 0.0:
            errors[name] = math.inf
        else:
            errors[name] = float(np.abs(x - y).max() / np.abs(y).max())
    return errors


def _assert_agrees(buf, ref, what: str) -> float:
    """Every field within RTOL (the EXACT ones equal); returns the largest relative error."""
    errors = _field_errors(buf, ref)
    bad = {name: e for name, e in errors.items() if e > RTOL}
    assert not bad, f"{what}: fields differ from chain_coefficients(scaled_spec(...)): {bad}"
    return max(errors.values())


def _draw(rng, n: int) -> dict:
    """Random factors of a plant, with the edge values 0 and None (keep the spec's) now and then."""
    def scale(lo=0.0, hi=2.0):
        return 0.0 if rng.random() < 0.1 else float(rng.uniform(lo, hi))

    def payload(hi):
        u = rng.random()
        return None if u < 0.25 else 0.0 if u < 0.4 else float(rng.uniform(0.0, hi))

    def friction():
        u = rng.random()
        return None if u < 0.3 else list(rng.uniform(0.0, 2.0, n)) if u < 0.6 else rng.uniform(0.0, 2.0, n)

    return dict(mass_scale=float(rng.uniform(0.2, 3.0)), added_mass_scale=scale(), drag_scale=scale(),
                skin_friction_scale=scale(), linear_damping_scale=scale(0.0, 5.0), payload_mass=payload(3.0),
                payload_volume=payload(2e-3), coulomb=friction(), viscous=friction())


def _rotation(rng) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.diag(R))


def _unit(rng) -> tuple[float, float, float]:
    v = rng.normal(size=3)
    return tuple(float(x) for x in v / np.linalg.norm(v))


def _random_spec(rng, dry_tip: bool = False) -> ArmSpec:
    """1 to 8 joints of random frames and axes; links of random mass (some 0), rotated inertia, 0 to 2 cylinders of
    random coefficients and spin, explicit volume or centroid now and then; random water (sometimes air) and payload.
    ``dry_tip``: the last link without mass or hull (the payload's means then divide by nothing)."""
    n = int(rng.integers(1, 9))
    joints, links = [], []
    for i in range(n):
        joints.append(Joint(f"j{i}", tuple(rng.uniform(-0.3, 0.3, 3)), tuple(rng.uniform(-3.0, 3.0, 3)), _unit(rng),
                            coulomb_friction=float(rng.uniform(0.0, 1.0)), viscous_friction=float(rng.uniform(0, 0.3))))
        if dry_tip and i == n - 1:
            links.append(Link(f"l{i}", 0.0))
            continue
        mass = 0.0 if rng.random() < 0.15 else float(rng.uniform(0.1, 5.0))
        a, b = mass * rng.uniform(0.01, 0.1, 2) ** 2
        c = abs(a - b) + (a + b - abs(a - b)) * rng.uniform(0.1, 0.9)
        R = _rotation(rng)
        t = R @ np.diag([a, b, c]) @ R.T
        hull = tuple(Cylinder(float(rng.uniform(0.01, 0.08)), float(rng.uniform(0.05, 0.5)),
                              tuple(rng.uniform(-0.3, 0.3, 3)), _unit(rng),
                              added_mass_coefficient=float(rng.uniform(0.0, 1.5)),
                              drag_coefficient=float(rng.uniform(0.3, 2.0)), drag_factor=float(rng.uniform(0.5, 1.0)),
                              skin_friction_coefficient=float(rng.uniform(0.0, 0.05)),
                              spin_friction=bool(rng.random() < 0.5))
                     for _ in range(int(rng.integers(0, 3))))
        links.append(Link(f"l{i}", mass, tuple(rng.uniform(-0.2, 0.2, 3)),
                          (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]), hull,
                          volume=float(rng.uniform(0.0, 2e-3)) if rng.random() < 0.3 else None,
                          centroid=tuple(rng.uniform(-0.2, 0.2, 3)) if rng.random() < 0.3 else None))
    density = 0.0 if rng.random() < 0.2 else float(rng.uniform(900.0, 1100.0))
    return ArmSpec(f"random{n}", tuple(joints), tuple(links), tip=tuple(rng.uniform(-0.3, 0.3, 3)),
                   payload_mass=float(rng.uniform(0.0, 1.0)) if rng.random() < 0.5 else 0.0,
                   payload_volume=float(rng.uniform(0.0, 1e-3)) if rng.random() < 0.5 else 0.0,
                   fluid=Fluid(density, float(rng.uniform(9.7, 9.9)), float(rng.uniform(0.0, 5e-3))))


# ------------------------------------------------------------------------------------------------------ scaled_spec
def test_scaled_spec_scales_what_it_says():
    spec = rich_spec()
    s_m, s_a, s_d, s_f, s_l = 1.3, 0.7, 1.9, 0.4, 2.5
    fc, fv = (0.1, 0.2, 0.3, 0.4), (0.5, 0.0, 0.7, 0.8)
    plant = scaled_spec(spec, mass_scale=s_m, added_mass_scale=s_a, drag_scale=s_d, skin_friction_scale=s_f,
                        linear_damping_scale=s_l, payload_mass=1.5, payload_volume=3e-4, coulomb=fc, viscous=fv)
    for link, nominal in zip(plant.links, spec.links):
        assert link.mass == nominal.mass * s_m
        assert link.inertia == tuple(x * s_m for x in nominal.inertia)
        assert (link.com, link.volume, link.centroid) == (nominal.com, nominal.volume, nominal.centroid)
        assert link.displaced_volume == nominal.displaced_volume
        for cyl, cyl0 in zip(link.hull, nominal.hull, strict=True):
            assert cyl.added_mass_coefficient == cyl0.added_mass_coefficient * s_a
            assert cyl.drag_coefficient == cyl0.drag_coefficient * s_d
            assert cyl.skin_friction_coefficient == cyl0.skin_friction_coefficient * s_f
            assert replace(cyl, added_mass_coefficient=cyl0.added_mass_coefficient,
                           drag_coefficient=cyl0.drag_coefficient,
                           skin_friction_coefficient=cyl0.skin_friction_coefficient) == cyl0
    assert plant.fluid == replace(spec.fluid, linear_damping=spec.fluid.linear_damping * s_l)
    assert (plant.payload_mass, plant.payload_volume) == (1.5, 3e-4)
    for joint, nominal, c, v in zip(plant.joints, spec.joints, fc, fv, strict=True):
        assert (joint.coulomb_friction, joint.viscous_friction) == (c, v)
        assert replace(joint, coulomb_friction=nominal.coulomb_friction,
                       viscous_friction=nominal.viscous_friction) == nominal
    assert (plant.name, plant.tip, plant.source) == (spec.name, spec.tip, spec.source)
    kept = scaled_spec(spec, mass_scale=2.0)
    assert (kept.payload_mass, kept.payload_volume) == (spec.payload_mass, spec.payload_volume)
    assert kept.joints == spec.joints


@pytest.mark.parametrize("name", sorted(SPECS))
def test_defaults_reproduce_the_spec_and_its_chain(name):
    spec = SPECS[name]()
    assert scaled_spec(spec) == spec
    _assert_agrees(PlantBasis(spec).coefficients(), chain_coefficients(spec), name)


# ----------------------------------------------------------------------------------- coefficients = the reference
@pytest.mark.parametrize("name", sorted(SPECS))
def test_coefficients_equal_the_chain_of_the_scaled_spec(name):
    spec = SPECS[name]()
    basis = PlantBasis(spec)
    nominal = chain_coefficients(spec)
    rng = np.random.default_rng(sorted(SPECS).index(name))
    worst = apart = 0.0
    for _ in range(40):
        factors = _draw(rng, spec.n_joints)
        buf = basis.coefficients(**factors)
        worst = max(worst, _assert_agrees(buf, chain_coefficients(scaled_spec(spec, **factors)), f"{name} {factors}"))
        apart = max(apart, _field_errors(buf, nominal)["inertia"])
    assert worst <= RTOL
    assert apart > 0.1                                  # plants unlike the nominal one: the check means something


def test_coefficients_of_random_chains():
    rng = np.random.default_rng(2024)
    for k in range(30):
        spec = _random_spec(rng, dry_tip=k % 5 == 0)
        basis = PlantBasis(spec)
        for _ in range(4):
            factors = _draw(rng, spec.n_joints)
            _assert_agrees(basis.coefficients(**factors), chain_coefficients(scaled_spec(spec, **factors)),
                           f"random chain {k} {factors}")


@pytest.mark.parametrize("payload_mass", [None, 0.0, 0.4])
@pytest.mark.parametrize("payload_volume", [None, 0.0, 3e-4])
@pytest.mark.parametrize("density", [0.0, 1025.0])
def test_edge_cases_of_the_payload_and_the_water(payload_mass, payload_volume, density):
    """A last link without mass or volume (the means of com and cob with m + m_p = 0 or V + V_p = 0), in water and
    in air (no added mass, drag or buoyancy)."""
    spec = rich_spec()
    spec = ArmSpec("dry_tip", spec.joints[:3], spec.links[:3], tip=(0.1, 0.02, -0.03), payload_mass=0.2,
                   payload_volume=0.0, fluid=replace(spec.fluid, density=density))
    assert spec.links[-1].mass == 0.0 and spec.links[-1].displaced_volume == 0.0
    factors = dict(mass_scale=0.8, added_mass_scale=1.2, drag_scale=0.9, skin_friction_scale=1.1,
                   linear_damping_scale=1.4, payload_mass=payload_mass, payload_volume=payload_volume)
    buf = PlantBasis(spec).coefficients(**factors)
    ref = chain_coefficients(scaled_spec(spec, **factors))
    _assert_agrees(buf, ref, str(factors))
    c, r = buf.view(CHAIN)[0], ref.view(CHAIN)[0]
    assert np.array_equal(c["com"], r["com"]) and np.array_equal(c["cob"], r["cob"])


# ------------------------------------------------------------------------------------------------------------ out=
def test_out_is_written_in_place_and_returned():
    spec = alpha5(0.5, 2e-4)
    basis = PlantBasis(spec)
    W = words(CHAIN)
    factors = dict(mass_scale=1.2, added_mass_scale=0.8, drag_scale=1.3, skin_friction_scale=0.6,
                   linear_damping_scale=1.7, payload_mass=1.1, payload_volume=5e-4, coulomb=(1.0, 2.0, 3.0, 0.1),
                   viscous=(0.1, 0.2, 0.3, 0.4))
    fresh = basis.coefficients(**factors)
    rng = np.random.default_rng(5)
    big = rng.normal(size=3 * W)
    before = big.copy()
    out = big[W:2 * W]
    assert basis.coefficients(**factors, out=out) is out
    assert np.array_equal(big[W:2 * W].view(np.int64), fresh.view(np.int64))      # every word, bits and all
    assert np.array_equal(big[:W], before[:W]) and np.array_equal(big[2 * W:], before[2 * W:])
    rows = np.full((4, W), np.nan)                              # a row of a batch of records
    assert np.shares_memory(basis.coefficients(**factors, out=rows[2]), rows)
    assert np.array_equal(rows[2].view(np.int64), fresh.view(np.int64))
    assert np.isnan(rows[[0, 1, 3]]).all()
    columns = np.full((W, 3), np.nan)                           # a strided one
    assert np.shares_memory(basis.coefficients(**factors, out=columns[:, 1]), columns)
    assert np.array_equal(columns[:, 1].view(np.int64), fresh.view(np.int64))
    assert np.isnan(columns[:, [0, 2]]).all()
    nominal = basis.coefficients()
    assert not np.array_equal(fresh, nominal)                   # the factors change the record: the checks mean it
    assert basis.coefficients(out=out) is out                   # and a second call into out leaves none of the first
    assert np.array_equal(out.view(np.int64), nominal.view(np.int64))


def test_out_must_be_a_writeable_chain_buffer():
    basis = PlantBasis(paper_arm())
    W = words(CHAIN)
    with pytest.raises(TypeError, match="out must be a float64"):
        basis.coefficients(out=np.zeros(W, dtype=np.float32))
    with pytest.raises(TypeError, match="out must be a float64"):
        basis.coefficients(out=[0.0] * W)
    with pytest.raises(ValueError, match=rf"out must have shape \({W},\)"):
        basis.coefficients(out=np.zeros(W + 1))
    with pytest.raises(ValueError, match="out must have shape"):
        basis.coefficients(out=np.zeros((1, W)))
    frozen = np.zeros(W)
    frozen.setflags(write=False)
    with pytest.raises(ValueError, match="writeable"):
        basis.coefficients(out=frozen)
    assert not frozen.any()


# ----------------------------------------------------------------------------------------------------- bad inputs
BAD = [
    (dict(mass_scale=0.0), ValueError, "mass_scale"),
    (dict(mass_scale=-1.0), ValueError, "mass_scale"),
    (dict(mass_scale=math.nan), ValueError, "mass_scale"),
    (dict(mass_scale=math.inf), ValueError, "mass_scale"),
    (dict(mass_scale=True), TypeError, "mass_scale"),
    (dict(added_mass_scale=-0.1), ValueError, "added_mass_scale"),
    (dict(added_mass_scale="1"), TypeError, "added_mass_scale"),
    (dict(drag_scale=np.float64(-1.0)), ValueError, "drag_scale"),
    (dict(drag_scale=None), TypeError, "drag_scale"),
    (dict(skin_friction_scale=math.inf), ValueError, "skin_friction_scale"),
    (dict(linear_damping_scale=-2.0), ValueError, "linear_damping_scale"),
    (dict(linear_damping_scale=math.nan), ValueError, "linear_damping_scale"),
    (dict(payload_mass=-0.1), ValueError, "payload_mass"),
    (dict(payload_mass=math.nan), ValueError, "payload_mass"),
    (dict(payload_volume=-1e-4), ValueError, "payload_volume"),
    (dict(payload_volume="big"), TypeError, "payload_volume"),
    (dict(coulomb=(1.0, 1.0)), ValueError, "coulomb must have 3 entries"),
    (dict(coulomb=(1.0, -1.0, 1.0)), ValueError, r"coulomb\[1\]"),
    (dict(coulomb=1.0), TypeError, "coulomb must be a sequence"),
    (dict(viscous=(0.1, math.nan, 0.1)), ValueError, r"viscous\[1\]"),
    (dict(viscous=np.zeros((3, 1))), ValueError, "viscous must have 3 entries"),
    (dict(viscous=(0.1, "x", 0.1)), TypeError, r"viscous\[1\]"),
    (dict(coulomb=np.array([0.1, np.nan, 0.1])), ValueError, r"coulomb\[1\]"),
    (dict(coulomb=[0.1, 0.2, math.inf]), ValueError, r"coulomb\[2\]"),
    (dict(viscous=np.array([0.1, -1.0, 0.1])), ValueError, r"viscous\[1\]"),
    (dict(viscous=np.array([0.1, 0.2, 0.3, 0.4])), ValueError, "viscous must have 3 entries"),
]


@pytest.mark.parametrize("bad, error, match", BAD)
def test_bad_factors_are_refused_by_both(bad, error, match):
    spec = paper_arm()
    with pytest.raises(error, match=match):
        scaled_spec(spec, **bad)
    with pytest.raises(error, match=match):
        PlantBasis(spec).coefficients(**bad)


def test_factors_of_any_real_type_give_the_same_plant():
    basis = PlantBasis(alpha5())
    floats = basis.coefficients(mass_scale=2.0, drag_scale=0.0, payload_mass=1.0, coulomb=(1.0, 2.0, 0.0, 0.5),
                                viscous=[0.0, 0.25, 0.5, 1.0])
    for kinds in (dict(mass_scale=2, drag_scale=0, payload_mass=np.float32(1.0), coulomb=[1, 2, 0, 0.5],
                       viscous=np.array([0.0, 0.25, 0.5, 1.0], dtype=np.float32)),
                  dict(mass_scale=np.float64(2.0), drag_scale=np.int64(0), payload_mass=1,
                       coulomb=np.array([1, 2, 0, 0.5]), viscous=(np.float64(0.0), 0.25, 0.5, 1))):
        assert np.array_equal(basis.coefficients(**kinds).view(np.int64), floats.view(np.int64))
        assert scaled_spec(basis.spec, **kinds) == scaled_spec(basis.spec, mass_scale=2.0, drag_scale=0.0,
                                                               payload_mass=1.0, coulomb=(1.0, 2.0, 0.0, 0.5),
                                                               viscous=[0.0, 0.25, 0.5, 1.0])


def test_a_spec_is_needed():
    with pytest.raises(TypeError, match="ArmSpec"):
        PlantBasis(paper_arm().links[0])
    with pytest.raises(TypeError, match="ArmSpec"):
        scaled_spec(None)
    with pytest.raises(TypeError):
        PlantBasis(paper_arm()).coefficients(1.0)          # the factors are keywords only


def _heavy_spec() -> ArmSpec:
    """One link whose inertia entries exceed its mass: mass_scale meets the inertia bound first."""
    link = Link("disk", 1.0, (0.1, 0.0, 0.0), (40.0, 40.0, 60.0, 0.0, 0.0, 0.0),
                (Cylinder(0.05, 0.2, (0.1, 0.0, 0.0), (1.0, 0.0, 0.0), added_mass_coefficient=0.9,
                          drag_coefficient=1.5, skin_friction_coefficient=0.03),))
    return ArmSpec("heavy", (Joint("j0"),), (link,))


def _cylinders(spec: ArmSpec) -> list[Cylinder]:
    return [c for link in spec.links for c in link.hull]


# each ArmSpec bound a factor can reach: (the factor, the bound, the largest value of the spec it scales)
SPEC_BOUNDS = {
    "mass": ("mass_scale", 1e4, lambda s: max(link.mass for link in s.links)),
    "inertia": ("mass_scale", 1e4, lambda s: max(abs(x) for link in s.links for x in link.inertia)),
    "added_mass": ("added_mass_scale", 10.0, lambda s: max(c.added_mass_coefficient for c in _cylinders(s))),
    "drag": ("drag_scale", 100.0, lambda s: max(c.drag_coefficient for c in _cylinders(s))),
    "skin_friction": ("skin_friction_scale", 100.0, lambda s: max(c.skin_friction_coefficient for c in _cylinders(s))),
    "linear_damping": ("linear_damping_scale", 1e3, lambda s: s.fluid.linear_damping),
}


@pytest.mark.parametrize("make", [paper_arm, alpha5, _heavy_spec], ids=["paper", "alpha5", "heavy"])
@pytest.mark.parametrize("bound_of", sorted(SPEC_BOUNDS))
def test_the_spec_bounds_are_scaled_specs(make, bound_of):
    """Scales that take a value to just below and just above ArmSpec's bound: both accept the first (and agree) and
    refuse the second (this fails if PlantBasis's copy of the bounds drifts from uwmanip_gym/arms/spec.py's)."""
    spec = make()
    factor, bound, largest = SPEC_BOUNDS[bound_of]
    limit = bound / largest(spec)
    if factor == "mass_scale" and limit > min(1e4 / SPEC_BOUNDS[k][2](spec) for k in ("mass", "inertia")):
        pytest.skip(f"mass_scale meets the other bound first on {spec.name}")
    basis = PlantBasis(spec)
    below, above = {factor: limit * (1.0 - 1e-6)}, {factor: limit * (1.0 + 1e-6)}
    _assert_agrees(basis.coefficients(**below), chain_coefficients(scaled_spec(spec, **below)), str(below))
    with pytest.raises(ValueError):
        scaled_spec(spec, **above)
    with pytest.raises(ValueError, match=factor):
        basis.coefficients(**above)


@pytest.mark.parametrize("factor, bound", [("payload_mass", 1e4), ("payload_volume", 10.0)])
def test_the_payload_bounds_are_armspecs(factor, bound):
    spec = paper_arm()
    assert getattr(scaled_spec(spec, **{factor: bound}), factor) == bound
    PlantBasis(spec).coefficients(**{factor: bound})
    over = {factor: bound * (1.0 + 1e-9)}
    with pytest.raises(ValueError, match=factor):
        spec.with_changes(**over)                               # the bound is ArmSpec's
    with pytest.raises(ValueError, match=factor):
        scaled_spec(spec, **over)
    with pytest.raises(ValueError, match=factor):
        PlantBasis(spec).coefficients(**over)


@pytest.mark.parametrize("field", ["coulomb", "viscous"])
def test_the_friction_bound_is_the_joints(field):
    spec = paper_arm()
    at_bound, over = {field: (1e4, 0.0, 0.0)}, {field: (1e4 * (1.0 + 1e-9), 0.0, 0.0)}
    assert getattr(scaled_spec(spec, **at_bound).joints[0], f"{field}_friction") == 1e4
    PlantBasis(spec).coefficients(**at_bound)
    with pytest.raises(ValueError, match=f"{field}_friction"):
        replace(spec.joints[0], **{f"{field}_friction": over[field][0]})      # the bound is Joint's
    for over in (over, {field: np.array(over[field])}):
        with pytest.raises(ValueError, match=field):
            scaled_spec(spec, **over)
        with pytest.raises(ValueError, match=field):
            PlantBasis(spec).coefficients(**over)


# ---------------------------------------------------------------------------------------- through the kernel
@pytest.mark.parametrize("name", ["paper", "alpha5", "alpha5_payload", "rich"])
def test_kernel_dynamics_of_the_coefficients_equal_serial_arm_models(name):
    spec = SPECS[name]()
    basis = PlantBasis(spec)
    rng = np.random.default_rng(40 + sorted(SPECS).index(name))
    n, N = spec.n_joints, 12
    no_lift = np.zeros((MAX_CHAIN_CYLINDERS, N_STRIPS))
    nominal = SerialArmModel(spec)
    for _ in range(3):
        factors = _draw(rng, n)
        factors["mass_scale"] = float(rng.uniform(0.5, 1.5))
        model = SerialArmModel(scaled_spec(spec, **factors))
        q = rng.uniform(-math.pi, math.pi, (N, n))
        qd = rng.normal(0.0, 1.0, (N, n))
        tau = rng.normal(0.0, 3.0, (N, n))
        v = rng.normal(0.0, 0.4, (N, 3))
        coef = basis.coefficients(**factors)
        qdd = np.empty((N, n))
        assert _chain.batch_forward(coef, q, qd, tau, v, np.zeros_like(v), no_lift, _chain.SLIDING, False, False,
                                    qdd)
        ref = model.forward_dynamics(q, qd, tau, current=v)
        scale = np.abs(ref).max()
        assert np.abs(qdd - ref).max() <= 1e-12 * scale
        M = np.empty((N, n, n))
        _chain.batch_mass(coef, q, M)
        assert np.abs(M - model.mass_matrix(q)).max() <= 1e-12 * np.abs(M).max()
        # the plant is another arm than the nominal one: the agreement above is not the nominal's by accident
        assert np.abs(nominal.forward_dynamics(q, qd, tau, current=v) - ref).max() > 1e-6 * scale


def test_exports():
    from uwmanip_gym import arms

    assert {"PlantBasis", "scaled_spec"} <= set(arms.__all__)
    assert arms.PlantBasis is plant_module.PlantBasis and arms.scaled_spec is plant_module.scaled_spec

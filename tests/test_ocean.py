"""The opt-in ocean physics (issue 13, docs/model.md section 12): joint friction with stick-slip, payload buoyancy,
vortex-induced lift, waves with their Froude-Krylov force, finite-length drag, and the "ocean" profile. Each effect
is tested for a property it must have; none of them acts under "none", "paper" or "rough" (tests/test_golden.py)."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

from uwmanip_gym import PROFILES, ArmModel, ArmParams, DisturbanceConfig
from uwmanip_gym import _kernels as K
from uwmanip_gym.envs import UWManipEnv
from uwmanip_gym.layouts import N_STRIPS, N_WAVES
from uwmanip_gym.model import finite_cylinder_drag_ratio, finite_length_drag_factors
from uwmanip_gym.streams import counter_uniforms
from uwmanip_gym.waves import jonswap, orbital_amplitudes, wave_components, wave_kinematics

Q0 = np.array([0.5, -0.8, 1.8])
OCEAN = PROFILES["ocean"]


def energy(model, x):
    return float(model.kinetic_energy(x[:3], x[3:]) + model.potential_energy(x[:3]))


# ---- joint friction ----------------------------------------------------------------------------------------------
def _dissipation_run(params, x, h=1e-4, n=600):
    """Integrate zero-torque motion with the kernel; return the energy change, the friction work (Simpson's rule
    of the friction power Fc |qd| + Fv qd^2) and the rates."""
    model = ArmModel(params)
    e0 = energy(model, x)
    power, rates = [], []
    for k in range(n + 1):
        if k:
            K.flat_advance(model.coefficients, x, np.zeros(3), np.zeros(3), h, 1)
        power.append(float(model.friction_torque(x[3:]) @ x[3:]))
        rates.append(x[3:].copy())
    p = np.array(power)
    work = h / 3.0 * (p[0] + p[-1] + 4.0 * p[1:-1:2].sum() + 2.0 * p[2:-1:2].sum())
    return energy(model, x) - e0, work, np.array(rates)


@pytest.mark.parametrize("case", ["all joints sliding", "yaw sliding, pitch joints stuck"])
def test_friction_dissipates_exactly_its_power(case):
    """In air without gravity only the joints' friction does work: the energy falls by its integral."""
    if case == "all joints sliding":
        params = ArmParams(fluid_density=0.0, gravity=0.0, coulomb_friction=(0.3, 0.8, 0.2),
                           viscous_friction=(0.05, 0.1, 0.02))
        x = np.array([0.3, 0.2, 0.9, 3.0, -2.0, 4.0])
    else:
        params = ArmParams(fluid_density=0.0, gravity=0.0, coulomb_friction=(0.3, 50.0, 50.0),
                           viscous_friction=(0.05, 0.1, 0.02))
        x = np.array([0.3, 0.2, 0.9, 3.0, 0.0, 0.0])
    d_energy, work, rates = _dissipation_run(params, x)
    assert np.all(np.sign(rates) == np.sign(rates[0])), "a joint changed direction: not a pure sliding run"
    assert work > 0.05                                         # a real loss
    assert d_energy == pytest.approx(-work, rel=1e-9)
    if case != "all joints sliding":
        assert np.all(rates[:, 1:] == 0.0)                    # the stuck joints never moved


def test_a_joint_at_rest_below_its_coulomb_level_does_not_move():
    """Every joint held by friction above its gravity load (and a yaw torque below its level): no drift over 1 s."""
    params = ArmParams(coulomb_friction=(1.0, 6.0, 2.0))
    env = UWManipEnv("position", params=params, disturbance="none")
    _, info = env.reset(seed=0)
    tau1 = 0.9 * params.coulomb_friction[0]
    for _ in range(100):
        _, _, _, _, info = env.step(np.array([tau1 / params.torque_limits[0], 0.0, 0.0]))
    assert np.max(np.abs(info["q"] - Q0)) < 1e-4 and np.all(info["qd"] == 0.0)
    # above the level it breaks away (the test can fail)
    env.reset(seed=0)
    for _ in range(100):
        _, _, _, _, info = env.step(np.array([1.2 * params.coulomb_friction[0] / params.torque_limits[0], 0.0, 0.0]))
    assert info["q"][0] - Q0[0] > 1e-2


def test_a_stuck_shoulder_stays_while_the_elbow_swings():
    """Joints 2 and 3 are coupled through M23: the shoulder's holding torque changes as the elbow accelerates, and
    stays below its Coulomb level here, so the shoulder must not drift while the elbow moves by a radian."""
    params = ArmParams(coulomb_friction=(1.0, 12.0, 0.5))
    env = UWManipEnv("position", params=params, disturbance="none")
    env.reset(seed=0)
    q = []
    for k in range(100):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.25 * math.sin(2.0 * math.pi * k / 50.0)]))
        q.append(info["q"].copy())
    q = np.array(q)
    assert np.max(np.abs(q[:, :2] - Q0[:2])) < 1e-4
    assert np.ptp(q[:, 2]) > 0.5
    # with a weak shoulder seal the same motion drags the shoulder along
    env = UWManipEnv("position", params=dataclasses.replace(params, coulomb_friction=(1.0, 5.5, 0.5)),
                     disturbance="none")
    env.reset(seed=0)
    for k in range(100):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.25 * math.sin(2.0 * math.pi * k / 50.0)]))
    assert abs(info["q"][1] - Q0[1]) > 1e-3


def test_a_sliding_joint_comes_to_rest_and_sticks():
    """A yaw spin decays under Coulomb friction to exactly zero and stays there (no chatter through zero)."""
    params = ArmParams(fluid_density=0.0, gravity=0.0, coulomb_friction=(0.5, 50.0, 50.0))
    model = ArmModel(params)
    x = np.array([0.0, 0.2, 0.9, 1.0, 0.0, 0.0])
    rates = []
    for _ in range(200):
        K.flat_advance(model.coefficients, x, np.zeros(3), np.zeros(3), 0.01, 2)
        rates.append(x[3])
    rates = np.array(rates)
    m11 = model.mass_matrix(x[:3])[0, 0]
    t_stop = m11 * 1.0 / 0.5                                   # constant deceleration Fc / M11
    assert np.all(rates[int(t_stop / 0.01) + 2:] == 0.0)
    assert np.all(rates[: int(t_stop / 0.01) - 1] > 0.0)


def test_arm_model_models_the_nominal_friction_and_stays_consistent_with_the_kernel():
    params = ArmParams(coulomb_friction=(0.4, 0.9, 0.3), viscous_friction=(0.1, 0.2, 0.05))
    model, frictionless = ArmModel(params), ArmModel(ArmParams())
    rng = np.random.default_rng(0)
    q, qd, tau = rng.uniform(-2, 2, (50, 3)), rng.normal(0, 1, (50, 3)), rng.normal(0, 5, (50, 3))
    expected = params.coulomb_friction * np.sign(qd) + params.viscous_friction * qd
    np.testing.assert_allclose(model.friction_torque(qd), expected, rtol=1e-15)
    np.testing.assert_allclose(model.bias_torque(q, qd) - frictionless.bias_torque(q, qd), expected, atol=1e-12)
    qdd = model.forward_dynamics(q, qd, tau)
    np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), tau, atol=1e-10)
    # the kernel's step from a sliding state follows the same law for a short substep
    x = np.concatenate([q[0], qd[0]])
    h = 1e-6
    K.flat_advance(model.coefficients, x, tau[0], np.zeros(3), h, 1)
    np.testing.assert_allclose((x[3:] - qd[0]) / h, qdd[0], rtol=1e-4, atol=1e-4)
    # and without friction in the params, nothing changes (bit for bit)
    assert not ArmParams().has_friction
    np.testing.assert_array_equal(frictionless.friction_torque(qd), np.zeros_like(qd))


def test_the_plant_draw_varies_friction_around_the_nominal():
    env = gym.make("UWManip-Track-v0", disturbance="ocean")
    nominal = np.array(ArmParams().coulomb_friction) + OCEAN.joint_coulomb_friction
    drawn = []
    for seed in range(8):
        env.reset(seed=seed)
        plant = env.unwrapped.plant.params
        ratio = np.array(plant.coulomb_friction) / nominal
        assert np.all(np.abs(ratio - 1.0) <= OCEAN.friction_uncertainty + 1e-12)
        ratio_v = np.array(plant.viscous_friction) / np.array(OCEAN.joint_viscous_friction)
        assert np.all(np.abs(ratio_v - 1.0) <= OCEAN.friction_uncertainty + 1e-12)
        drawn.append(plant.coulomb_friction)
    assert len(set(drawn)) == len(drawn)
    # the nominal model (what controllers get) has no friction: it is the unmodelled part
    assert not env.unwrapped.nominal_model.params.has_friction


def test_nominal_friction_is_design_data_the_paper_profile_varies():
    params = ArmParams(coulomb_friction=(0.5, 1.0, 0.2))
    env = gym.make("UWManip-Track-v0", params=params, disturbance="paper")
    env.reset(seed=3)
    plant = env.unwrapped.plant.params.coulomb_friction
    assert plant != params.coulomb_friction
    assert np.all(np.abs(np.array(plant) / params.coulomb_friction - 1) <= PROFILES["paper"].friction_uncertainty)
    assert env.unwrapped.nominal_model.params.coulomb_friction == params.coulomb_friction


# ---- payload buoyancy ----------------------------------------------------------------------------------------------
def test_payload_buoyancy_is_rho_g_v_upwards_at_the_tip():
    volume = 2e-4
    base = ArmParams(payload_mass=0.8)
    wet = dataclasses.replace(base, payload_volume=volume)
    q = np.random.default_rng(1).uniform(-3, 3, (40, 3))
    dG = ArmModel(wet).gravity_vector(q) - ArmModel(base).gravity_vector(q)
    buoyancy = base.fluid_density * base.gravity * volume                   # rho g V [N], upwards
    expected = -buoyancy * ArmModel(base).jacobian(q)[:, 2, :]             # -J^T (0, 0, rho g V)
    np.testing.assert_allclose(dG, expected, atol=1e-12)
    assert buoyancy == pytest.approx(2.01105, abs=1e-5)
    # the potential energy agrees: V(q) falls by rho g V times the tip height
    dV = ArmModel(wet).potential_energy(q) - ArmModel(base).potential_energy(q)
    tip_height = ArmModel(base).fk(q)[:, 2] - base.lengths[0]
    np.testing.assert_allclose(dV, -buoyancy * tip_height, atol=1e-12)


def test_drawn_rocks_are_lighter_in_water():
    env = gym.make("UWManip-Track-v0", disturbance="ocean")
    for seed in range(4):
        env.reset(seed=seed)
        start = env.unwrapped.plant.params
        assert start.payload_volume == pytest.approx(start.payload_mass / OCEAN.payload_density, rel=1e-12)
        for _ in range(450):                                                 # past the pick-up window
            env.step(np.zeros(3))
        after = env.unwrapped.plant.params
        assert after.payload_mass > start.payload_mass
        assert after.payload_volume == pytest.approx(after.payload_mass / OCEAN.payload_density, rel=1e-9)
    wet_fraction = 1.0 - ArmParams().fluid_density / OCEAN.payload_density
    assert 0.5 < wet_fraction < 0.7                                          # a rock: 39 % lighter in water


# ---- vortex-induced lift --------------------------------------------------------------------------------------------
LIFT_ONLY = DisturbanceConfig(current_speed=0.3, lift_coefficient=0.3, strouhal_number=0.2)
HELD = ArmParams(coulomb_friction=(50.0, 60.0, 40.0))       # friction far above every load: the arm stays put


def _held_lift_run(seed=0, steps=3000):
    """The arm held at rest by friction in a steady 0.3 m/s current with lift: the flow of every step."""
    env = UWManipEnv(dataclasses.replace(UWManipEnv("position").task, duration=steps * 0.01), params=HELD,
                     disturbance=LIFT_ONLY)
    env.reset(seed=seed)
    flows = []
    for _ in range(steps):
        _, _, _, _, info = env.step(np.zeros(3))
        flows.append(env.unwrapped._episode.record["state"]["flow_last"].copy())
    assert np.all(info["q"] == Q0)
    return env, flows


def _lift_torque(model, flow, link=None):
    lift = np.array(flow["lift"], dtype=float)
    if link is not None:
        lift[1 - link] = 0.0
    on, off = np.empty(3), np.empty(3)
    v = np.array(flow["v"], dtype=float)
    K.flat_water_forces(model.coefficients, Q0, np.zeros(3), v, lift, True, np.zeros(3), False, on)
    K.flat_water_forces(model.coefficients, Q0, np.zeros(3), v, lift, False, np.zeros(3), False, off)
    return on - off


def test_lift_phase_advances_at_the_strouhal_frequency():
    env, flows = _held_lift_run(steps=300)
    model = env.unwrapped.nominal_model
    speeds = np.empty((2, N_STRIPS))
    v = np.array(flows[0]["v"], dtype=float)
    K.strip_normal_speeds(model.coefficients.view(K.COEFFICIENTS)[0], *Q0, 0.0, 0.0, 0.0, *v, speeds)
    radii = np.array(ArmParams().radii[1:])[:, None]
    omega = 2.0 * math.pi * 0.2 * speeds / (2.0 * radii)                    # 2 pi St |v_n| / D
    phase0 = 2.0 * math.pi * counter_uniforms(env._episode.draw.keys["vortex_phase"], 2)[:, None]
    amplitude = 1025.0 * 0.3 * radii
    for k in (0, 1, 150, 299):
        # flows[k] is the flow of step k (from t_k to t_k+1), at its middle
        expected = amplitude * np.sin(phase0 + omega * (k + 0.5) * 0.01)
        np.testing.assert_allclose(flows[k]["lift"], expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("link", [0, 1])
def test_lift_has_zero_mean_and_its_spectrum_peaks_at_st_vn_over_d(link):
    env, flows = _held_lift_run(seed=1, steps=4000)
    model = env.unwrapped.nominal_model
    torque = np.array([_lift_torque(model, f, link) for f in flows])       # generalized lift forces [N m]
    speeds = np.empty((2, N_STRIPS))
    K.strip_normal_speeds(model.coefficients.view(K.COEFFICIENTS)[0], *Q0, 0.0, 0.0, 0.0,
                          *np.array(flows[0]["v"], dtype=float), speeds)
    f_expected = 0.2 * speeds[link, 0] / (2.0 * ArmParams().radii[1 + link])
    joint = int(np.argmax(np.std(torque, axis=0)))
    signal = torque[:, joint]
    assert np.std(signal) > 1e-3
    assert abs(np.mean(signal)) < 0.02 * np.std(signal) * math.sqrt(2.0)
    spectrum = np.abs(np.fft.rfft(signal * np.hanning(len(signal))))
    freq = np.fft.rfftfreq(len(signal), 0.01)
    f_peak = freq[np.argmax(spectrum)]
    assert f_peak == pytest.approx(f_expected, abs=2.0 / (len(signal) * 0.01))
    assert 0.3 < f_expected < 2.0


def test_lift_at_the_shoulder_of_the_horizontal_arm_in_a_broadside_current():
    """docs/model.md: at 0.3 m/s broadside to the horizontal arm the in-phase lift is 0.2 N m at the shoulder,
    near 1 Hz."""
    model = ArmModel()
    q = np.zeros(3)
    v = np.array([0.0, 0.3, 0.0])                                          # along t: normal to the arm's plane
    lift = 1025.0 * 0.3 * np.array(ArmParams().radii[1:])[:, None] * np.ones((2, N_STRIPS))
    on, off = np.empty(3), np.empty(3)
    K.flat_water_forces(model.coefficients, q, np.zeros(3), v, lift, True, np.zeros(3), False, on)
    K.flat_water_forces(model.coefficients, q, np.zeros(3), v, lift, False, np.zeros(3), False, off)
    shoulder = abs((on - off)[1])
    assert shoulder == pytest.approx(0.215, abs=0.005)
    assert 0.8 < 0.2 * 0.3 / 0.07 < 0.9 and 0.99 < 0.2 * 0.3 / 0.06 < 1.01


# ---- waves ---------------------------------------------------------------------------------------------------------
def test_wave_velocity_decays_with_depth_as_exp_kz():
    omega, amplitude = wave_components(1.0, 6.0, 3.3, N_WAVES)
    k = omega ** 2 / 9.81
    for depth in (2.0, 10.0, 25.0):
        u, a = orbital_amplitudes(omega, amplitude, depth, 9.81)
        np.testing.assert_allclose(u, amplitude * omega * np.exp(-k * depth), rtol=1e-14)
        np.testing.assert_allclose(a, u * omega, rtol=1e-14)
    u5, _ = orbital_amplitudes(omega, amplitude, 5.0, 9.81)
    u15, _ = orbital_amplitudes(omega, amplitude, 15.0, 9.81)
    np.testing.assert_allclose(u15 / u5, np.exp(-k * 10.0), rtol=1e-12)
    # one component's velocity, through the reference kinematics: |v| constant on the orbit, ratio e^(k dz)
    t = np.linspace(0.0, 10.0, 101)
    v1, _ = wave_kinematics(t, omega[:1], amplitude[:1], [0.3], 0.7, 4.0, 9.81)
    v2, _ = wave_kinematics(t, omega[:1], amplitude[:1], [0.3], 0.7, 9.0, 9.81)
    np.testing.assert_allclose(np.linalg.norm(v2, axis=1) / np.linalg.norm(v1, axis=1), np.exp(-k[0] * 5.0),
                               rtol=1e-12)


def test_the_sea_has_its_significant_height_and_peak():
    omega, amplitude = wave_components(1.3, 7.0, 3.3, N_WAVES)
    assert 4.0 * math.sqrt(np.sum(amplitude ** 2) / 2.0) == pytest.approx(1.3, rel=1e-12)
    wp = 2.0 * math.pi / 7.0
    assert abs(omega[np.argmax(amplitude)] - wp) <= (omega[1] - omega[0])
    grid = np.linspace(0.3, 4.0, 4001)
    assert grid[np.argmax(jonswap(grid, 1.3, 7.0, 3.3))] == pytest.approx(wp, abs=1e-3)
    # the Pierson-Moskowitz spectrum (gamma = 1) integrates to hs^2 / 16
    fine = np.linspace(0.05, 20.0, 400001)
    m0 = np.sum(jonswap(fine, 1.3, 7.0, 1.0)) * (fine[1] - fine[0])
    assert m0 == pytest.approx(1.3 ** 2 / 16.0, rel=1e-3)


def test_the_kernel_adds_the_reference_wave_motion_to_the_current():
    config = DisturbanceConfig(wave_height=1.5, wave_period=5.0, wave_depth=6.0)
    env = UWManipEnv("track", disturbance=config)
    _, info = env.reset(seed=5)
    draw = env._episode.draw
    eps = 2.0 * math.pi * counter_uniforms(draw.keys["wave_phase"], N_WAVES)
    heading = 2.0 * math.pi * counter_uniforms(draw.keys["wave_heading"], 1)[0]
    omega = env.episode_spec.wave_omega
    _, amplitude = wave_components(1.5, 5.0, 3.3, N_WAVES)
    currents, accelerations = [info["current"].copy()], [env._episode.record["state"]["flow"]["a"].copy()]
    for _ in range(200):
        _, _, _, _, info = env.step(np.zeros(3))
        currents.append(info["current"].copy())
        accelerations.append(env._episode.record["state"]["flow"]["a"].copy())
    t = (np.arange(201) + 0.5) * 0.01                      # each step's water motion is taken mid-step
    v_ref, a_ref = wave_kinematics(t, omega, amplitude, eps, heading, 6.0, 9.81)
    np.testing.assert_allclose(np.array(currents), v_ref, atol=1e-12)
    np.testing.assert_allclose(np.array(accelerations), a_ref, atol=1e-12)
    assert np.max(np.abs(v_ref)) > 0.05


def test_froude_krylov_force_matches_an_independent_strip_integral():
    """(1 + Ca) rho pi r^2 times the water acceleration normal to each strip, projected on dp/dq by finite
    differences of the tip-chain positions, integrated with 2000 midpoint strips per link."""
    params = ArmParams()
    model = ArmModel(params)
    rng = np.random.default_rng(4)
    rho, ca = params.fluid_density, params.added_mass_coefficient
    d1, L2, L3 = params.lengths

    def points(q, s, link):
        r = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        z = np.array([0.0, 0.0, 1.0])
        u2 = math.cos(q[1]) * r + math.sin(q[1]) * z
        u3 = math.cos(q[1] + q[2]) * r + math.sin(q[1] + q[2]) * z
        base = d1 * z if link == 2 else d1 * z + L2 * u2
        u = u2 if link == 2 else u3
        return base + np.outer(s, u), u

    for _ in range(5):
        q, a = rng.uniform(-2.5, 2.5, 3), rng.normal(0, 0.5, 3)
        expected = np.zeros(3)
        for link, length in ((2, L2), (3, L3)):
            s = (np.arange(2000) + 0.5) * length / 2000
            _, u = points(q, s, link)
            an = a - (a @ u) * u
            f = (1.0 + ca) * rho * math.pi * params.radii[link - 1] ** 2 * an
            for i in range(3):
                dq = np.zeros(3)
                dq[i] = 1e-6
                dp = (points(q + dq, s, link)[0] - points(q - dq, s, link)[0]) / 2e-6
                expected[i] += np.sum(dp @ f) * length / 2000
        out, still = np.empty(3), np.empty(3)
        zeros = np.zeros((2, N_STRIPS))
        K.flat_water_forces(model.coefficients, q, np.zeros(3), np.zeros(3), zeros, False, a, True, out)
        K.flat_water_forces(model.coefficients, q, np.zeros(3), np.zeros(3), zeros, False, a, False, still)
        np.testing.assert_allclose(out - still, expected, rtol=1e-6, atol=1e-9)


# ---- finite-length drag ----------------------------------------------------------------------------------------------
def test_finite_length_drag_factors_follow_the_table():
    assert finite_cylinder_drag_ratio(10.0) == pytest.approx(0.82 / 1.2)
    assert finite_cylinder_drag_ratio(1.0) == pytest.approx(0.64 / 1.2)
    assert finite_cylinder_drag_ratio(0.5) == pytest.approx(0.64 / 1.2)
    assert finite_cylinder_drag_ratio(1e6) == pytest.approx(1.0, abs=1e-5)
    ratios = [finite_cylinder_drag_ratio(x) for x in np.geomspace(1.0, 1000.0, 200)]
    assert np.all(np.diff(ratios) >= 0.0)                                    # longer is closer to 2-D
    assert finite_length_drag_factors(ArmParams()) == pytest.approx((0.6978, 0.6833), abs=1e-4)


def test_finite_length_drag_is_the_plants_and_lowers_the_drag():
    env = gym.make("UWManip-Track-v0", disturbance=DisturbanceConfig(finite_length_drag=True))
    env.reset(seed=0)
    plant = env.unwrapped.plant
    assert plant.params.drag_factors == finite_length_drag_factors(ArmParams())
    assert env.unwrapped.nominal_model.params.drag_factors == (1.0, 1.0)
    q, qd = np.array([0.2, 0.3, 0.8]), np.array([0.0, 1.0, -0.5])
    ratio = plant.damping_torque(q, qd)[1:] / env.unwrapped.nominal_model.damping_torque(q, qd)[1:]
    assert np.all((ratio > 0.6) & (ratio < 0.75))


# ---- the "ocean" profile ----------------------------------------------------------------------------------------
def test_every_ocean_effect_is_off_in_the_other_profiles():
    for name in ("none", "paper", "rough"):
        p = PROFILES[name]
        assert p.lift_coefficient == 0.0 and p.wave_height == 0.0 and not p.finite_length_drag, name
        assert p.payload_density == 0.0 and not any(p.joint_coulomb_friction) and not any(p.joint_viscous_friction)
    assert OCEAN.lift_coefficient > 0 and OCEAN.wave_height > 0 and OCEAN.finite_length_drag
    assert OCEAN.payload_density > 0 and all(OCEAN.joint_coulomb_friction) and all(OCEAN.joint_viscous_friction)


@pytest.mark.parametrize("env_id", ["UWManip-Position-v0", "UWManip-Track-v0"])
def test_ocean_episodes_run_in_space_and_differ_from_paper(env_id):
    from baselines import TSMCDOB

    from uwmanip_gym.rollout import run_episode

    env = gym.make(env_id, disturbance="ocean")
    tr = run_episode(env, TSMCDOB.from_env(env), seed=2)
    assert not tr["diverged"] and np.all(np.isfinite(tr["q"]))
    paper = run_episode(gym.make(env_id, disturbance="paper"), TSMCDOB.from_env(env), seed=2)
    assert np.max(np.abs(tr["tau_dis"] - paper["tau_dis"])) > 0.1
    assert np.max(np.abs(tr["current"] - paper["current"])) > 0.01         # the waves move the water


def test_ocean_single_and_vector_env_are_bit_equal():
    venv = gym.make_vec("UWManip-Track-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        disturbance="ocean")
    obs_v, _ = venv.reset(seed=[4, 5, 6])
    env = gym.make("UWManip-Track-v0", disturbance="ocean")
    obs_s, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs_v[1], obs_s)
    rng = np.random.default_rng(0)
    for _ in range(120):
        a = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
        obs_v, *_, infos = venv.step(a)
        obs_s, *_, info = env.step(a[1])
        np.testing.assert_array_equal(obs_v[1], obs_s)
        np.testing.assert_array_equal(infos["tau_dis"][1], info["tau_dis"])


def test_scaled_zero_ocean_is_no_disturbance():
    zero = OCEAN.scaled(0.0)
    assert not zero.finite_length_drag and zero.wave_height == 0 and zero.lift_coefficient == 0
    env = gym.make("UWManip-Track-v0", disturbance=zero)
    env.reset(seed=1)
    assert env.unwrapped.plant.params == ArmParams()
    for _ in range(50):
        *_, info = env.step(np.full(3, 0.2))
    assert np.max(np.abs(info["tau_dis"])) < 1e-9

"""Tests of the disturbances: the undisturbed plant against independent integrations, the lumped disturbance,
the payload event, common random numbers, DisturbanceConfig and the Gauss-Markov current."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

from uwmanip_gym import PAPER_POSITIONING, PROFILES, ArmModel, ArmParams, DisturbanceConfig
from uwmanip_gym.envs import UWManipEnv

AIR = ArmParams(fluid_density=0.0)
Q0 = np.array([0.5, -0.8, 1.8])          # start of the positioning task (at rest)


def rk4_reference(model, q, qd, tau, duration, h):
    """Own fixed-step RK4 of model.forward_dynamics (independent of the env's integrator)."""
    x = np.concatenate([q, qd]).astype(float)
    n = int(round(duration / h))

    def f(x):
        return np.concatenate([x[3:], model.forward_dynamics(x[:3], x[3:], tau)])

    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:3], x[3:]


def run_env(env, seed, actions):
    obs, info = env.reset(seed=seed)
    infos = [{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in info.items()}]
    observations = [obs.copy()]
    plants = [env.unwrapped.plant.params]
    for a in actions:
        obs, _, terminated, _, info = env.step(a)
        assert not terminated
        infos.append({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in info.items()})
        observations.append(obs.copy())
        plants.append(env.unwrapped.plant.params)
    return np.array(observations), infos, plants


def stack(infos, key):
    return np.array([i[key] for i in infos])


# ---- the undisturbed arm in air --------------------------------------------------------------------------------------
def test_air_no_disturbance_single_step_matches_own_rk4():
    env = gym.make("UWManip-Position-v0", params=AIR, disturbance="none")
    obs, info = env.reset(seed=0)
    assert np.array_equal(info["q"], Q0) and np.all(info["qd"] == 0)
    assert np.all(info["current"] == 0.0)
    assert np.max(np.abs(info["tau_dis"])) < 1e-9
    assert env.unwrapped.plant.params == AIR         # plant == nominal: no uncertainty drawn
    obs, _, _, _, info = env.step(np.zeros(3))
    q_ref, qd_ref = rk4_reference(ArmModel(AIR), Q0, np.zeros(3), np.zeros(3), 0.01, 1e-4)
    assert np.max(np.abs(info["q"] - q_ref)) < 1e-6
    assert np.max(np.abs(info["qd"] - qd_ref)) < 1e-5
    assert np.max(np.abs(info["q"] - Q0)) > 1e-3        # it did move (gravity), so the comparison means something
    assert np.all(info["current"] == 0.0)
    assert np.max(np.abs(info["tau_dis"])) < 1e-9

    # with torque too (a non-zero action, no noise): the same comparison
    env.reset(seed=0)
    a = np.array([0.3, -0.5, 0.7])
    _, _, _, _, info = env.step(a)
    tau = a * np.array(AIR.torque_limits)
    q_ref, qd_ref = rk4_reference(ArmModel(AIR), Q0, np.zeros(3), tau, 0.01, 1e-4)
    assert np.max(np.abs(info["q"] - q_ref)) < 1e-6
    assert np.max(np.abs(info["qd"] - qd_ref)) < 1e-5


def test_air_free_fall_one_second_converged():
    """1 s of free fall in air: the env at dt 0.01 with its default substeps vs converged references."""
    env = UWManipEnv("position", params=AIR, disturbance="none")
    assert env.dt == 0.01 and env.substeps == 2
    _, info = env.reset(seed=3)
    model = ArmModel(AIR)
    e0 = model.kinetic_energy(info["q"], info["qd"]) + model.potential_energy(info["q"])
    tau_dis_max = 0.0
    for _ in range(100):
        _, _, terminated, _, info = env.step(np.zeros(3))
        assert not terminated
        assert np.all(info["current"] == 0.0)
        tau_dis_max = max(tau_dis_max, float(np.max(np.abs(info["tau_dis"]))))
    assert info["t"] == pytest.approx(1.0)
    q_env = info["q"].copy()
    assert tau_dis_max < 1e-9

    # reference 1: the same env with a 160x finer integration step
    fine = UWManipEnv("position", params=AIR, disturbance="none", dt=0.0005, substeps=8)
    _, finfo = fine.reset(seed=3)
    for _ in range(2000):
        _, _, terminated, _, finfo = fine.step(np.zeros(3))
        assert not terminated
    assert finfo["t"] == pytest.approx(1.0)
    # reference 2: own RK4 with tiny steps
    q_rk, qd_rk = rk4_reference(model, Q0, np.zeros(3), np.zeros(3), 1.0, 2e-4)
    assert np.max(np.abs(finfo["q"] - q_rk)) < 1e-8          # the two references agree (converged)
    assert np.max(np.abs(q_env - q_rk)) < 1e-5
    assert np.max(np.abs(q_env - Q0)) > 0.5                  # a large motion, not a trivial one
    # yaw has no torque about z and starts at rest: it stays put
    assert q_env[0] == pytest.approx(Q0[0], abs=1e-12)
    # no damping in air: the energy is conserved
    e1 = model.kinetic_energy(info["q"], info["qd"]) + model.potential_energy(info["q"])
    assert e1 == pytest.approx(e0, abs=1e-6 * max(1.0, abs(e0)))


# ---- lumped disturbance and the drawn plant --------------------------------------------------------------------------
def test_no_disturbance_in_water_tau_dis_zero():
    env = gym.make("UWManip-Track-v0", disturbance="none")
    obs, info = env.reset(seed=1)
    assert env.unwrapped.plant.params == env.unwrapped.params
    rng = np.random.default_rng(0)
    worst = float(np.max(np.abs(info["tau_dis"])))
    for _ in range(200):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 3))
        worst = max(worst, float(np.max(np.abs(info["tau_dis"]))))
        assert np.all(info["current"] == 0.0)
        assert info["payload_mass"] == 0.0
    assert worst < 1e-9
    assert np.max(np.abs(info["qd"])) > 0.1      # the arm moved in water (drag acts), yet no disturbance


@pytest.mark.parametrize("env_id", ["UWManip-Track-v0", "UWManip-Position-v0"])
@pytest.mark.parametrize("profile", ["paper", "rough"])
def test_disturbed_plant_differs_from_nominal(env_id, profile):
    env = gym.make(env_id, disturbance=profile)
    cfg = PROFILES[profile]
    nominal = env.unwrapped.nominal_model.params
    assert nominal == env.unwrapped.params == ArmParams()
    densities = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        plant = env.unwrapped.plant.params
        assert plant != nominal
        assert plant.masses != nominal.masses
        assert abs(plant.density / nominal.density - 1) <= cfg.mass_uncertainty + 1e-12
        for name in ("added_mass_coefficient", "drag_coefficient", "skin_friction_coefficient", "linear_damping"):
            assert abs(getattr(plant, name) / getattr(nominal, name) - 1) <= cfg.hydro_uncertainty + 1e-12
        assert cfg.payload_range[0] <= plant.payload_mass - nominal.payload_mass <= cfg.payload_range[1]
        assert plant.lengths == nominal.lengths and plant.radii == nominal.radii     # geometry known exactly
        assert info["payload_mass"] == plant.payload_mass
        densities.append(plant.density)
        mags = []
        for _ in range(30):
            _, _, _, _, info = env.step(np.zeros(3))
            mags.append(np.max(np.abs(info["tau_dis"])))
        assert np.mean(mags) > 0.05, f"tau_dis is ~0 under {profile!r}: {np.mean(mags)}"
    assert len(set(densities)) == len(densities)                  # every seed draws its own plant


def test_payload_changes_once_in_track_episode_under_paper():
    cfg = PROFILES["paper"]
    counterfactual = dataclasses.replace(cfg, payload_change_probability=0.0)
    for seed in range(4):
        _, infos, plants = run_env(gym.make("UWManip-Track-v0", disturbance="paper"), seed, [np.zeros(3)] * 700)
        _, infos0, plants0 = run_env(gym.make("UWManip-Track-v0", disturbance=counterfactual), seed,
                                     [np.zeros(3)] * 700)
        pm = stack(infos, "payload_mass")
        changes = np.flatnonzero(np.diff(pm)) + 1
        assert len(changes) == 1, f"seed {seed}: payload changes at steps {changes}"
        k = int(changes[0])
        t_event = infos[k]["t"]
        assert cfg.payload_change_window[0] <= t_event <= cfg.payload_change_window[1] + 0.01
        added = pm[k] - pm[k - 1]
        assert cfg.payload_change_mass[0] <= added <= cfg.payload_change_mass[1]
        # the plant seen through env.plant changes at the same record, by the payload only
        assert plants[k - 1] == plants[0] and plants[k] == plants[-1] and plants[k] != plants[k - 1]
        assert plants[k].payload_mass == pm[k]
        assert dataclasses.replace(plants[k], payload_mass=plants[k - 1].payload_mass) == plants[k - 1]
        # without the event the episode is identical up to the event ...
        assert np.all(stack(infos0, "payload_mass") == pm[0])
        assert np.array_equal(stack(infos, "q")[:k + 1], stack(infos0, "q")[:k + 1])   # state at k: old plant
        td, td0 = stack(infos, "tau_dis"), stack(infos0, "tau_dis")
        # ... and tau_dis jumps at the first record after a step driven by the new plant. tau_dis is the left
        # limit at t_k (the plant, torque and current of the step that ended at t_k, see _env_kernel._observe),
        # so at record k it is still the old plant's and the jump shows at record k + 1.
        assert np.array_equal(td[:k + 1], td0[:k + 1])
        jump = np.linalg.norm(td[k + 1] - td0[k + 1])
        assert jump > 0.02, f"seed {seed}: tau_dis jump at the payload event only {jump}"


NOISE_FREE_PAPER = dataclasses.replace(PROFILES["paper"], torque_noise_std=0.0)


def _hold(env, info, gain=20.0):
    """A crude PD + nominal gravity feed-forward towards q_ref (keeps the arm still so tau_dis stays smooth)."""
    model = env.unwrapped.nominal_model
    tau = model.gravity_vector(info["q"]) + gain * (info["q_ref"] - info["q"]) - 5.0 * info["qd"]
    return np.clip(tau / np.array(env.unwrapped.torque_limits), -1, 1)


def test_tau_dis_jump_at_payload_event_noise_free():
    """Without torque noise, tau_dis is smooth except at the payload event, where it jumps."""
    env = gym.make("UWManip-Position-v0", disturbance=NOISE_FREE_PAPER)
    for seed in range(3):
        _, info = env.reset(seed=seed)
        tds, pms = [info["tau_dis"].copy()], [info["payload_mass"]]
        for _ in range(500):
            _, _, terminated, _, info = env.step(_hold(env, info))
            assert not terminated
            tds.append(info["tau_dis"].copy())
            pms.append(info["payload_mass"])
        tds, pms = np.array(tds), np.array(pms)
        k = int(np.flatnonzero(np.diff(pms))[0]) + 1
        diffs = np.linalg.norm(np.diff(tds, axis=0), axis=1)        # diffs[j] = |tau_dis[j+1] - tau_dis[j]|
        jump = diffs[k]                                             # between records k and k + 1 (left limit)
        others = np.delete(diffs, [k])[5:]                          # leave out the first transient steps
        assert jump > 5 * np.median(others), (seed, jump, np.median(others))
        assert jump > 0.1
        assert jump >= others.max(), "the payload jump should be the largest change of tau_dis"


@pytest.mark.parametrize("env_id", ["UWManip-Track-v0", "UWManip-Position-v0"])
def test_tau_dis_matches_model_api(env_id):
    """tau_dis recomputed through the public ArmModel API from info alone:

    tau_dis(k) = M_nom qdd + C_nom qd + D_nom(qd, still water) + G_nom - tau, with qdd the true plant's
    acceleration at (q_k, qd_k) under the torque and the current of the step that ended at t_k."""
    env = gym.make(env_id, disturbance=NOISE_FREE_PAPER)
    nominal = env.unwrapped.nominal_model
    _, info = env.reset(seed=21)
    prev_plant, prev_current = env.unwrapped.plant, info["current"].copy()
    worst, crossed = 0.0, False
    rng = np.random.default_rng(0)
    for k in range(1, 450):
        a = np.clip(_hold(env, info) + rng.normal(0, 0.05, 3), -1, 1)
        _, _, terminated, _, info = env.step(a)
        assert not terminated
        qdd = prev_plant.forward_dynamics(info["q"], info["qd"], info["tau"], current=prev_current)
        expected = nominal.inverse_dynamics(info["q"], info["qd"], qdd) - info["tau"]
        err = np.max(np.abs(info["tau_dis"] - expected))
        worst = max(worst, err)
        assert err < 1e-8 * max(1.0, np.max(np.abs(expected))), (k, info["tau_dis"], expected)
        crossed |= env.unwrapped.plant is not prev_plant
        prev_plant, prev_current = env.unwrapped.plant, info["current"].copy()
    assert crossed, "the payload event should happen within the run"


# ---- common random numbers -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["UWManip-Track-v0", "UWManip-Position-v0"])
@pytest.mark.parametrize("profile", ["paper", "rough"])
def test_common_random_numbers_across_policies(env_id, profile):
    n = 400
    acts_a = np.random.default_rng(1).uniform(-1, 1, (n, 3))
    acts_b = np.zeros((n, 3))
    obs_a, inf_a, plants_a = run_env(gym.make(env_id, disturbance=profile), 2024, acts_a)
    obs_b, inf_b, plants_b = run_env(gym.make(env_id, disturbance=profile), 2024, acts_b)
    # the trajectories really differ
    assert np.max(np.abs(stack(inf_a, "q") - stack(inf_b, "q"))) > 0.1
    # but the exogenous signals are identical at every step
    assert np.array_equal(stack(inf_a, "current"), stack(inf_b, "current"))
    assert np.array_equal(stack(inf_a, "payload_mass"), stack(inf_b, "payload_mass"))
    assert plants_a == plants_b
    assert len(set(plants_a)) == 2                          # the payload event happened in the window
    # sensor noise: obs - true state is the same realisation (up to the float32 rounding of obs)
    for name, sl in (("q", slice(0, 3)), ("qd", slice(3, 6))):
        na = obs_a[:, sl] - stack(inf_a, name)
        nb = obs_b[:, sl] - stack(inf_b, name)
        scale = np.maximum(np.abs(stack(inf_a, name)), np.abs(stack(inf_b, name)))
        assert np.all(np.abs(na - nb) <= 2 * np.finfo(np.float32).eps * np.maximum(scale, 1.0)), name
        assert np.std(na) > 1e-4                            # the noise is there
    # and a different seed gives different exogenous signals
    obs_c, inf_c, plants_c = run_env(gym.make(env_id, disturbance=profile), 2025, acts_a)
    assert not np.array_equal(stack(inf_a, "current"), stack(inf_c, "current"))
    assert plants_a[0] != plants_c[0]
    nc = obs_c[:, :3] - stack(inf_c, "q")
    assert np.std(nc - (obs_a[:, :3] - stack(inf_a, "q"))) > 1e-4


# ---- DisturbanceConfig -----------------------------------------------------------------------------------------------
SCALAR_FIELDS = ("current_speed", "current_std", "current_vertical_std", "current_time_constant", "mass_uncertainty",
                 "hydro_uncertainty", "payload_change_probability", "torque_noise_std", "q_noise_std",
                 "qd_noise_std", "friction_uncertainty", "payload_density", "lift_coefficient", "strouhal_number",
                 "wave_height", "wave_period", "wave_peak_enhancement", "wave_depth")


@pytest.mark.parametrize("name", SCALAR_FIELDS)
def test_config_rejects_negative_and_non_finite(name):
    with pytest.raises(ValueError):
        DisturbanceConfig(**{name: -0.1})
    with pytest.raises(ValueError):
        DisturbanceConfig(**{name: float("nan")})
    with pytest.raises(ValueError):
        DisturbanceConfig(**{name: float("inf")})


@pytest.mark.parametrize("kwargs", [
    {"payload_range": (0.5, 0.1)},
    {"payload_range": (-0.2, 0.5)},
    {"payload_range": (0.0, float("nan"))},
    {"payload_change_window": (4.0, 1.0)},
    {"payload_change_mass": (0.8, 0.3)},
    {"payload_change_mass": (0.0, float("inf"))},
    {"mass_uncertainty": 1.0},
    {"mass_uncertainty": 1.5},
    {"hydro_uncertainty": 1.0},
    {"current_time_constant": 0.0},
    {"payload_change_probability": 1.01},
    {"friction_uncertainty": 1.0},
    {"joint_coulomb_friction": (0.1, -0.1, 0.0)},
    {"joint_viscous_friction": (0.1,) * 9},
    {"joint_viscous_friction": ()},
    {"joint_coulomb_friction": (0.1, float("nan"), 0.0)},
    {"strouhal_number": 0.0},
    {"wave_depth": 0.0},
    {"wave_period": 0.5},
    {"wave_peak_enhancement": 0.9},
    {"lift_coefficient": 2.5},
    {"wave_height": 31.0},
], ids=str)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        DisturbanceConfig(**kwargs)


def test_the_paper_arm_needs_three_values_of_per_joint_friction():
    config = DisturbanceConfig(joint_viscous_friction=(0.1, 0.2))          # one per joint: valid for a 2-joint arm
    with pytest.raises(ValueError, match="joint_viscous_friction has 2 values, but the paper's arm has 3 joints"):
        gym.make("UWManip-Track-v0", disturbance=config)
    gym.make("UWManip-Track-v0", disturbance=DisturbanceConfig(joint_viscous_friction=(0.0,) * 5))   # zeros: none


@pytest.mark.parametrize("kwargs", [{"finite_length_drag": 1}, {"finite_length_drag": "yes"},
                                    {"joint_coulomb_friction": 0.5}, {"lift_coefficient": True}], ids=str)
def test_config_refuses_values_of_the_wrong_kind(kwargs):
    with pytest.raises(TypeError, match=next(iter(kwargs))):
        DisturbanceConfig(**kwargs)


def test_config_scales_the_ocean_magnitudes_and_keeps_the_laws():
    ocean = PROFILES["ocean"]
    half = ocean.scaled(0.5)
    assert half.joint_coulomb_friction == pytest.approx(tuple(0.5 * x for x in ocean.joint_coulomb_friction))
    assert half.wave_height == pytest.approx(0.5 * ocean.wave_height)
    assert half.lift_coefficient == pytest.approx(0.5 * ocean.lift_coefficient)
    assert half.friction_uncertainty == pytest.approx(0.5 * ocean.friction_uncertainty)
    for keep in ("wave_period", "wave_depth", "wave_peak_enhancement", "strouhal_number", "payload_density",
                 "finite_length_drag"):
        assert getattr(half, keep) == getattr(ocean, keep), keep
    big = ocean.scaled(7.0)                           # capped so that the config stays valid
    assert big.lift_coefficient == 2.0 and big.friction_uncertainty == 0.95
    assert DisturbanceConfig(wave_height=20.0).scaled(2.0).wave_height == 30.0


def test_unbounded_drawn_friction_is_refused_at_construction():
    with pytest.raises(ValueError, match="coulomb_friction"):
        gym.make("UWManip-Track-v0", disturbance=DisturbanceConfig(joint_coulomb_friction=(9e3, 0.0, 0.0),
                                                                   friction_uncertainty=0.5))


def test_config_accepts_edge_values():
    c = DisturbanceConfig(mass_uncertainty=0.99, hydro_uncertainty=0.0, payload_change_probability=1.0,
                          payload_change_mass=(-0.5, -0.1), payload_range=[0.2, 0.2])
    assert c.payload_range == (0.2, 0.2) and isinstance(c.payload_range, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.current_speed = 1.0          # type: ignore[misc]


def test_config_scaled():
    paper = PROFILES["paper"]
    double = paper.scaled(2.0)
    assert double.current_speed == pytest.approx(2 * paper.current_speed)
    assert double.current_std == pytest.approx(2 * paper.current_std)
    assert double.torque_noise_std == pytest.approx(2 * paper.torque_noise_std)
    assert double.payload_change_mass == pytest.approx(tuple(2 * x for x in paper.payload_change_mass))
    assert double.mass_uncertainty == pytest.approx(0.2)
    assert double.current_time_constant == paper.current_time_constant
    assert double.payload_change_window == paper.payload_change_window
    assert double.payload_change_probability == paper.payload_change_probability
    assert paper.scaled(10.0).hydro_uncertainty < 1.0        # capped so that the config stays valid
    assert paper.scaled(1.0) == paper
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            paper.scaled(bad)


@pytest.mark.parametrize("profile", ["paper", "rough"])
@pytest.mark.parametrize("env_id", ["UWManip-Track-v0", "UWManip-Position-v0"])
def test_scaled_zero_is_no_disturbance(profile, env_id):
    zero = PROFILES[profile].scaled(0.0)
    acts = np.random.default_rng(3).uniform(-1, 1, (300, 3))
    obs_z, inf_z, plants_z = run_env(gym.make(env_id, disturbance=zero), 9, acts)
    obs_n, inf_n, plants_n = run_env(gym.make(env_id, disturbance="none"), 9, acts)
    assert all(p == ArmParams() for p in plants_z)
    for key in ("q", "qd", "current", "payload_mass", "q_ref"):
        assert np.array_equal(stack(inf_z, key), stack(inf_n, key)), key
    assert np.max(np.abs(stack(inf_z, "tau_dis"))) < 1e-9
    assert np.array_equal(obs_z, obs_n)
    # and the unscaled profile is really different
    obs_p, _, _ = run_env(gym.make(env_id, disturbance=profile), 9, acts)
    assert not np.allclose(obs_p, obs_n)


LAW_FIELDS = ("current_time_constant", "strouhal_number", "wave_period", "wave_peak_enhancement", "wave_depth")


def test_none_profile_is_all_zero():
    none = PROFILES["none"]
    for name in SCALAR_FIELDS:
        if name not in LAW_FIELDS:                   # a law's shape, not a magnitude: it is not a source
            assert getattr(none, name) == 0.0, name
    assert none.payload_range == (0.0, 0.0)
    assert not none.finite_length_drag and not any(none.joint_coulomb_friction + none.joint_viscous_friction)


# ---- the Gauss-Markov ocean current ----------------------------------------------------------------------------------
def test_mean_current_speed_and_heading():
    """With the fluctuation off, the current is the constant mean: horizontal, |v| = current_speed, random heading."""
    cfg = dataclasses.replace(PROFILES["paper"], current_std=0.0, current_vertical_std=0.0)
    env = gym.make("UWManip-Track-v0", disturbance=cfg)
    headings = []
    for seed in range(40):
        _, info = env.reset(seed=seed)
        v0 = info["current"].copy()
        for _ in range(20):
            _, _, _, _, info = env.step(np.zeros(3))
        assert np.allclose(info["current"], v0, atol=1e-12)
        assert v0[2] == 0.0
        assert np.hypot(v0[0], v0[1]) == pytest.approx(cfg.current_speed, rel=1e-12)
        headings.append(math.atan2(v0[1], v0[0]))
    headings = np.array(headings)
    # roughly uniform headings: the mean resultant length of 40 uniform angles is small
    assert abs(np.mean(np.exp(1j * headings))) < 0.4
    assert np.ptp(headings) > math.pi


@pytest.mark.parametrize("T", [0.2, 1.0])
def test_gauss_markov_current_statistics(T):
    std_h, std_v, dt = 0.1, 0.03, 0.01
    cfg = DisturbanceConfig(current_std=std_h, current_vertical_std=std_v, current_time_constant=T)
    env = UWManipEnv(dataclasses.replace(PAPER_POSITIONING, duration=3000.0), disturbance=cfg, dt=dt)
    env.reset(seed=12)
    n = 120_000 if T < 0.5 else 300_000
    v = np.empty((n, 3))
    zero = np.zeros(3)
    for k in range(n):
        _, _, terminated, _, info = env.step(zero)
        assert not terminated
        v[k] = info["current"]
    # effective number of independent samples ~ n dt / (2 T)
    n_eff = n * dt / (2 * T)
    tol = 4.0 / math.sqrt(n_eff)
    emp = v.std(axis=0)
    assert emp[:2] == pytest.approx([std_h, std_h], rel=tol)
    assert emp[2] == pytest.approx(std_v, rel=tol)
    assert np.all(np.abs(v.mean(axis=0)) < 4 * np.array([std_h, std_h, std_v]) / math.sqrt(n_eff))
    for lag in (1, 10, int(T / dt)):
        expected = math.exp(-lag * dt / T)
        for i in range(3):
            r = np.corrcoef(v[:-lag, i], v[lag:, i])[0, 1]
            assert r == pytest.approx(expected, abs=max(0.01, 3.0 / math.sqrt(n_eff))), (lag, i, r, expected)
    # the three components are independent
    c = np.corrcoef(v.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 4 / math.sqrt(n_eff))


def test_current_initial_state_is_stationary_paper():
    """The current at reset is drawn from the stationary law: across seeds, std ~ current_std around the mean."""
    cfg = dataclasses.replace(PROFILES["paper"], current_speed=0.0)
    env = gym.make("UWManip-Track-v0", disturbance=cfg)
    v0 = []
    for seed in range(600):
        _, info = env.reset(seed=seed)
        v0.append(info["current"].copy())
    v0 = np.array(v0)
    tol = 4.0 / math.sqrt(2 * len(v0))
    assert v0[:, :2].std(axis=0) == pytest.approx([cfg.current_std] * 2, rel=tol)
    assert v0[:, 2].std() == pytest.approx(cfg.current_vertical_std, rel=tol)
    assert np.all(np.abs(v0.mean(axis=0)) < 4 * np.array([0.1, 0.1, 0.03]) / math.sqrt(len(v0)))


def test_torque_noise_statistics():
    """Actuator noise enters as torque: in air with a perfect model, tau_dis is exactly the torque noise."""
    cfg = DisturbanceConfig(torque_noise_std=0.5)
    env = UWManipEnv(dataclasses.replace(PAPER_POSITIONING, duration=30.0), params=AIR, disturbance=cfg)
    env.reset(seed=0)
    tds = []
    for _ in range(3000):
        _, _, terminated, _, info = env.step(np.zeros(3))
        assert not terminated
        tds.append(info["tau_dis"].copy())
    tds = np.array(tds)
    assert tds.std(axis=0) == pytest.approx([0.5] * 3, rel=0.06)
    assert np.all(np.abs(tds.mean(axis=0)) < 0.05)
    # white: no lag-1 correlation
    for i in range(3):
        assert abs(np.corrcoef(tds[:-1, i], tds[1:, i])[0, 1]) < 0.08

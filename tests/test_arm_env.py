"""The env of any arm (uwmanip_gym.envs.ArmEnv) and the Alpha 5 ids: the paper env's contracts for n joints, the
physics it steps (the chain kernel, as SerialArmModel), the disturbances scaled to the arm, the vector env."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uwmanip_gym
from uwmanip_gym import registry
from uwmanip_gym.arm_episode import PAPER_REACH, PAPER_TORQUE_LIMITS, arm_disturbance, arm_reach
from uwmanip_gym.arms import SerialArmModel, alpha5, paper_arm
from uwmanip_gym.arms.tasks import ArmSetpoint
from uwmanip_gym.disturbances import PROFILES, DisturbanceConfig
from uwmanip_gym.envs import ArmEnv
from uwmanip_gym.params import ArmParams

ALPHA5_IDS = registry.env_ids("alpha5")


def test_the_alpha5_ids_are_registered_with_the_arm_env():
    assert ALPHA5_IDS == ("UWManip-Alpha5-Position-v0", "UWManip-Alpha5-Track-v0")
    for env_id in ALPHA5_IDS:
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, ArmEnv)
        assert env.action_space.shape == (4,)
        assert env.observation_space.shape == (20,)                     # q, qd, q_ref, qd_ref, qdd_ref: 4 each
        assert env.unwrapped.obs_layout.n_joints == 4
        assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps


@pytest.mark.parametrize("env_id", ALPHA5_IDS)
def test_gymnasium_env_checker_passes(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)


def test_paper_constants_are_the_paper_arms():
    p = ArmParams()
    assert PAPER_TORQUE_LIMITS == tuple(p.torque_limits)
    assert PAPER_REACH == pytest.approx(p.lengths[1] + p.lengths[2])
    assert arm_reach(paper_arm()) == pytest.approx(PAPER_REACH)


def test_named_profiles_are_scaled_to_the_arm():
    spec = alpha5()
    paper, scaled = PROFILES["ocean"], arm_disturbance(PROFILES["ocean"], spec)
    load = (9.0 / arm_reach(spec)) / (40.0 / 0.7)
    assert scaled.payload_range == pytest.approx(tuple(load * x for x in paper.payload_range))
    assert scaled.payload_change_mass == pytest.approx(tuple(load * x for x in paper.payload_change_mass))
    assert scaled.torque_noise_std == pytest.approx(paper.torque_noise_std * 9.0 / (70.0 / 3.0))
    assert scaled.joint_coulomb_friction == pytest.approx((0.025 * 9.0,) * 4)
    assert scaled.joint_viscous_friction == pytest.approx((0.005 * 9.0,) * 4)
    assert not scaled.finite_length_drag
    for name in ("current_speed", "current_std", "q_noise_std", "mass_uncertainty", "hydro_uncertainty",
                 "wave_height", "lift_coefficient"):
        assert getattr(scaled, name) == getattr(paper, name)
    # on the paper's own arm the scaling changes nothing but the drag flag
    same = arm_disturbance(paper, paper_arm())
    assert same.payload_range == pytest.approx(paper.payload_range)
    assert same.joint_coulomb_friction == pytest.approx(paper.joint_coulomb_friction)
    env = gym.make("UWManip-Alpha5-Track-v0", disturbance="ocean").unwrapped
    assert env.disturbance == scaled


def test_bad_arguments_are_rejected_clearly():
    with pytest.raises(ValueError, match="task"):
        gym.make("UWManip-Alpha5-Track-v0", task="swim")
    with pytest.raises(TypeError, match="arm must be None or an ArmSpec"):
        gym.make("UWManip-Alpha5-Track-v0", arm=ArmParams())
    with pytest.raises(ValueError, match="joint_coulomb_friction has 3 values, but the arm 'reach_alpha5' has 4 joints"):
        gym.make("UWManip-Alpha5-Track-v0", disturbance=DisturbanceConfig(joint_coulomb_friction=(1.0, 1.0, 1.0)))
    with pytest.raises(ValueError, match="finite_length_drag"):
        gym.make("UWManip-Alpha5-Track-v0", disturbance=DisturbanceConfig(finite_length_drag=True))
    env = gym.make("UWManip-Alpha5-Position-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))


@pytest.mark.parametrize("env_id", ALPHA5_IDS)
def test_the_same_seed_gives_the_same_episode_and_disturbances_ignore_the_actions(env_id):
    def run(scale):
        env = gym.make(env_id)
        obs, info = env.reset(seed=7)
        rows = [obs]
        currents = [info["current"].copy()]
        for k in range(60):
            a = scale * np.sin(0.1 * k + np.arange(4))
            obs, r, term, trunc, info = env.step(a.astype(np.float32))
            rows.append(obs)
            currents.append(info["current"].copy())
        return np.array(rows), np.array(currents)
    a1, c1 = run(0.5)
    a2, c2 = run(0.5)
    b, cb = run(-0.3)
    assert a1.tobytes() == a2.tobytes()
    assert np.array_equal(c1, cb)                   # the water does not depend on the policy
    assert not np.array_equal(a1, b)


def _nominal_run(spec, steps=50, seed=3, amplitude=0.6):
    """The env without disturbances on spec, under torques that move every joint: its states and torques."""
    task = ArmSetpoint(q0=(3.0, 1.5, 1.5, 3.0), qf=(3.2, 1.7, 1.4, 3.1))
    env = ArmEnv(task, arm=spec, disturbance="none", substeps=4)
    obs, info = env.reset(seed=seed)
    xs, taus = [np.concatenate([info["q"], info["qd"]])], []
    for k in range(steps):
        a = amplitude * np.sin(0.2 * k + np.arange(4))
        obs, r, term, trunc, info = env.step(a)
        xs.append(np.concatenate([info["q"], info["qd"]]))
        taus.append(info["tau"].copy())
    return env, np.array(xs), np.array(taus)


@pytest.mark.parametrize("friction", [False, True])
def test_the_env_steps_the_chain_kernel_of_the_spec(friction):
    """Without disturbances the env's plant is the nominal arm: its states are SerialArmModel.step's."""
    spec = alpha5(friction=friction)
    env, xs, taus = _nominal_run(spec, amplitude=1.2 if friction else 0.6)   # beyond the 6.58 N m of friction
    model = SerialArmModel(spec)
    x = xs[0].copy()
    for k, tau in enumerate(taus):
        x = model.step(x, tau, dt=env.dt, nsub=4)
        np.testing.assert_allclose(x, xs[k + 1], rtol=0, atol=1e-12)
    assert np.ptp(xs[:, :4], axis=0).min() > 1e-3                        # every joint moved


def test_the_lumped_disturbance_is_zero_when_the_plant_is_nominal():
    """tau_dis = M qdd + bias(still water) + F - tau: zero without disturbances on a frictionless arm (the
    friction of a stuck joint is not in the nominal sliding law), and equal to the model's on the true qdd."""
    spec = alpha5(friction=False)
    task = ArmSetpoint(q0=(3.0, 1.5, 1.5, 3.0), qf=(3.2, 1.7, 1.4, 3.1))
    env = ArmEnv(task, arm=spec, disturbance="none")
    env.reset(seed=0)
    worst = 0.0
    for k in range(40):
        *_, info = env.step(0.5 * np.cos(0.3 * k + np.arange(4)))
        worst = max(worst, np.abs(info["tau_dis"]).max())
    assert worst < 1e-11


def test_the_payload_event_changes_the_plant_and_is_reported():
    env = gym.make("UWManip-Alpha5-Position-v0").unwrapped
    env.reset(seed=1)
    draw = env._episode.draw
    assert draw.event_step < env.max_episode_steps
    masses = []
    for k in range(env.max_episode_steps):
        *_, info = env.step(np.zeros(4))
        masses.append(info["payload_mass"])
    assert masses[0] == pytest.approx(draw.plant_changes["payload_mass"])
    assert masses[-1] == pytest.approx(draw.payload_after_event)
    assert masses[-1] > masses[0]
    assert env.plant.spec.payload_mass == pytest.approx(draw.payload_after_event)


def test_randomized_tasks_differ_per_seed_and_start_at_their_reference():
    for env_id in ALPHA5_IDS:
        env = gym.make(env_id, randomize=True).unwrapped
        tasks = []
        for seed in (0, 1):
            obs, info = env.reset(seed=seed)
            task = env.episode_task
            tasks.append(task)
            start = task.q0 if isinstance(task, ArmSetpoint) else info["q_ref"]      # a path starts on itself
            np.testing.assert_allclose(info["q"], start, atol=1e-12)
        assert tasks[0] != tasks[1]


@pytest.mark.parametrize("env_id", ALPHA5_IDS)
@pytest.mark.parametrize("disturbance", ["paper", "ocean"])
def test_the_vector_env_equals_the_single_env_for_each_seed(env_id, disturbance):
    n, steps = 3, 40
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", disturbance=disturbance)
    obs_v, info_v = venv.reset(seed=[5, 9, 11])
    actions = np.stack([0.7 * np.sin(0.15 * k + np.arange(4 * n).reshape(n, 4)) for k in range(steps)])
    rows_v = [obs_v.copy()]
    for a in actions:
        obs_v, *_ = venv.step(a.astype(np.float32))
        rows_v.append(obs_v.copy())
    for i, seed in enumerate((5, 9, 11)):
        env = gym.make(env_id, disturbance=disturbance)
        obs, _ = env.reset(seed=seed)
        rows = [obs]
        for a in actions:
            obs, *_ = env.step(a[i].astype(np.float32))
            rows.append(obs)
        assert np.array(rows).tobytes() == np.array([r[i] for r in rows_v]).tobytes()
    assert set(info_v) >= {"q", "tau_dis", "ee_pos", "_q"} and info_v["q"].shape == (n, 4)


def test_ocean_physics_runs_and_stays_finite():
    env = gym.make("UWManip-Alpha5-Track-v0", disturbance="ocean")
    obs, info = env.reset(seed=4)
    rec = env.unwrapped._episode.record
    assert rec["exo"]["lifting"] and rec["exo"]["waves"]
    for k in range(100):
        obs, r, term, trunc, info = env.step(np.full(4, 0.1, dtype=np.float32))
        assert np.all(np.isfinite(obs)) and not term
    assert np.abs(info["current"]).max() > 0.0


def test_rendering_shows_the_arm():
    env = gym.make("UWManip-Alpha5-Track-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(4, dtype=np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20          # more than a blank canvas
    env.close()


def test_the_paper_arm_as_a_spec_runs_in_the_arm_env():
    """Any spec can be the arm (here the paper's, 3 joints, with its own set-point task)."""
    spec = paper_arm(ArmParams())
    task = ArmSetpoint(q0=(0.5, -0.8, 1.8), qf=(1.0, 0.3, 0.8))
    env = ArmEnv(task, arm=spec, disturbance="paper")
    obs, info = env.reset(seed=0)
    assert obs.shape == (15,) and env.action_space.shape == (3,)
    for _ in range(20):
        obs, *_ = env.step(np.zeros(3))
    assert np.all(np.isfinite(obs))
    assert dataclasses.is_dataclass(env.disturbance)


def test_env_ids_of_both_robots_are_in_the_package_list():
    assert set(ALPHA5_IDS) <= set(uwmanip_gym.ENV_IDS)

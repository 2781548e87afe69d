"""Tests of computed-torque control (baselines.ctc) and of the disturbance observer it shares with TSMC+DOB: the
law against its formula, tracking in ideal conditions, the observer's value under a payload, per-row state,
the tuner's optimum, and the registry."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from env_spy import EnvSpy

import uwmanip_gym
from baselines import CONTROLLERS, CTC, CTCDOB, TSMCDOB, CTCGains
from baselines import tune
from baselines.ctc import CTC_DOB_GAINS, CTC_GAINS
from baselines.tsmc_dob import DisturbanceObserver
from uwmanip_gym import PAPER_POSITIONING, DisturbanceConfig, SetpointTask
from uwmanip_gym import portable as pm
from uwmanip_gym.evaluation import run_episode

POS, TRK = (uwmanip_gym.registry.by_name(name).env_id for name in ("position", "track"))   # the paper's tasks
CLASSES = (CTC, CTCDOB)


def joint_error(trace) -> np.ndarray:
    return trace["q_ref"] - trace["q"]


def _random_parts(rng, n):
    return {"q": rng.uniform(-2, 2, (n, 3)), "qd": rng.uniform(-2, 2, (n, 3)), "q_ref": rng.uniform(-2, 2, (n, 3)),
            "qd_ref": rng.uniform(-1, 1, (n, 3)), "qdd_ref": rng.uniform(-1, 1, (n, 3))}


# ---- the law ----------------------------------------------------------------------------------------------------
def test_ctc_torque_is_inverse_dynamics_of_the_pd_corrected_reference_acceleration():
    env = gym.make(TRK)
    model = env.unwrapped.nominal_model
    gains = CTCGains(kp=(100.0, 200.0, 300.0), kd=(10.0, 20.0, 30.0))
    ctrl = CTC.from_env(env, gains)
    parts = _random_parts(np.random.default_rng(0), 5)
    tau = ctrl.torque(parts)
    kp, kd = np.array(gains.kp), np.array(gains.kd)
    for i in range(5):
        q, qd = parts["q"][i], parts["qd"][i]
        v = parts["qdd_ref"][i] + kd * (parts["qd_ref"][i] - qd) + kp * (parts["q_ref"][i] - q)
        n = model.coriolis_torque(q, qd) + model.damping_torque(q, qd) + model.gravity_vector(q)
        np.testing.assert_allclose(tau[i], model.mass_matrix(q) @ v + n, rtol=1e-13, atol=1e-12)
    # predict applies it as a normalised, clipped action (of the float32 observation)
    layout = env.unwrapped.obs_layout
    obs = layout.pack(**parts)
    action, _ = CTC.from_env(env, gains).predict(obs)
    tau32 = ctrl.torque(layout.unpack(obs))
    np.testing.assert_array_equal(action, np.clip(tau32 / env.unwrapped.torque_limits, -1, 1).astype(np.float32))
    assert np.any(np.abs(action) == 1.0) and np.any(np.abs(action) < 1.0)


def test_ctc_dob_is_ctc_minus_the_estimate_of_the_shared_observer():
    """Step by step on a disturbed episode: tau_CTC+DOB = tau_CTC - d_hat, with d_hat from an independent
    DisturbanceObserver fed the same measurements and the applied torques."""
    env = gym.make(TRK, disturbance="paper")
    u = env.unwrapped
    ctrl, plain = CTCDOB.from_env(env), CTC.from_env(env)
    dob = DisturbanceObserver(CTC_DOB_GAINS.alpha, u.dt)
    dob.reset_rows(1, np.ones(1, dtype=bool))
    obs, _ = env.reset(seed=3)
    for k in range(60):
        parts = {k_: np.atleast_2d(v) for k_, v in u.obs_layout.unpack(obs).items()}
        q, qd = parts["q"], parts["qd"]
        model = u.nominal_model
        d_hat = dob.update(model.mass_matrix(q).reshape(-1, 3, 3), model.bias_torque(q, qd), qd)
        action, _ = ctrl.predict(obs, episode_start=[k == 0])
        np.testing.assert_array_equal(ctrl.disturbance_estimate, d_hat)
        expected = np.clip((plain.torque(parts) - d_hat) / u.torque_limits, -1, 1)
        np.testing.assert_array_equal(action, expected.astype(np.float32)[0])
        dob.applied(expected * u.torque_limits)          # the applied torque, before the float32 action
        obs, *_ = env.step(action)
    assert np.abs(d_hat).max() > 0.1                 # the observer did estimate something


def test_tsmc_dob_with_the_shared_observer_acts_as_the_inline_observer_did():
    """TSMC+DOB's numbers did not change when its observer moved to DisturbanceObserver: the observer equations
    of eqs. (11)-(13) written out here give bit for bit the same actions over a disturbed episode (with the
    CPU-independent solve and power of uwmanip_gym.portable that the controller uses)."""
    env = gym.make(TRK, disturbance="paper")
    u = env.unwrapped
    ctrl = TSMCDOB.from_env(env)
    g = ctrl.gains
    obs, _ = env.reset(seed=1)
    z, tau_prev = None, np.zeros((1, 3))
    for k in range(100):
        parts = {k_: np.atleast_2d(v) for k_, v in u.obs_layout.unpack(obs).items()}
        q, qd = parts["q"], parts["qd"]
        M = u.nominal_model.mass_matrix(q).reshape(-1, 3, 3)
        n = u.nominal_model.bias_torque(q, qd)
        if z is None:
            z = -g.alpha * qd
        else:
            rhs = np.einsum("nij,nj->ni", M, z) + g.alpha * u.dt * (n - tau_prev - g.alpha * qd)
            z = pm.solve3(M + g.alpha * u.dt * np.eye(3), rhs, np.empty_like(rhs))
        d_hat = z + g.alpha * qd
        e, edot = parts["q_ref"] - q, parts["qd_ref"] - qd
        s = edot + np.asarray(g.gamma) * np.sign(e) * pm.power_array(np.abs(e), g.beta)
        v = parts["qdd_ref"] + g.ks * np.sign(s) * pm.power_array(np.abs(s), g.beta)
        tau = np.einsum("nij,nj->ni", M, v) + n - d_hat
        expected = np.clip(tau / u.torque_limits, -1.0, 1.0)
        action, _ = ctrl.predict(obs, episode_start=[k == 0])
        np.testing.assert_array_equal(action, expected.astype(np.float32)[0])
        np.testing.assert_array_equal(ctrl.disturbance_estimate, d_hat)
        tau_prev = expected * u.torque_limits
        obs, *_ = env.step(action)


def test_observer_parameters_are_checked():
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="alpha"):
            DisturbanceObserver(bad, 0.01)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt"):
            DisturbanceObserver(2.0, bad)


def test_alpha_zero_switches_the_observer_off():
    """TSMCDOBGains(alpha=0) is the ablation without the observer (tests/test_baselines.py): d_hat stays 0."""
    env = gym.make(TRK, disturbance="paper")
    for cls, gains in ((CTCDOB, CTCGains(kp=CTC_GAINS.kp, kd=CTC_GAINS.kd, alpha=0.0)),
                       (TSMCDOB, dataclasses.replace(TSMCDOB.default_gains, alpha=0.0))):
        tr = run_episode(env, cls.from_env(env, gains), seed=0)
        assert np.all(tr["estimate"] == 0.0)
    tr_off = run_episode(env, CTCDOB.from_env(env, CTCGains(kp=CTC_GAINS.kp, kd=CTC_GAINS.kd, alpha=0.0)), seed=0)
    np.testing.assert_array_equal(tr_off["tau"], run_episode(env, CTC.from_env(env), seed=0)["tau"])


# ---- ideal conditions and the observer's value ----------------------------------------------------------------
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_ctc_tracks_the_path_in_ideal_conditions(cls):
    env = gym.make(TRK, disturbance="none")
    tr = run_episode(env, cls.from_env(env), seed=0)
    assert not bool(tr["diverged"])
    e = joint_error(tr)
    assert np.sqrt(np.mean(e ** 2)) < 1e-4
    assert np.abs(e).max() < 1e-3


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_ctc_settles_the_positioning_task_in_ideal_conditions(cls):
    env = gym.make(POS, disturbance="none")
    tr = run_episode(env, cls.from_env(env), seed=0)
    e = np.abs(joint_error(tr))
    assert e[0].max() > 0.5
    assert e[tr["t"] >= 1.0].max() < 1e-3           # settled within a second: the tuned loop is fast


def test_the_observer_removes_ctcs_offset_under_an_unmodelled_payload():
    """Holding a pose with an unknown 0.5 kg payload: CTC keeps the offset M Kp^-1 of the payload's weight, the
    observer estimates that weight and CTC+DOB's offset vanishes."""
    task = SetpointTask(q0=PAPER_POSITIONING.qf, qf=PAPER_POSITIONING.qf, duration=3.0)
    env = gym.make(POS, task=task, disturbance=DisturbanceConfig(payload_range=(0.5, 0.5)))
    sse = {}
    for cls in CLASSES:
        tr = run_episode(env, cls.from_env(env), seed=0)
        sse[cls.name] = float(np.linalg.norm(joint_error(tr)[-50:], axis=1).mean())
    assert sse["CTC"] > 2e-4                          # a visible offset (Kp = 1585 1/s^2 is stiff, yet finite)
    assert sse["CTC+DOB"] < 0.05 * sse["CTC"]


# ---- per-row state ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_batched_predict_equals_row_by_row_with_a_row_restarting(cls):
    envs = [gym.make(TRK, disturbance="paper") for _ in range(3)]
    obs = [env.reset(seed=s)[0] for s, env in enumerate(envs)]
    batch = cls.from_env(envs[0])
    rows = [cls.from_env(env) for env in envs]
    for k in range(60):
        starts = np.array([k == 0, k in (0, 30), k == 0])      # row 1 restarts mid-way, alone
        if k == 30:
            obs[1] = envs[1].reset(seed=7)[0]
        a_batch, _ = batch.predict(np.stack(obs), episode_start=starts)
        for i in range(3):
            a_row, _ = rows[i].predict(obs[i], episode_start=[starts[i]])
            np.testing.assert_array_equal(a_batch[i], a_row)
        if cls is CTCDOB:
            np.testing.assert_array_equal(batch.disturbance_estimate[1], rows[1].disturbance_estimate[0])
        obs = [env.step(a)[0] for env, a in zip(envs, a_batch)]


def test_ctc_dob_episode_start_clears_the_observer():
    env = gym.make(TRK, disturbance="paper")
    ctrl = CTCDOB.from_env(env)

    def episode(first_start: bool):
        obs, _ = env.reset(seed=5)
        actions = []
        for k in range(40):
            a, _ = ctrl.predict(obs, episode_start=[first_start and k == 0])
            actions.append(a)
            obs, *_ = env.step(a)
        return np.array(actions)

    first = episode(True)
    np.testing.assert_array_equal(first, episode(True))
    assert not np.allclose(episode(False)[0], first[0], atol=1e-6)     # without the reset the estimate carries


# ---- gains, tuning, registry ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_invalid_ctc_gains_raise(bad):
    with pytest.raises(ValueError):
        CTCGains(kp=(1.0, bad, 1.0), kd=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError):
        CTCGains(kp=(1.0, 1.0, 1.0), kd=bad)
    with pytest.raises(ValueError):
        CTCGains(kp=(1.0, 1.0, 1.0), kd=(1.0, 1.0, 1.0), alpha=bad)
    with pytest.raises(TypeError):
        CTC.from_env(gym.make(POS), TSMCDOB.default_gains)


@pytest.fixture(scope="module")
def ideal_envs():
    return tune.ideal_envs()


@pytest.mark.parametrize("name, cls, frozen", [("ctc", CTC, CTC_GAINS), ("ctc_dob", CTCDOB, CTC_DOB_GAINS)])
def test_ctc_omega_is_the_tuners_optimum(ideal_envs, name, cls, frozen):
    grid = np.asarray(tune.CTC_GRID["omega"])
    omega = math.sqrt(frozen.kp[0])
    i = int(np.argmin(np.abs(grid - omega)))
    assert abs(grid[i] - omega) < 1e-3 * omega, f"omega = {omega} is not a grid point"
    assert tune.ctc_gains(float(grid[i])) == frozen
    assert 0 < i < len(grid) - 1                        # an interior optimum, not the edge of the grid
    best = tune.cost(cls, frozen, ideal_envs)
    assert math.isfinite(best)
    for j in (i - 1, i + 1):
        assert best <= tune.cost(cls, tune.ctc_gains(float(grid[j])), ideal_envs), f"omega = {grid[j]} is better"
    assert cls.default_gains == frozen


def test_ctc_is_registered_for_uwmanip_compare():
    from baselines import ALL_CONTROLLERS, MPC_CONTROLLERS

    assert CONTROLLERS["CTC"] is CTC and CONTROLLERS["CTC+DOB"] is CTCDOB
    assert {cls.name for cls in ALL_CONTROLLERS.values()} == set(ALL_CONTROLLERS)
    assert set(ALL_CONTROLLERS) == set(CONTROLLERS) | set(MPC_CONTROLLERS)
    assert not set(CONTROLLERS) & set(MPC_CONTROLLERS)          # the slow ones are opt-in
    assert CTC.batched and CTCDOB.batched
    assert not hasattr(CTC.from_env(gym.make(TRK)), "disturbance_estimate")   # no observer_error metric for CTC


@pytest.mark.parametrize("name", ["CTC", "CTC+DOB", "NMPC", "NMPC+DOB"])
def test_from_env_reads_only_public_design_data(name):
    from baselines import ALL_CONTROLLERS

    if name.startswith("NMPC"):
        pytest.importorskip("casadi")
    env = gym.make(TRK, disturbance="paper")
    env.reset(seed=0)
    spy = EnvSpy(env)
    ctrl = ALL_CONTROLLERS[name].from_env(spy)
    assert set(spy.read) <= {"nominal_model", "dt", "torque_limits", "obs_layout"}, spy.read
    action, _ = ctrl.predict(env.reset(seed=0)[0], episode_start=[True])
    assert np.all(np.isfinite(action))

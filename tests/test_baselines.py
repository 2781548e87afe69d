"""Tests of the paper's controllers (baselines): settling in ideal conditions, the disturbance observer against
the ground truth, independence from the true plant, the SB3 ``predict`` contract, encoder-only operation,
the gains dataclasses, the signed power and the tuner's optimum."""

from __future__ import annotations

import dataclasses
import math
import types

import gymnasium as gym
import numpy as np
import pytest
from env_spy import EnvSpy
from gymnasium.wrappers import TimeLimit

import uwmanip_gym
from baselines.controller import Controller
from baselines import CONTROLLERS, PID, SMC, TSMCDOB, PIDGains, SMCGains, TSMCDOBGains, sig
from baselines import tune
from baselines.pid import PID_GAINS
from baselines.smc import SMC_GAINS
from baselines.tsmc_dob import TSMCDOB_GAINS
from uwmanip_gym import PAPER_POSITIONING, DisturbanceConfig
from uwmanip_gym.envs import UWManipEnv
from uwmanip_gym.evaluation import run_episode

POS, TRK = (uwmanip_gym.registry.by_name(name).env_id for name in ("position", "track"))   # the paper's tasks
PAPER_CLASSES = (PID, SMC, TSMCDOB)           # the paper's three: their behaviour in ideal conditions
CLASSES = tuple(CONTROLLERS.values())         # every fast controller: the policy interface
DESIGN_ATTRS = {"nominal_model", "dt", "torque_limits", "obs_layout"}


def joint_error(trace) -> np.ndarray:
    return trace["q_ref"] - trace["q"]


def assert_sane(trace):
    assert not bool(trace["diverged"])
    for k in ("q", "qd", "tau"):
        assert np.all(np.isfinite(trace[k])), k
    assert np.abs(trace["qd"]).max() < 40.0          # well inside the env's divergence limit (50 rad/s)


# ---- ideal conditions: every law settles ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ideal_position_traces():
    env = gym.make(POS, disturbance="none")
    return {cls.name: run_episode(env, cls.from_env(env), seed=0) for cls in PAPER_CLASSES}


@pytest.mark.parametrize("name, tol", [("PID", 1e-3), ("TSMC+DOB", 1e-3), ("SMC", 1e-2)])
def test_controller_settles_position_task_in_ideal_conditions(ideal_position_traces, name, tol):
    tr = ideal_position_traces[name]
    assert_sane(tr)
    e = np.abs(joint_error(tr))
    assert e[0].max() > 0.5                      # it really had to move
    assert e[-1].max() < tol, f"{name}: final joint error {e[-1]}"
    last = tr["t"] >= tr["t"][-1] - 0.5          # settled, not passing through the goal
    assert e[last].max() < tol, f"{name}: error over the last 0.5 s {e[last].max(axis=0)}"


def test_smc_keeps_a_steady_state_error_the_gravity_compensated_laws_do_not(ideal_position_traces):
    tail = slice(-50, None)
    sse = {n: float(np.mean(np.linalg.norm(joint_error(tr)[tail], axis=1))) for n, tr in ideal_position_traces.items()}
    assert sse["SMC"] > 1e-3                         # gravity is not compensated: a visible offset
    assert sse["SMC"] > sse["TSMC+DOB"]
    assert sse["SMC"] > sse["PID"]
    assert sse["SMC"] > 10 * max(sse["PID"], sse["TSMC+DOB"])


def test_smc_steady_state_error_is_the_equilibrium_of_its_law_against_gravity(ideal_position_traces):
    """At rest, SMC's torque Ks lam e + Ksat sat(lam e / phi) must balance G(q_f - e): solve that per joint."""
    env = gym.make(POS, disturbance="none")
    model = env.unwrapped.nominal_model
    g = SMC_GAINS
    lam, ks, ksat, phi = (np.asarray(v, dtype=float) for v in (g.lam, g.ks, g.ksat, g.phi))
    qf = np.array(PAPER_POSITIONING.qf)
    e = np.zeros(3)
    for _ in range(200):                             # fixed point on the (slowly varying) gravity term
        G = model.gravity_vector(qf - e)
        lo, hi = np.full(3, -0.5), np.full(3, 0.5)
        for _ in range(80):                          # bisection of the monotone SMC law per joint
            mid = 0.5 * (lo + hi)
            f = ks * lam * mid + ksat * np.clip(lam * mid / phi, -1, 1) - G
            lo, hi = np.where(f < 0, mid, lo), np.where(f < 0, hi, mid)
        e = 0.5 * (lo + hi)
    measured = joint_error(ideal_position_traces["SMC"])[-1]
    np.testing.assert_allclose(measured, e, atol=1e-4)
    assert abs(e[1]) > 2e-3                           # the predicted offset is not trivial


@pytest.mark.parametrize("cls", [PID, TSMCDOB], ids=lambda c: c.name)
def test_gravity_compensated_laws_track_the_path_in_ideal_conditions(cls):
    env = gym.make(TRK, disturbance="none")
    tr = run_episode(env, cls.from_env(env), seed=0)
    assert_sane(tr)
    assert np.sqrt(np.mean(joint_error(tr) ** 2)) < 2e-3
    assert np.abs(joint_error(tr)[100:]).max() < 5e-3


# ---- the disturbance observer ----------------------------------------------------------------------------------
@pytest.mark.parametrize("dist", [DisturbanceConfig(payload_range=(0.5, 0.5)), DisturbanceConfig(current_speed=0.5)],
                         ids=["payload", "current"])
def test_dob_estimate_converges_to_the_true_lumped_disturbance(dist):
    env = gym.make(TRK, disturbance=dist)
    tr = run_episode(env, TSMCDOB.from_env(env), seed=0)
    assert_sane(tr)
    est, true, t = tr["estimate"], tr["tau_dis"][:-1], tr["t"][:-1]
    err = np.linalg.norm(est - true, axis=1)
    size = np.linalg.norm(true, axis=1)
    assert size.min() > 0.3                          # the nominal model really misses something
    assert err[0] > 0.9 * size[0]                    # the observer starts from nothing
    late = t >= 2.0
    assert np.all(err[late] < 0.1 * size[late]), f"worst relative error after 2 s {np.max(err[late] / size[late])}"
    assert err[late].max() < 0.1
    assert np.median(err[late]) < 0.05


def test_dob_estimate_cancels_the_disturbance():
    """The sign of d_hat in (15) must cancel the disturbance: switching the observer off (alpha = 0) is worse."""
    env = gym.make(TRK, disturbance=DisturbanceConfig(payload_range=(0.5, 0.5)))
    rmse = {}
    for alpha in (0.0, 2.0):
        tr = run_episode(env, TSMCDOB.from_env(env, TSMCDOBGains(alpha=alpha)), seed=0)
        assert_sane(tr)
        rmse[alpha] = float(np.sqrt(np.mean(joint_error(tr) ** 2)))
    assert rmse[2.0] < 0.1 * rmse[0.0]
    assert rmse[2.0] < 5e-3


def _payload_step_run(alpha: float):
    """Positioning, ideal except a 0.5 kg payload picked up at exactly t = 3 s (the arm is at rest by then)."""
    dist = DisturbanceConfig(payload_change_probability=1.0, payload_change_window=(3.0, 3.0),
                             payload_change_mass=(0.5, 0.5))
    env = gym.make(POS, disturbance=dist)
    tr = run_episode(env, TSMCDOB.from_env(env, TSMCDOBGains(alpha=alpha)), seed=0)
    assert_sane(tr)
    dt = env.unwrapped.dt
    k_event = int(round(3.0 / dt))
    M = env.unwrapped.nominal_model.mass_matrix(tr["q"][k_event])
    T = float(np.linalg.eigvalsh(M).max()) / alpha             # guaranteed time constant lambda_max(M) / alpha
    err = np.linalg.norm(tr["estimate"] - tr["tau_dis"][:-1], axis=1)
    return tr, err, k_event, T, dt


def test_dob_tracks_a_payload_step_within_its_time_constant():
    tr, err, k, T, dt = _payload_step_run(2.0)
    before = tr["tau_dis"][k - 50:k]
    after = tr["tau_dis"][-50:]
    step = float(np.linalg.norm(after.mean(axis=0) - before.mean(axis=0)))
    assert step > 1.0                                     # a real step of the disturbance
    assert err[k - 50:k - 1].max() < 0.01 * step          # converged before the event
    n = lambda time: int(round(time / dt))                # noqa: E731
    # the step is not absorbed instantly (a first-order observer of time constant ~T) ...
    assert err[k + 1:k + n(0.2 * T)].min() > 0.5 * step
    # ... but within a few time constants: e^-3 = 5%, with margin for the arm's motion after the hit
    assert err[k + n(3 * T):].max() < 0.1 * step
    assert err[k + n(1.0 * T)] < 0.6 * step


def test_dob_converges_faster_with_larger_alpha():
    _, err2, k, T2, dt = _payload_step_run(2.0)
    _, err4, _, _, _ = _payload_step_run(4.0)
    j = k + int(round(T2 / dt))
    assert err4[j] < 0.7 * err2[j]


# ---- the controller never reads the true plant ----------------------------------------------------------------
class _NoPlantEnv(UWManipEnv):
    @property
    def plant(self):
        raise AssertionError("the true plant was read")


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_from_env_works_when_the_true_plant_is_off_limits(cls):
    env = TimeLimit(_NoPlantEnv(task="track", disturbance="paper"), max_episode_steps=700)
    env.reset(seed=0)
    with pytest.raises(AssertionError):
        env.unwrapped.plant
    ctrl = cls.from_env(env)
    tr = run_episode(env, ctrl, seed=0)
    assert len(tr["t"]) == 701


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_from_env_reads_only_public_design_data(cls):
    env = gym.make(TRK, disturbance="paper")
    env.reset(seed=0)
    spy = EnvSpy(env)
    cls.from_env(spy)
    assert set(spy.read) <= DESIGN_ATTRS, spy.read
    assert set(spy.read) >= {"nominal_model", "dt"}


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_controller_output_depends_only_on_observation_and_nominal_model(cls):
    rough = gym.make(TRK, disturbance="rough")
    obs, _ = rough.reset(seed=1)
    nominal = rough.unwrapped.nominal_model
    assert rough.unwrapped.plant.params != nominal.params     # the true plant really differs
    ideal = gym.make(TRK, disturbance="none")
    bare = types.SimpleNamespace(**{a: getattr(ideal.unwrapped, a) for a in DESIGN_ATTRS})
    bare.unwrapped = bare
    c_rough, c_ideal, c_bare = cls.from_env(rough), cls.from_env(ideal), cls.from_env(bare)
    start = True
    for _ in range(150):
        a_rough, _ = c_rough.predict(obs, episode_start=[start])
        a_ideal, _ = c_ideal.predict(obs, episode_start=[start])
        a_bare, _ = c_bare.predict(obs, episode_start=[start])
        np.testing.assert_array_equal(a_rough, a_ideal)
        np.testing.assert_array_equal(a_rough, a_bare)
        start = False
        obs, _, terminated, truncated, _ = rough.step(a_rough)
        assert not (terminated or truncated)


# ---- SB3 compatibility ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_sb3_evaluate_policy_with_dummy_vec_env(cls):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make(POS, disturbance="paper") for _ in range(2)])
    venv.seed(10)                                        # env i resets with seed 10 + i
    ctrl = cls.from_env(gym.make(POS, disturbance="paper"))
    rewards, lengths = evaluate_policy(ctrl, venv, n_eval_episodes=2, deterministic=True, warn=False,
                                       return_episode_rewards=True)
    assert lengths == [500, 500]
    assert all(math.isfinite(r) and r < 0 for r in rewards)
    mean, std = float(np.mean(rewards)), float(np.std(rewards))
    assert math.isfinite(mean) and math.isfinite(std)
    # the batched SB3 run equals two single-episode runs with fresh controllers
    single = gym.make(POS, disturbance="paper")
    expected = [float(np.sum(run_episode(single, cls.from_env(single), seed=s)["reward"])) for s in (10, 11)]
    np.testing.assert_allclose(rewards, expected, rtol=1e-4)
    venv.close()


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_batched_predict_equals_row_by_row(cls):
    envs = [gym.make(TRK, disturbance="paper") for _ in range(3)]
    obs = [env.reset(seed=s)[0] for s, env in enumerate(envs)]
    batch = cls.from_env(envs[0])
    rows = [cls.from_env(env) for env in envs]
    for k in range(80):
        starts = np.array([k == 0, k in (0, 40), k == 0])    # row 1 restarts mid-way, alone
        if k == 40:
            obs[1] = envs[1].reset(seed=7)[0]
        a_batch, _ = batch.predict(np.stack(obs), episode_start=starts)
        assert a_batch.shape == (3, 3)
        for i in range(3):
            a_row, _ = rows[i].predict(obs[i], episode_start=[starts[i]])
            np.testing.assert_allclose(a_batch[i], a_row, rtol=0, atol=1e-6)
        obs = [env.step(a)[0] for env, a in zip(envs, a_batch)]


@pytest.mark.parametrize("encoder_only", [False, True], ids=["full", "encoder"])
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_episode_start_resets_internal_state(cls, encoder_only):
    env = gym.make(TRK, disturbance="paper", encoder_only=encoder_only)
    ctrl = cls.from_env(env)

    def episode(first_start: bool, steps: int = 80):
        obs, _ = env.reset(seed=5)
        actions, start = [], first_start
        for _ in range(steps):
            a, _ = ctrl.predict(obs, episode_start=[start])
            start = False
            actions.append(a)
            obs, *_ = env.step(a)
        return np.array(actions)

    first = episode(True)
    second = episode(True)
    np.testing.assert_array_equal(first, second)
    stateful = type(ctrl)._reset_rows is not Controller._reset_rows     # a state of its own (integral, observer)
    if stateful or encoder_only:                      # (encoder only: every controller estimates the rates)
        carried = episode(False)                      # without the reset the carried state shows
        assert not np.allclose(carried[0], first[0], atol=1e-6)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_reset_method_clears_state_like_episode_start(cls):
    env = gym.make(TRK, disturbance="paper")
    ctrl = cls.from_env(env)
    obs0, _ = env.reset(seed=2)
    a0, _ = ctrl.predict(obs0, episode_start=[True])
    obs = obs0
    for _ in range(30):
        a, _ = ctrl.predict(obs)
        obs, *_ = env.step(a)
    ctrl.reset()
    a_again, _ = ctrl.predict(obs0)
    np.testing.assert_array_equal(a0, a_again)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_wrong_observation_shape_raises(cls):
    ctrl = cls.from_env(gym.make(POS))
    for bad in (np.zeros(14), np.zeros(16), np.zeros((2, 14)), np.zeros((2, 3, 15)), np.zeros(12)):
        with pytest.raises(ValueError):
            ctrl.predict(bad)
    enc = cls.from_env(gym.make(POS, encoder_only=True))
    with pytest.raises(ValueError):
        enc.predict(np.zeros(15))
    enc.predict(np.zeros(12))


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_predict_returns_float32_actions_in_bounds_and_passes_state(cls):
    env = gym.make(POS)
    layout = env.unwrapped.obs_layout
    ctrl = cls.from_env(env)
    sentinel = object()
    far = layout.pack(q=np.zeros(3), qd=np.zeros(3), q_ref=np.full(3, 3.0), qd_ref=np.zeros(3), qdd_ref=np.zeros(3))
    a, state = ctrl.predict(far, state=sentinel, episode_start=[True])
    assert state is sentinel
    assert a.dtype == np.float32 and a.shape == (3,)
    assert np.all(np.abs(a) <= 1.0)
    assert np.all(np.abs(a) == 1.0)                   # a 3 rad error saturates every joint
    assert np.all(a > 0)                              # in the direction of the error
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs, far, -far])
    a, state = cls.from_env(env).predict(batch, state=None, episode_start=np.ones(3, dtype=bool))
    assert state is None
    assert a.dtype == np.float32 and a.shape == (3, 3)
    assert np.all(np.abs(a) <= 1.0) and np.all(np.isfinite(a))
    assert env.action_space.contains(a[0])


# ---- encoder-only ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_encoder_only_episode_runs(cls):
    env = gym.make(TRK, disturbance="paper", encoder_only=True)
    assert env.observation_space.shape == (12,)
    tr = run_episode(env, cls.from_env(env), seed=0)
    assert_sane(tr)
    assert len(tr["t"]) == 701
    assert np.abs(joint_error(tr)).max() < 0.5


def test_encoder_only_tsmc_dob_settles_in_ideal_conditions():
    env = gym.make(POS, disturbance="none", encoder_only=True)
    tr = run_episode(env, TSMCDOB.from_env(env), seed=0)
    assert_sane(tr)
    e = np.abs(joint_error(tr))
    assert e[-1].max() < 1e-3
    assert e[tr["t"] >= 4.5].max() < 1e-3


# ---- gains and the signed power --------------------------------------------------------------------------------
@pytest.mark.parametrize("gains", [PID_GAINS, SMC_GAINS, TSMCDOB_GAINS], ids=type)
def test_gains_are_frozen(gains):
    name = dataclasses.fields(gains)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(gains, name, getattr(gains, name))


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_negative_or_non_finite_gain_raises(bad):
    with pytest.raises(ValueError):
        PIDGains(kp=(1.0, bad, 1.0), ki=(1.0, 1.0, 1.0), kd=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError):
        PIDGains(kp=(1.0, 1.0, 1.0), ki=(1.0, 1.0, 1.0), kd=bad)
    with pytest.raises(ValueError):
        SMCGains(lam=(bad, 1.0, 1.0), ks=(1, 1, 1), ksat=(1, 1, 1), phi=(0.1, 0.1, 0.1))
    with pytest.raises(ValueError):
        SMCGains(lam=(1, 1, 1), ks=(1, 1, 1), ksat=(1, 1, bad), phi=(0.1, 0.1, 0.1))
    with pytest.raises(ValueError):
        TSMCDOBGains(ks=bad)
    with pytest.raises(ValueError):
        TSMCDOBGains(alpha=bad)
    with pytest.raises(ValueError):
        TSMCDOBGains(gamma=(1.0, bad, 1.0))


def test_smc_boundary_layer_must_be_positive_and_gains_need_one_value_per_joint():
    with pytest.raises(ValueError):
        SMCGains(lam=(1, 1, 1), ks=(1, 1, 1), ksat=(1, 1, 1), phi=(0.1, 0.0, 0.1))
    with pytest.raises(ValueError, match="different numbers of joints"):
        PIDGains(kp=(1.0, 1.0, 1.0, 1.0), ki=(1.0, 1.0, 1.0), kd=(1.0, 1.0, 1.0))
    four = PIDGains(kp=(1.0,) * 4, ki=(1.0,) * 4, kd=(1.0,) * 4)              # a 4-joint arm's
    env = gym.make("UWManip-Track-v0")
    with pytest.raises(ValueError, match="gain kp has 4 values, but the arm has 3 joints"):
        PID.from_env(env, four)
    alpha5 = gym.make("UWManip-Alpha5-Track-v0")
    assert PID.from_env(alpha5).gains == PID.gains_by_arm["reach_alpha5"]
    with pytest.raises(ValueError, match="gain kp has 3 values, but the arm has 4 joints"):
        PID.from_env(alpha5, PID.default_gains)


@pytest.mark.parametrize("beta", [0.0, 1.0, -0.5, 1.5, math.nan])
def test_tsmc_beta_outside_open_unit_interval_raises(beta):
    with pytest.raises(ValueError):
        TSMCDOBGains(beta=beta)


def test_valid_gains_are_accepted_and_used():
    g = TSMCDOBGains(beta=0.5, gamma=(1.0, 2.0, 3.0))
    assert g.beta == 0.5
    ctrl = TSMCDOB.from_env(gym.make(POS), g)
    assert ctrl.gains is g
    assert TSMCDOB.from_env(gym.make(POS)).gains == TSMCDOB_GAINS
    with pytest.raises(TypeError):
        TSMCDOB.from_env(gym.make(POS), PID_GAINS)


def test_sig_is_the_signed_power():
    x = np.array([-4.0, -1.0, -0.25, -1e-12, 0.0, 1e-12, 0.25, 1.0, 4.0])
    for beta in (0.25, 0.5, 0.75):
        y = sig(x, beta)
        np.testing.assert_allclose(y, np.abs(x) ** beta * np.sign(x), rtol=1e-12, atol=0)
        np.testing.assert_allclose(sig(-x, beta), -y, rtol=0, atol=0)      # odd
        assert np.all(np.isfinite(y))
        assert sig(np.array(0.0), beta) == 0.0
        assert np.all(np.sign(y) == np.sign(x))
    np.testing.assert_allclose(sig(np.array([-8.0, 8.0]), 1 / 3), [-2.0, 2.0], rtol=1e-12)
    np.testing.assert_allclose(sig(np.array([-0.0625]), 0.75), [-0.125], rtol=1e-12)


def test_controllers_registry():
    """Every controller is registered under its own name; the paper's and the model-based baselines are there (a
    new controller is one more entry: docs/contributing.md)."""
    from baselines import ALL_CONTROLLERS, CTC, CTCDOB, MPC_CONTROLLERS, TSMCDOBEq

    assert all(issubclass(cls, Controller) and cls.name == name for name, cls in ALL_CONTROLLERS.items())
    assert {"PID": PID, "SMC": SMC, "TSMC+DOB": TSMCDOB, "TSMC+DOB+eq": TSMCDOBEq, "CTC": CTC,
            "CTC+DOB": CTCDOB}.items() <= CONTROLLERS.items()  # CTC's own tests: tests/test_ctc.py
    assert not set(CONTROLLERS) & set(MPC_CONTROLLERS) and ALL_CONTROLLERS == {**CONTROLLERS, **MPC_CONTROLLERS}
    assert TSMCDOBEq.default_gains.equivalent_term and not TSMCDOB.default_gains.equivalent_term


# ---- tuning: the frozen gains are the tuner's optimum ---------------------------------------------------------
@pytest.fixture(scope="module")
def tuning():
    envs = tune.ideal_envs()
    env = next(iter(envs.values()))
    return envs, tune.design_inertia(env), np.asarray(env.unwrapped.torque_limits, dtype=float)


def _index(grid, value) -> int:
    grid = np.asarray(grid, dtype=float)
    i = int(np.argmin(np.abs(grid - value)))
    assert abs(grid[i] - value) <= 1e-3 * value, f"{value} is not a grid point of {grid}"
    return i


def _neighbours(grid, i):
    return [float(grid[j]) for j in (i - 1, i + 1) if 0 <= j < len(grid)]


def test_tsmc_gamma_is_the_tuners_optimum(tuning):
    envs, _, _ = tuning
    grid = tune.TSMC_GRID["gamma"]
    i = _index(grid, TSMCDOB_GAINS.gamma[0])
    assert tune.tsmc_gains(float(grid[i])) == TSMCDOB_GAINS
    best = tune.cost(TSMCDOB, TSMCDOB_GAINS, envs)
    assert math.isfinite(best)
    for gamma in _neighbours(grid, i):
        assert best <= tune.cost(TSMCDOB, tune.tsmc_gains(gamma), envs), f"gamma = {gamma} is better"


def test_tsmc_eq_gamma_is_the_tuners_optimum(tuning):
    from baselines.tsmc_dob import TSMCDOB_EQ_GAINS, TSMCDOBEq

    envs, _, _ = tuning
    grid = tune.TSMC_GRID["gamma"]
    i = _index(grid, TSMCDOB_EQ_GAINS.gamma[0])
    assert tune.tsmc_gains(float(grid[i]), equivalent_term=True) == TSMCDOB_EQ_GAINS
    best = tune.cost(TSMCDOBEq, TSMCDOB_EQ_GAINS, envs)
    for gamma in _neighbours(grid, i):
        assert best <= tune.cost(TSMCDOBEq, tune.tsmc_gains(gamma, True), envs), f"gamma = {gamma} is better"


def test_pid_omega_is_the_tuners_optimum(tuning):
    envs, m, _ = tuning
    grid = tune.PID_GRID["omega"]
    i = _index(grid, 6.325)
    assert tune.pid_gains(m, float(grid[i])) == PID_GAINS
    best = tune.cost(PID, PID_GAINS, envs)
    assert math.isfinite(best)
    for omega in _neighbours(grid, i):
        assert best <= tune.cost(PID, tune.pid_gains(m, omega), envs), f"omega = {omega} is better"


def test_smc_lam_and_k_are_the_tuners_optimum(tuning):
    envs, m, limits = tuning
    lam_grid, k_grid = tune.SMC_GRID["lam"], tune.SMC_GRID["k"]
    lam, sigma = SMC_GAINS.lam[0], 0.05
    i_lam = _index(lam_grid, lam)
    i_k = _index(k_grid, 23.78)
    k = float(k_grid[i_k])
    assert tune.smc_gains(m, limits, lam, k, sigma) == SMC_GAINS
    best = tune.cost(SMC, SMC_GAINS, envs)
    assert math.isfinite(best)
    for other in _neighbours(lam_grid, i_lam):
        assert best <= tune.cost(SMC, tune.smc_gains(m, limits, other, k, sigma), envs), f"lam = {other} is better"
    for other in _neighbours(k_grid, i_k):
        assert best <= tune.cost(SMC, tune.smc_gains(m, limits, lam, other, sigma), envs), f"k = {other} is better"


class _FullThrottle:
    """A 'controller' that always commands full torque: the arm spins up until the env calls it diverged."""

    @classmethod
    def from_env(cls, env, gains=None):
        return cls()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.ones(3, dtype=np.float32), state


def test_tuning_cost_is_infinite_when_an_episode_diverges(tuning):
    envs, _, _ = tuning
    # water drag bounds the spin below the default 50 rad/s limit, so lower the env's divergence threshold
    strict = {env_id: gym.make(env_id, disturbance="none", max_joint_speed=5.0) for env_id in tune.TASKS}
    assert tune.cost(_FullThrottle, None, strict) == math.inf
    assert math.isfinite(tune.cost(_FullThrottle, None, envs))
    assert tune.cost(TSMCDOB, TSMCDOB_GAINS, envs) < 1.0

"""The contracts of the envs that a careless user breaks (issue 9): bounded integers, an episode that lasts its
task for any dt, strict flags and numbers, one seed check for both envs, observations always in their space,
reset options, stepping after the end, the bounded render trace, and RecordVideo."""

from __future__ import annotations

import dataclasses
import importlib.util
import math

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from uwmanip_gym import ArmParams, DisturbanceConfig, ObsLayout, PathTask, SetpointTask, paper_path
from uwmanip_gym.disturbances import PROFILES
from uwmanip_gym.envs import UWManipEnv, UWManipVectorEnv
from uwmanip_gym.envs import uwmanip_env as U
from uwmanip_gym.model import ArmModel
from uwmanip_gym.tasks import random_path
from uwmanip_gym.validation import check_flag, check_int, check_real, check_seed

ENV_IDS = uwmanip_gym.ENV_IDS
DURATION = {t.env_id: t.duration for t in uwmanip_gym.registry.TASKS}     # the tasks: 5 s and 7 s


def make_vec(env_id, n, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def steps_until_done(env, seed=0, limit=10 ** 6):
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape)
    for k in range(1, limit + 1):
        _, _, terminated, truncated, info = env.step(zero)
        if terminated or truncated:
            return k, terminated, truncated, info
    raise AssertionError("the episode did not end")


# ---- the validation helpers ------------------------------------------------------------------------------------
def test_validation_helpers_accept_numpy_scalars_and_refuse_bools_and_strings():
    assert check_real("x", np.float32(0.5)) == 0.5 and type(check_real("x", np.float32(0.5))) is float
    assert check_real("x", np.int64(3)) == 3.0
    assert check_int("n", np.int32(7), 1, 10) == 7 and type(check_int("n", np.int32(7), 1, 10)) is int
    assert check_flag("f", np.bool_(True)) is True
    assert check_seed(np.uint64(2 ** 63)) == 2 ** 63
    for bad in (True, np.bool_(False), "1", None, [1.0], 1 + 0j):
        with pytest.raises(TypeError, match="x must be a real number"):
            check_real("x", bad)
    for bad in (True, 2.0, "2", np.float64(2.0)):
        with pytest.raises(TypeError, match="n must be an integer"):
            check_int("n", bad, 1, 10)
    for bad in ("no", "False", 1, 0, None, np.int64(1)):
        with pytest.raises(TypeError, match="f must be a bool"):
            check_flag("f", bad)
    with pytest.raises(ValueError, match=r"x must be a finite number in \(0, 1\]"):
        check_real("x", 0.0, 0.0, 1.0, lo_open=True)
    with pytest.raises(ValueError, match="x must be a finite number"):
        check_real("x", math.nan)


# ---- 1. integers that reach a kernel are bounded ---------------------------------------------------------------
@pytest.mark.parametrize("substeps", [2 ** 62, 2 ** 63, 2 ** 64 + 1, 1001, np.int64(2 ** 62)])
def test_substeps_above_the_bound_are_refused(substeps):
    # before: 2**62 hung inside the compiled step, 2**63 and more silently did nothing
    with pytest.raises(ValueError, match=r"substeps must be an integer in \[1, 1000\]"):
        UWManipEnv("track", substeps=substeps)
    with pytest.raises(ValueError, match="substeps"):
        UWManipVectorEnv(2, substeps=substeps)


def test_substeps_at_the_bound_run():
    env = UWManipEnv("position", substeps=1000, disturbance="none")
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(3))
    ref = UWManipEnv("position", substeps=500, disturbance="none")
    ref.reset(seed=0)
    obs_ref, *_ = ref.step(np.zeros(3))
    np.testing.assert_allclose(obs, obs_ref, atol=1e-6)       # RK4 converged: the substeps really ran


def test_vector_env_autoreset_mode_of_the_wrong_kind_raises_type_error():
    with pytest.raises(TypeError, match="autoreset_mode"):
        UWManipVectorEnv(2, autoreset_mode=1)


@pytest.mark.parametrize("kwargs,match", [
    ({"num_envs": 2 ** 63}, "num_envs"), ({"num_envs": 2 ** 20 + 1}, "num_envs"),
    ({"num_envs": 2, "max_episode_steps": 2 ** 63}, "max_episode_steps"),
    ({"num_envs": 2, "max_episode_steps": 701}, "longer than the task"),
])
def test_vector_env_integers_are_bounded(kwargs, match):
    with pytest.raises(ValueError, match=match):
        UWManipVectorEnv(**kwargs)


@pytest.mark.parametrize("kwargs", [
    {"dt": 1e-300},                                          # before: an endless episode of 7e300 steps
    {"dt": 2.0},
    {"dt": 1e-4, "task": SetpointTask((0, 0, 0.5), (0, 0, 0.5), duration=5000.0)},   # 5e7 steps
])
def test_episode_length_is_bounded(kwargs):
    with pytest.raises(ValueError, match="dt|steps"):
        UWManipEnv(**{"task": "position", **kwargs})


def test_payload_event_time_cannot_overflow_the_step_index():
    # before: math.ceil(inf) raised OverflowError in reset(); now the window is bounded at construction
    with pytest.raises(ValueError, match="payload_change_window"):
        DisturbanceConfig(payload_change_probability=1.0, payload_change_window=(0.0, 1e308),
                          payload_change_mass=(0.1, 0.2))


def test_random_path_tries_are_bounded():
    model = ArmModel()
    for bad in (0, 10 ** 7):
        with pytest.raises(ValueError, match="max_tries"):
            random_path(np.random.default_rng(0), model, max_tries=bad)
    with pytest.raises(TypeError, match="max_tries"):
        random_path(np.random.default_rng(0), model, max_tries=10.0)


def test_disturbances_that_draw_plants_out_of_range_are_refused_at_construction():
    # the nominal payload at its bound plus the "rough" payloads: refused when the env is made, not mid-episode
    with pytest.raises(ValueError, match="payload_mass"):
        UWManipEnv("track", params=ArmParams(payload_mass=1e4), disturbance="rough")
    UWManipEnv("track", params=ArmParams(payload_mass=1e4), disturbance="none")


# ---- 2. the episode lasts the task's duration, for any dt ------------------------------------------------------
@pytest.mark.parametrize("dt", [0.005, 0.01, 0.02, 0.03])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_episode_lasts_the_task_for_any_dt(env_id, dt):
    env = gym.make(env_id, dt=dt)
    expected = round(DURATION[env_id] / dt)
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == expected
    steps, terminated, truncated, info = steps_until_done(env)
    # before: 700 steps whatever dt, i.e. 14 s at dt = 0.02
    assert (steps, terminated, truncated) == (expected, False, True)
    assert abs(info["t"] - DURATION[env_id]) <= dt / 2 + 1e-9


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_default_length_and_spec_are_unchanged(env_id):
    env = gym.make(env_id)
    n = round(DURATION[env_id] / 0.01)
    assert env.spec.max_episode_steps == n
    assert steps_until_done(env)[:3] == (n, False, True)
    # the spec makes the same env again
    again = gym.make(env.spec)
    assert again.spec.max_episode_steps == n and steps_until_done(again)[0] == n


def test_max_episode_steps_given_to_make_shortens_the_episode():
    env = gym.make("UWManip-Track-v0", max_episode_steps=5)
    assert env.spec.max_episode_steps == 5
    assert steps_until_done(env)[:3] == (5, False, True)


def test_a_longer_task_gives_a_longer_episode():
    task = dataclasses.replace(paper_path(), duration=9.0)
    env = gym.make("UWManip-Track-v0", task=task)
    assert env.spec.max_episode_steps == 900 and steps_until_done(env)[0] == 900


@pytest.mark.parametrize("dt", [0.02, 0.0125])
def test_vector_env_truncates_as_the_single_env(dt):
    n = 3
    single = gym.make("UWManip-Track-v0", dt=dt)
    venv = make_vec("UWManip-Track-v0", n, dt=dt)
    steps = single.unwrapped.max_episode_steps
    assert venv.unwrapped.max_episode_steps == venv.spec.max_episode_steps == steps == round(7.0 / dt)
    venv.reset(seed=0)
    for k in range(1, steps + 1):
        _, _, te, tr, info = venv.step(np.zeros((n, 3), dtype=np.float32))
        assert not te.any()
        assert tr.all() == (k == steps) and tr.any() == (k == steps), k
    assert info["t"] == pytest.approx(np.full(n, steps * dt))
    assert steps_until_done(single)[0] == steps


def test_vector_env_max_episode_steps_shortens_like_time_limit():
    venv = make_vec("UWManip-Position-v0", 2, max_episode_steps=4)
    venv.reset(seed=1)
    flags = [venv.step(np.zeros((2, 3), dtype=np.float32))[3].copy() for _ in range(4)]
    assert [f.tolist() for f in flags] == [[False, False]] * 3 + [[True, True]]


# ---- 3. flags are bools, numbers are real numbers (numpy scalars included) --------------------------------------
@pytest.mark.parametrize("kwargs,name", [
    ({"randomize": "no"}, "randomize"), ({"randomize": 1}, "randomize"), ({"encoder_only": "False"}, "encoder_only"),
    ({"dt": True}, "dt"), ({"dt": "0.01"}, "dt"), ({"substeps": True}, "substeps"), ({"substeps": 2.0}, "substeps"),
    ({"max_joint_speed": True}, "max_joint_speed"), ({"reward_weights": (True, 0.0, 0.0)}, "reward_weights"),
    ({"reward_weights": "abc"}, "reward_weights"), ({"path": 1}, "path"), ({"render_mode": 1}, "render_mode"),
    ({"disturbance": None}, "disturbance"), ({"params": 1.0}, "params"), ({"task": None}, "task"),
])
def test_env_arguments_of_the_wrong_kind_raise_type_error(kwargs, name):
    with pytest.raises(TypeError, match=name):
        UWManipEnv(**kwargs)
    if name != "render_mode":                            # the vector env refuses any render_mode
        with pytest.raises(TypeError, match=name):
            UWManipVectorEnv(2, **kwargs)


@pytest.mark.parametrize("make", [
    lambda: ArmParams(density=True), lambda: ArmParams(lengths=("0.5", 0.4, 0.3)),
    lambda: ArmParams(torque_limits=(20.0, True, 10.0)), lambda: ArmParams(gravity="9.81"),
    lambda: DisturbanceConfig(current_speed=True), lambda: DisturbanceConfig(payload_range=("0", "1")),
    lambda: DisturbanceConfig(q_noise_std="1e-3"), lambda: PROFILES["paper"].scaled("2"),
    lambda: SetpointTask(q0=(0, 0, True), qf=(0, 0, 0)), lambda: SetpointTask((0, 0, 0), (0, 0, 0), duration=True),
    lambda: PathTask((0.3, 0.3, 0.6), (0.1, 0, 0), (0, 0.1, 0), omega=True),
    lambda: PathTask((0.3, 0.3, 0.6), (0.1, 0, 0), (0, 0.1, 0), omega=0.5, clip="yes"),
    lambda: PathTask((0.3, 0.3, 0.6), (0.1, 0, 0), (0, 0.1, 0), omega=0.5, elbow=1),
    lambda: ObsLayout(encoder_only="no"),
], ids=["density", "lengths-str", "torque-bool", "gravity-str", "current-bool", "payload-str", "noise-str",
        "scaled-str", "q0-bool", "duration-bool", "omega-bool", "clip-str", "elbow-int", "layout-str"])
def test_parameters_of_the_wrong_kind_raise_type_error(make):
    with pytest.raises(TypeError, match="must be"):
        make()


@pytest.mark.parametrize("make", [
    lambda: ArmParams(lengths=(0.5, 0.4, 100.0)), lambda: ArmParams(payload_mass=1e300),
    lambda: DisturbanceConfig(current_speed=1e200), lambda: DisturbanceConfig(qd_noise_std=1e30),
    lambda: DisturbanceConfig(q_noise_std=2.0), lambda: SetpointTask((0, 0, 0), (1e9, 0, 0)),
    lambda: SetpointTask((0, 0, 0), (0, 0, 0), duration=1e9),
    lambda: PathTask((0.3, 0.3, 0.6), (0.1, 0, 0), (0, 0.1, 0), omega=1e6),
    lambda: PathTask((1e300, 0.3, 0.6), (0.1, 0, 0), (0, 0.1, 0), omega=0.5, clip=True),
], ids=["length", "payload", "current", "qd-noise", "q-noise", "qf", "duration", "omega", "center"])
def test_parameters_out_of_their_range_raise_value_error(make):
    with pytest.raises(ValueError, match="must be"):
        make()


def test_numpy_scalars_are_valid_values_and_give_the_same_episode():
    plain = UWManipEnv("track", dt=0.01, substeps=2, max_joint_speed=50.0, randomize=True, encoder_only=False,
                       reward_weights=(1.0, 0.01, 0.01))
    numpy = UWManipEnv("track", dt=np.float64(0.01), substeps=np.int64(2), max_joint_speed=np.float32(50.0),
                       randomize=np.bool_(True), encoder_only=np.False_,
                       reward_weights=np.array([1.0, 0.01, 0.01]))
    a = np.random.default_rng(0).uniform(-1, 1, (30, 3))
    for env in (plain, numpy):
        env.reset(seed=np.int64(3))
    for k in range(30):
        out_p, out_n = plain.step(a[k]), numpy.step(a[k])
        np.testing.assert_array_equal(out_p[0], out_n[0])
        assert out_p[1] == out_n[1]
    # dt=np.float32(0.01) is accepted (before: "dt must be a finite number") and keeps the 7 s episode
    env = gym.make("UWManip-Track-v0", dt=np.float32(0.01))
    assert env.unwrapped.dt == float(np.float32(0.01)) and env.spec.max_episode_steps == 700
    assert ArmParams(density=np.float32(2000.0), lengths=np.array([0.5, 0.4, 0.3])) == ArmParams()


def test_flags_are_not_coerced():
    # before: randomize="no" turned randomisation on
    with pytest.raises(TypeError, match="randomize"):
        gym.make("UWManip-Track-v0", randomize="no")
    env = gym.make("UWManip-Track-v0", randomize=np.bool_(False))
    assert env.unwrapped.randomize is False


# ---- 4. one seed check for both envs ---------------------------------------------------------------------------
BAD_SEEDS = [(1.5, TypeError), ("3", TypeError), ("abc", TypeError), (True, TypeError), (np.float64(2.0), TypeError),
             (-1, ValueError), (np.int64(-5), ValueError), ({1: 2}, TypeError), (b"12", TypeError)]


@pytest.mark.parametrize("seed,error", BAD_SEEDS, ids=[repr(s) for s, _ in BAD_SEEDS])
def test_single_and_vector_env_refuse_the_same_seeds_with_the_same_message(seed, error):
    env = gym.make("UWManip-Track-v0")
    venv = make_vec("UWManip-Track-v0", 3)
    with pytest.raises(error) as single:
        env.reset(seed=seed)
    with pytest.raises(error) as vector:
        venv.reset(seed=seed)
    assert str(single.value) == str(vector.value)
    assert "seed must be None or a non-negative integer" in str(single.value)


@pytest.mark.parametrize("seeds,error,where", [
    ([1.5, 2, 3], TypeError, "seed[0]"), ([1, "x", 3], TypeError, "seed[1]"), ([1, 2, -3], ValueError, "seed[2]"),
    ([True, 2, 3], TypeError, "seed[0]"), (np.array([1.5, 2.0, 3.0]), TypeError, "seed[0]"),
    (np.zeros((3, 1), dtype=int), ValueError, "1-D"),
])
def test_vector_env_checks_each_seed_of_a_list(seeds, error, where):
    # before: [1.5, 2, 3] was truncated to 1 and a string gave "invalid literal for int()"
    venv = make_vec("UWManip-Track-v0", 3)
    with pytest.raises(error, match=where.replace("[", r"\[").replace("]", r"\]")):
        venv.reset(seed=seeds)
    if error is not ValueError or where != "1-D":
        bad = seeds[int(where[5])]
        with pytest.raises(error) as single:
            gym.make("UWManip-Track-v0").reset(seed=bad)
        assert where not in str(single.value)


def test_numpy_integer_seeds_are_accepted_by_both_envs():
    env = gym.make("UWManip-Track-v0", randomize=True)
    obs_np, _ = env.reset(seed=np.int64(3))
    obs_int, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs_np, obs_int)
    venv = make_vec("UWManip-Track-v0", 3, randomize=True)
    a, _ = venv.reset(seed=np.array([3, 4, 5]))
    b, _ = venv.reset(seed=[3, np.int32(4), 5])
    c, _ = venv.reset(seed=np.uint8(3))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(a[0], obs_int)


# ---- 5. every observation is finite and inside its space ---------------------------------------------------------
EXTREMES = {
    "max_joint_speed": [1e-3, 1000.0],
    "dt": [1e-4, 1.0],
    "substeps": [1, 7],
    "q_noise_std": [0.0, 1.0],
    "qd_noise_std": [0.0, 100.0],
    "torque_noise_std": [0.0, 1e4],
    "current_speed": [0.0, 10.0],
    "current_std": [0.0, 10.0],
    "payload": [0.0, 1e3],
    "encoder_only": [False, True],
    "randomize": [False, True],
}


def _extreme_cases(n, seed=0):
    """n random corners of EXTREMES (each value at one end of its range), for both env ids."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        pick = {k: v[rng.integers(2)] for k, v in EXTREMES.items()}
        config = DisturbanceConfig(current_speed=pick["current_speed"], current_std=pick["current_std"],
                                   current_vertical_std=pick["current_std"], mass_uncertainty=0.9,
                                   hydro_uncertainty=0.9, payload_range=(0.0, pick["payload"]),
                                   payload_change_probability=1.0, payload_change_window=(0.0, 0.05),
                                   payload_change_mass=(-pick["payload"], pick["payload"]),
                                   torque_noise_std=pick["torque_noise_std"], q_noise_std=pick["q_noise_std"],
                                   qd_noise_std=pick["qd_noise_std"])
        kwargs = dict(disturbance=config, dt=pick["dt"], substeps=pick["substeps"],
                      max_joint_speed=pick["max_joint_speed"], encoder_only=pick["encoder_only"],
                      randomize=pick["randomize"])
        yield ENV_IDS[i % 2], kwargs, int(rng.integers(10 ** 6))


def _assert_in_space(space, obs, what):
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs)), what
    assert space.contains(obs), f"{what}: {obs}"


def test_the_observation_bound_covers_every_admissible_value():
    from uwmanip_gym import _env_kernel as E

    assert U.LARGEST_OBSERVATION < U.OBS_BOUND
    # NORMAL_MAX is the largest normal number of the sensor noise: Box-Muller at the smallest uniform
    assert U.NORMAL_MAX == pytest.approx(8.6522, abs=1e-4)
    big = max(max(np.abs(E.counter_normal_pair(np.uint64(key), m))) for key in range(50) for m in range(2000))
    assert 3.0 < big < U.NORMAL_MAX


@pytest.mark.parametrize("case", range(24))
def test_observations_stay_in_the_space_at_extreme_valid_arguments(case):
    env_id, kwargs, seed = list(_extreme_cases(24))[case]
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    _assert_in_space(env.observation_space, obs, f"reset {kwargs}")
    for k in range(60):
        action = rng.choice([-1e6, -1.0, 0.0, 1.0, 1e6], size=3)
        obs, reward, terminated, truncated, info = env.step(action)
        _assert_in_space(env.observation_space, obs, f"step {k + 1} {kwargs}")
        assert math.isfinite(reward)
        for key in ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "ee_pos", "current", "tau"):
            assert np.all(np.isfinite(info[key])), key
        if terminated or truncated:
            obs, _ = env.reset()
            _assert_in_space(env.observation_space, obs, f"reset after the end {kwargs}")


def test_vector_env_observations_stay_in_the_space_at_extreme_valid_arguments():
    env_id, kwargs, seed = next(_extreme_cases(1, seed=5))
    kwargs = {**kwargs, "dt": 0.05, "max_joint_speed": 1000.0}
    venv = make_vec(env_id, 40, **kwargs)
    obs, _ = venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for k in range(60):
        _assert_in_space(venv.observation_space, obs, f"step {k}")
        obs, rewards, *_ = venv.step(rng.choice([-1e6, 1.0, 1e6], size=(40, 3)))
        assert np.all(np.isfinite(rewards))


@pytest.mark.parametrize("kwargs", [lambda: {"max_joint_speed": 1e9}, lambda: {"max_joint_speed": 1001.0},
                                    lambda: {"disturbance": DisturbanceConfig(qd_noise_std=1e38)},
                                    lambda: {"disturbance": DisturbanceConfig(q_noise_std=1e30)}],
                         ids=["speed-1e9", "speed-1001", "qd-noise", "q-noise"])
def test_arguments_that_would_leave_the_space_are_refused(kwargs):
    # before: accepted, and the observations left the space (inf in float32 for the huge noise)
    with pytest.raises(ValueError, match="max_joint_speed|noise_std"):
        gym.make("UWManip-Track-v0", **kwargs())


@pytest.mark.parametrize("task,match", [
    # 1 um from joint 1's axis at t = 2 s (before: a reference rate of 5e4 rad/s, outside the observation space)
    (PathTask(center=(0.0, 1e-6, 0.8), axis_sin=(0.1, 0.0, 0.0), axis_cos=(0.0, 0.0, 0.1), omega=0.5, phase=-1.0),
     "axis"),
    # a clipped path through the inner hole: q3 = pi, a singular Jacobian
    (PathTask(center=(0.0, 0.0, 0.5), axis_sin=(0.05, 0.0, 0.0), axis_cos=(0.0, 0.05, 0.0), omega=0.5, clip=True),
     "inner reach"),
    # within 0.13 mm of the full reach without clip (reachable: the stretched-out singularity is that close)
    (PathTask(center=(0.35, 0.35, 0.5), axis_sin=(0.2049, 0.0, 0.0), axis_cos=(0.0, 0.2049, 0.0), omega=1.0),
     "full reach"),
    # 2 cm from the axis at 2 m/s: joint 1 accelerates at thousands of rad/s^2
    (PathTask(center=(0.0, 0.02, 0.8), axis_sin=(0.2, 0.0, 0.0), axis_cos=(0.0, 0.0, 0.001), omega=10.0),
     "beyond"),
], ids=["axis", "inner", "outer", "fast"])
def test_path_tasks_with_singular_or_unbounded_references_are_refused(task, match):
    with pytest.raises(ValueError, match=match):
        gym.make("UWManip-Track-v0", task=task)


def test_shipped_and_random_paths_pass_the_reference_check():
    model = ArmModel()
    for reading in ("shoulder", "literal"):
        paper_path(reading).check_reference(model)
    rng = np.random.default_rng(0)
    for _ in range(100):                              # the randomised tasks are not checked per episode
        random_path(rng, model).check_reference(model)


# ---- 6. reset options -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("options,error", [({"task": "position"}, ValueError), ({"reset_mask": [True]}, ValueError),
                                           ([("a", 1)], TypeError), ("seed", TypeError)],
                         ids=["unknown-key", "reset_mask", "list", "str"])
def test_reset_options_are_refused_by_both_envs(options, error):
    # before: silently ignored
    with pytest.raises(error, match="options"):
        gym.make("UWManip-Track-v0").reset(seed=0, options=options)
    with pytest.raises(error, match="options"):
        make_vec("UWManip-Track-v0", 2).reset(seed=0, options=options)


def test_empty_or_no_options_are_accepted():
    env = gym.make("UWManip-Track-v0")
    a, _ = env.reset(seed=1, options={})
    b, _ = env.reset(seed=1, options=None)
    np.testing.assert_array_equal(a, b)
    make_vec("UWManip-Track-v0", 2).reset(seed=1, options={})


# ---- 7. stepping after the end ---------------------------------------------------------------------------------------
def _ended(how):
    if how == "truncated":
        env = UWManipEnv(SetpointTask((0.5, -0.8, 1.8), (0.6, 0.0, 1.0), duration=0.05))
        env.reset(seed=0)
        for _ in range(5):
            out = env.step(np.zeros(3))
        assert out[3] and not out[2]
    else:
        env = UWManipEnv("position", params=ArmParams(fluid_density=0.0), disturbance="none", max_joint_speed=0.01)
        env.reset(seed=0)
        out = env.step(np.ones(3))
        assert out[2]
    return env, out


@pytest.mark.parametrize("how", ["truncated", "terminated"])
def test_step_after_the_episode_ended_raises_until_reset(how):
    env, out = _ended(how)
    t_end = out[4]["t"]
    # before: the step was accepted and time advanced with a frozen state
    with pytest.raises(gym.error.ResetNeeded, match="reset.*ended"):
        env.step(np.zeros(3))
    assert env.render_mode is None and env.plant is not None      # the ended episode can still be inspected
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3))
    obs, info = env.reset(seed=1)
    assert info["t"] == 0.0 < t_end
    _, _, _, _, info = env.step(np.zeros(3))
    assert info["t"] == pytest.approx(env.dt)


def test_step_after_the_end_raises_through_gym_make():
    env = gym.make("UWManip-Position-v0", dt=0.5)         # 10 steps
    assert steps_until_done(env)[:3] == (10, False, True)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3))


# ---- 8. the render trace is bounded ------------------------------------------------------------------------------
def test_rgb_array_trace_is_bounded_and_spans_the_episode():
    env = gym.make("UWManip-Track-v0", render_mode="rgb_array", dt=5e-4, disturbance="none")   # 14000 steps
    env.reset(seed=0)
    raw = env.unwrapped
    first = raw._trace[0].copy()
    n = 0
    while True:
        *_, terminated, truncated, info = env.step(np.zeros(3))
        n += 1
        # before: one point per step, never released while the episode ran
        assert len(raw._trace) <= U.TRACE_POINTS + 1
        if terminated or truncated:
            break
    assert n == 14000
    assert len(raw._trace) >= U.TRACE_POINTS // 2                 # thinned, not truncated to the last steps
    np.testing.assert_array_equal(raw._trace[0], first)           # it still starts at the episode's start
    np.testing.assert_allclose(raw._trace[-1], info["ee_pos"])
    img = env.render()
    assert img.ndim == 3 and img.dtype == np.uint8
    env.close()


def test_no_trace_is_kept_without_a_render_mode():
    env = UWManipEnv("track")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.zeros(3))
    assert len(env._trace) <= 1


# ---- 9. RecordVideo -------------------------------------------------------------------------------------------------
@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="needs the video extra (moviepy)")
def test_record_video_writes_a_file(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = gym.make("UWManip-Track-v0", render_mode="rgb_array", max_episode_steps=4)
    env = RecordVideo(env, video_folder=str(tmp_path / "videos"), episode_trigger=lambda e: True,
                      disable_logger=True)
    env.reset(seed=0)
    while True:
        *_, terminated, truncated, _ = env.step(np.zeros(3))
        if terminated or truncated:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000

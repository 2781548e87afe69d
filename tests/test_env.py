"""Tests of the Gymnasium API of UWManipEnv: checkers, determinism, input validation, info, episode end,
the observation layout and rendering."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from uwmanip_gym import ArmParams, ObsLayout, unpack_obs
from uwmanip_gym.envs import UWManipEnv

ENV_IDS = uwmanip_gym.ENV_IDS
INFO_ARRAY_KEYS = ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "ee_pos", "ee_ref", "current", "tau_dis", "tau")
INFO_SCALAR_KEYS = ("t", "payload_mass", "reward_tracking", "reward_velocity", "reward_effort", "diverged")
REQUIRED_INFO_KEYS = ("q", "qd", "q_ref", "ee_pos", "ee_ref", "current", "tau_dis",
                      "reward_tracking", "reward_velocity", "reward_effort")


def rollout(env, seed, actions):
    """Reset with ``seed`` and apply ``actions``; returns obs (n+1, size), rewards (n,), infos (list of n+1)."""
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs.copy()], [], [_copy_info(info)]
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        assert not terminated, "unexpected divergence in a nominal rollout"
        observations.append(obs.copy())
        rewards.append(r)
        infos.append(_copy_info(info))
    return np.array(observations), np.array(rewards), infos


def _copy_info(info):
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in info.items()}


def stack(infos, key):
    return np.array([i[key] for i in infos])


def random_actions(seed, n=200, joints=3):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, joints)).astype(np.float32)


def joint_width(key: str, env_id: str) -> int:
    """The size of an info vector: the robot's joints, or 3 for a position or velocity in space."""
    return 3 if key in ("ee_pos", "ee_ref", "current") else uwmanip_gym.registry.n_joints(env_id)


# ---- environment checkers ---------------------------------------------------------------------------------------
VARIANTS = [{}, {"encoder_only": True, "randomize": True}]


@pytest.mark.parametrize("kwargs", VARIANTS, ids=["default", "encoder_only+randomize"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker(env_id, kwargs):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("kwargs", VARIANTS, ids=["default", "encoder_only+randomize"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_env_checker(env_id, kwargs):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("kwargs", VARIANTS, ids=["default", "encoder_only+randomize"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_in_space_float32_finite(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    n = uwmanip_gym.registry.n_joints(env_id)
    size = 4 * n if kwargs.get("encoder_only") else 5 * n
    assert env.observation_space.shape == (size,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (n,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for k in range(150):
        assert obs.dtype == np.float32 and obs.shape == (size,)
        assert np.all(np.isfinite(obs))
        assert env.observation_space.contains(obs), f"obs out of the space at step {k}: {obs}"
        obs, r, terminated, truncated, info = env.step(rng.uniform(-1, 1, n))
        assert isinstance(r, float) and math.isfinite(r)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        assert not terminated
    env.close()


# ---- determinism and common random numbers ------------------------------------------------------------------------
@pytest.mark.parametrize("disturbance", ["paper", "rough"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_bitwise_identical_episode(env_id, disturbance):
    acts = random_actions(11, joints=uwmanip_gym.registry.n_joints(env_id))
    runs = []
    for _ in range(2):
        env = gym.make(env_id, disturbance=disturbance)   # a fresh env each time
        runs.append(rollout(env, 1234, acts))
        env.close()
    (o1, r1, i1), (o2, r2, i2) = runs
    assert np.array_equal(o1, o2)
    assert np.array_equal(r1, r2)
    for key in INFO_ARRAY_KEYS + INFO_SCALAR_KEYS:
        assert np.array_equal(stack(i1, key), stack(i2, key)), key

    # the same env object reset with the same seed again also reproduces the episode
    env = gym.make(env_id, disturbance=disturbance)
    rollout(env, 99, acts[:50])
    o3, r3, _ = rollout(env, 1234, acts)
    assert np.array_equal(o1, o3) and np.array_equal(r1, r3)

    # a different seed gives a different episode under the same actions
    o4, r4, i4 = rollout(env, 1235, acts)
    assert not np.array_equal(o1, o4)
    assert not np.array_equal(r1, r4)
    assert not np.array_equal(stack(i1, "current"), stack(i4, "current"))
    assert not np.array_equal(stack(i1, "q"), stack(i4, "q"))
    env.close()


def test_unseeded_resets_after_seeded_reset_are_reproducible_and_distinct():
    def episodes():
        env = gym.make("UWManip-Track-v0", randomize=True)
        out = []
        for i in range(4):
            obs, info = env.reset(seed=77) if i == 0 else env.reset()
            traj = [obs.copy()]
            for _ in range(20):
                obs, *_ = env.step(np.array([0.2, -0.3, 0.1]))
                traj.append(obs.copy())
            out.append((np.array(traj), info["current"].copy(), env.unwrapped.plant.params,
                        env.unwrapped.episode_task))
        env.close()
        return out

    a, b = episodes(), episodes()
    for (ta, ca, pa, ka), (tb, cb, pb, kb) in zip(a, b):
        assert np.array_equal(ta, tb)
        assert np.array_equal(ca, cb)
        assert pa == pb and ka == kb
    # successive episodes differ from each other
    for i in range(len(a)):
        for j in range(i + 1, len(a)):
            assert not np.array_equal(a[i][0], a[j][0]), (i, j)
            assert a[i][2] != a[j][2], (i, j)
            assert a[i][3] != a[j][3], (i, j)


# ---- bad input ------------------------------------------------------------------------------------------------------
@pytest.fixture
def env():
    e = gym.make("UWManip-Track-v0")
    e.reset(seed=0)
    yield e
    e.close()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [0, 2])
def test_non_finite_action_raises(env, bad, where):
    a = np.zeros(3)
    a[where] = bad
    with pytest.raises(ValueError, match=r"(?i)nan|inf"):
        env.step(a)
    with pytest.raises(ValueError, match=r"(?i)nan|inf"):
        env.step(a.astype(np.float32))


def test_non_finite_action_does_not_advance_the_episode():
    e1 = gym.make("UWManip-Track-v0")
    e2 = gym.make("UWManip-Track-v0")
    e1.reset(seed=5)
    e2.reset(seed=5)
    with pytest.raises(ValueError):
        e1.step(np.array([0.1, np.nan, 0.0]))
    o1, r1, *_, i1 = e1.step(np.array([0.1, 0.2, 0.3]))
    o2, r2, *_, i2 = e2.step(np.array([0.1, 0.2, 0.3]))
    assert np.array_equal(o1, o2) and r1 == r2 and i1["t"] == i2["t"] == pytest.approx(0.01)


@pytest.mark.parametrize("action", [np.zeros(2), np.zeros((3, 1)), np.float32(0.5), np.zeros(4), np.zeros((1, 3)),
                                    0.0, [0.1, 0.2]], ids=["(2,)", "(3,1)", "scalar32", "(4,)", "(1,3)", "float",
                                                           "list2"])
def test_wrong_shape_action_raises(env, action):
    with pytest.raises(ValueError, match="shape"):
        env.step(action)


def test_non_numeric_action_raises(env):
    with pytest.raises(ValueError):
        env.step(np.array(["a", "b", "c"]))


def test_list_and_int_actions_accepted(env):
    obs, *_ = env.step([0.1, -0.2, 0.3])
    assert np.all(np.isfinite(obs))
    obs, *_ = env.step(np.array([1, 0, -1]))
    assert np.all(np.isfinite(obs))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_out_of_range_actions_are_clipped(env_id):
    n = uwmanip_gym.registry.n_joints(env_id)
    big = np.resize([5.0, -7.5, 1e6], n)
    clipped = np.resize([1.0, -1.0, 1.0], n)
    runs = []
    for a in (big, clipped):
        e = gym.make(env_id)
        runs.append(rollout(e, 42, [a] * 5))
        e.close()
    (o1, r1, i1), (o2, r2, i2) = runs
    assert np.array_equal(o1, o2)
    assert np.array_equal(r1, r2)
    for key in INFO_ARRAY_KEYS + INFO_SCALAR_KEYS:
        assert np.array_equal(stack(i1, key), stack(i2, key)), key
    # the commanded torque is the clipped action times the limits, and the effort term sees the clipped action
    assert np.allclose(i1[1]["tau"], clipped * gym.make(env_id).unwrapped.torque_limits)
    assert i1[1]["reward_effort"] == pytest.approx(-0.01 * n)
    # and a saturating action is really different from a moderate one (the test above can fail)
    e = gym.make(env_id)
    o3, _, _ = rollout(e, 42, [0.5 * clipped] * 5)
    assert not np.array_equal(o1, o3)


def test_step_before_reset_raises():
    e = gym.make("UWManip-Track-v0")
    with pytest.raises(Exception):
        e.step(np.zeros(3))
    # and on the raw env too (no wrapper to catch it)
    raw = UWManipEnv("track")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        raw.step(np.zeros(3))
    with pytest.raises(RuntimeError):
        _ = raw.plant


BAD_KWARGS = [          # values of the right kind, out of range: ValueError
    ("UWManip-Track-v0", {"disturbance": "hurricane"}),
    ("UWManip-Track-v0", {"dt": 0.0}),
    ("UWManip-Track-v0", {"dt": -0.01}),
    ("UWManip-Track-v0", {"dt": float("nan")}),
    ("UWManip-Track-v0", {"dt": float("inf")}),
    ("UWManip-Track-v0", {"substeps": 0}),
    ("UWManip-Track-v0", {"substeps": -2}),
    ("UWManip-Track-v0", {"render_mode": "ansi"}),
    ("UWManip-Track-v0", {"task": "swim"}),
    ("UWManip-Position-v0", {"task": "swim"}),
    ("UWManip-Track-v0", {"path": "diagonal"}),
    ("UWManip-Track-v0", {"reward_weights": (1.0, -0.01, 0.01)}),
    ("UWManip-Track-v0", {"reward_weights": (1.0, 0.01)}),
    ("UWManip-Track-v0", {"reward_weights": (1.0, float("nan"), 0.01)}),
    ("UWManip-Track-v0", {"max_joint_speed": 0.0}),
    ("UWManip-Track-v0", {"max_joint_speed": float("nan")}),
]
BAD_TYPE_KWARGS = [     # values of the wrong kind: TypeError naming the argument
    ("UWManip-Track-v0", {"disturbance": 3}),
    ("UWManip-Track-v0", {"substeps": 1.5}),
    ("UWManip-Track-v0", {"params": {"fluid_density": 0.0}}),
    ("UWManip-Track-v0", {"params": "air"}),
    ("UWManip-Track-v0", {"task": 3}),
]


@pytest.mark.parametrize("env_id,kwargs", BAD_KWARGS, ids=[f"{i}-{k}" for i, k in BAD_KWARGS])
def test_invalid_kwargs_raise_at_construction(env_id, kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        gym.make(env_id, **kwargs)


@pytest.mark.parametrize("env_id,kwargs", BAD_TYPE_KWARGS, ids=[f"{i}-{k}" for i, k in BAD_TYPE_KWARGS])
def test_wrongly_typed_kwargs_raise_type_error_at_construction(env_id, kwargs):
    with pytest.raises(TypeError, match=next(iter(kwargs))):
        gym.make(env_id, **kwargs)


def test_valid_kwargs_construct():
    # the counterpart of the test above: the same keys with valid values are accepted
    for kwargs in ({"disturbance": "none"}, {"disturbance": "rough"}, {"dt": 0.02}, {"substeps": 1},
                   {"render_mode": "rgb_array"}, {"path": "literal"}, {"reward_weights": (0.0, 0.0, 0.0)},
                   {"params": ArmParams(fluid_density=0.0)}, {"max_joint_speed": 5.0}):
        e = gym.make("UWManip-Track-v0", **kwargs)
        obs, _ = e.reset(seed=0)
        assert np.all(np.isfinite(obs))
        e.close()


# ---- info and reward -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_info_keys_and_reward_decomposition(env_id):
    weights = (2.0, 0.05, 0.3)
    e = gym.make(env_id, reward_weights=weights)
    obs, info = e.reset(seed=8)
    for key in REQUIRED_INFO_KEYS + ("qd_ref", "qdd_ref", "tau", "t", "payload_mass", "diverged"):
        assert key in info, f"reset info lacks {key}"
    for key in INFO_ARRAY_KEYS:
        assert np.shape(info[key]) == (joint_width(key, env_id),) and np.all(np.isfinite(info[key])), key
    assert info["t"] == 0.0
    rng = np.random.default_rng(1)
    for k in range(1, 101):
        a = rng.uniform(-1.3, 1.3, uwmanip_gym.registry.n_joints(env_id))
        obs, r, terminated, truncated, info = e.step(a)
        for key in REQUIRED_INFO_KEYS:
            assert key in info, f"step info lacks {key}"
        for key in INFO_ARRAY_KEYS:
            assert np.shape(info[key]) == (joint_width(key, env_id),) and np.all(np.isfinite(info[key])), key
        assert info["t"] == pytest.approx(0.01 * k)
        terms = (info["reward_tracking"], info["reward_velocity"], info["reward_effort"])
        assert all(t <= 0.0 for t in terms)
        assert r == pytest.approx(sum(terms), rel=1e-12, abs=1e-15)
        # independent recomputation of the terms from the true state in info and the clipped action
        ac = np.clip(a, -1, 1)
        assert info["reward_tracking"] == pytest.approx(-weights[0] * np.sum((info["q_ref"] - info["q"]) ** 2),
                                                        rel=1e-10, abs=1e-15)
        assert info["reward_velocity"] == pytest.approx(-weights[1] * np.sum((info["qd_ref"] - info["qd"]) ** 2),
                                                        rel=1e-10, abs=1e-15)
        assert info["reward_effort"] == pytest.approx(-weights[2] * np.sum(ac ** 2), rel=1e-10)
        assert np.allclose(info["tau"], ac * e.unwrapped.torque_limits)
        # the tip position is the forward kinematics of the true joint angles
        assert np.allclose(info["ee_pos"], e.unwrapped.plant.fk(info["q"]), atol=1e-12)
    assert info["reward_tracking"] < 0.0 and info["reward_velocity"] < 0.0
    e.close()


def test_info_arrays_are_not_aliased_between_steps():
    e = gym.make("UWManip-Track-v0")
    _, info0 = e.reset(seed=0)
    q0 = info0["q"].copy()
    _, _, _, _, info1 = e.step(np.ones(3))
    assert np.array_equal(info0["q"], q0), "an earlier info array was overwritten by a later step"
    assert not np.array_equal(info1["q"], q0)


# ---- episode end -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id,steps", [("UWManip-Track-v0", 700), ("UWManip-Position-v0", 500)])
def test_truncation_at_registered_horizon(env_id, steps):
    e = gym.make(env_id)
    e.reset(seed=2)
    for k in range(1, steps + 1):
        obs, r, terminated, truncated, info = e.step(np.zeros(3))
        assert not terminated, f"zero-action episode terminated at step {k}"
        assert np.all(np.isfinite(obs))
        if k < steps:
            assert not truncated, f"truncated early at step {k}"
    assert truncated
    assert info["t"] == pytest.approx(steps * 0.01)
    assert info["diverged"] is False
    e.close()


def test_divergence_terminates_with_finite_obs():
    e = gym.make("UWManip-Position-v0", params=ArmParams(fluid_density=0.0), disturbance="none",
                 max_joint_speed=0.01)
    obs0, info0 = e.reset(seed=0)
    obs, r, terminated, truncated, info = e.step(np.ones(3))
    assert terminated is True and truncated is False
    assert info["diverged"] is True
    assert np.all(np.isfinite(obs)) and math.isfinite(r)
    assert e.observation_space.contains(obs)
    # the step that diverged is not applied: the last finite state is kept
    assert np.array_equal(info["q"], info0["q"]) and np.array_equal(info["qd"], info0["qd"])
    # the same env without the tiny speed limit does not terminate on that step
    e2 = gym.make("UWManip-Position-v0", params=ArmParams(fluid_density=0.0), disturbance="none")
    e2.reset(seed=0)
    _, _, term2, _, info2 = e2.step(np.ones(3))
    assert not term2 and not info2["diverged"]
    assert np.max(np.abs(info2["qd"])) > 0.01


# ---- observation layout ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("encoder_only", [False, True])
def test_obs_layout_round_trip(encoder_only):
    layout = ObsLayout(encoder_only=encoder_only)
    rng = np.random.default_rng(0)
    parts = {name: rng.normal(size=3).astype(np.float32) for name in layout.fields}
    obs = layout.pack(**parts)
    assert obs.dtype == np.float32 and obs.shape == (layout.size,)
    back = layout.unpack(obs)
    assert set(back) == set(layout.fields)
    for name in layout.fields:
        assert np.array_equal(back[name], parts[name].astype(np.float64))
        assert np.array_equal(obs[layout.slice(name)], parts[name])
    # batched
    batch = rng.normal(size=(5, layout.size)).astype(np.float32)
    bparts = layout.unpack(batch)
    assert all(v.shape == (5, 3) for v in bparts.values())
    assert np.array_equal(layout.pack(**bparts), batch)
    # unpack_obs is the same as the layout
    for name, v in unpack_obs(obs, encoder_only=encoder_only).items():
        assert np.array_equal(v, back[name])


def test_obs_layout_fields_and_slices():
    full, enc = ObsLayout(), ObsLayout(encoder_only=True)
    assert full.fields == ("q", "qd", "q_ref", "qd_ref", "qdd_ref") and full.size == 15
    assert enc.fields == ("q", "q_ref", "qd_ref", "qdd_ref") and enc.size == 12
    assert full.slice("q") == slice(0, 3) and full.slice("qd") == slice(3, 6)
    assert full.slice("q_ref") == slice(6, 9) and full.slice("qdd_ref") == slice(12, 15)
    assert enc.slice("q") == slice(0, 3) and enc.slice("q_ref") == slice(3, 6)
    assert enc.slice("qd_ref") == slice(6, 9) and enc.slice("qdd_ref") == slice(9, 12)
    with pytest.raises(KeyError):
        enc.slice("qd")


def test_obs_layout_rejects_wrong_sizes():
    with pytest.raises(ValueError):
        ObsLayout().unpack(np.zeros(12))
    with pytest.raises(ValueError):
        ObsLayout(encoder_only=True).unpack(np.zeros(15))
    with pytest.raises(ValueError):
        ObsLayout().unpack(np.zeros((2, 3, 15)))
    with pytest.raises(ValueError):
        unpack_obs(np.zeros(14))
    with pytest.raises(ValueError):
        ObsLayout().pack(q=np.zeros(3), q_ref=np.zeros(3), qd_ref=np.zeros(3), qdd_ref=np.zeros(3))   # no qd
    with pytest.raises(ValueError):
        ObsLayout(encoder_only=True).pack(q=np.zeros(3), qd=np.zeros(3), q_ref=np.zeros(3), qd_ref=np.zeros(3),
                                          qdd_ref=np.zeros(3))


@pytest.mark.parametrize("encoder_only", [False, True])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_obs_matches_info(env_id, encoder_only):
    """The obs reference is the info reference (float32), the obs q is info q plus sensor noise."""
    for disturbance in ("none", "paper"):
        e = gym.make(env_id, disturbance=disturbance, encoder_only=encoder_only)
        layout = e.unwrapped.obs_layout
        assert layout.encoder_only == encoder_only
        obs, info = e.reset(seed=4)
        rng = np.random.default_rng(2)
        noise = []
        for k in range(60):
            parts = layout.unpack(obs)
            for name in ("q_ref", "qd_ref", "qdd_ref"):
                assert np.array_equal(parts[name], info[name].astype(np.float32).astype(np.float64)), name
            if disturbance == "none":
                assert np.array_equal(parts["q"], info["q"].astype(np.float32).astype(np.float64))
                if not encoder_only:
                    assert np.array_equal(parts["qd"], info["qd"].astype(np.float32).astype(np.float64))
            else:
                noise.append(parts["q"] - info["q"])
                assert np.all(np.abs(parts["q"] - info["q"]) < 5e-3)     # 10 sigma of q_noise_std = 5e-4
            obs, _, _, _, info = e.step(rng.uniform(-1, 1, uwmanip_gym.registry.n_joints(env_id)))
        if disturbance == "paper":
            noise = np.array(noise)
            assert 2.5e-4 < noise.std() < 1e-3, noise.std()        # q_noise_std = 5e-4 rad
        e.close()


# ---- rendering -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_render(env_id):
    e = gym.make(env_id, render_mode="rgb_array")
    e.reset(seed=0)
    for _ in range(5):
        e.step(np.full(uwmanip_gym.registry.n_joints(env_id), 0.5))
    img = e.render()
    assert isinstance(img, np.ndarray)
    assert img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > 50 and img.shape[1] > 50
    assert img.dtype == np.uint8
    # not blank: many distinct colours, and both dark and bright pixels
    flat = img.reshape(-1, 3)
    assert len(np.unique(flat, axis=0)) > 20
    assert flat.min() < 100 and flat.max() > 200
    assert img.std() > 5
    e.close()


def test_render_without_mode_returns_none():
    e = UWManipEnv("track")
    e.reset(seed=0)
    with pytest.warns(Warning):
        assert e.render() is None


def test_info_is_the_step_record_read_by_name():
    """record_to_info is written out from the STEP_RECORD layout: every info value is the record's field of that
    name, and the keys are the record's fields (but the reward) and diverged."""
    from uwmanip_gym.envs.uwmanip_env import RECORD_WORDS, record_to_info
    from uwmanip_gym.layouts import STEP_RECORD

    rec = np.arange(RECORD_WORDS, dtype=float) + 0.5
    named = rec.view(STEP_RECORD)[0]
    info = record_to_info(rec, True)
    assert set(info) == (set(STEP_RECORD.names) - {"reward"}) | {"diverged"}
    for name in STEP_RECORD.names:
        if name != "reward":
            np.testing.assert_array_equal(info[name], named[name])
    assert info["diverged"] is True
    assert isinstance(info["t"], float)
    assert np.shares_memory(info["q"], rec)           # views into the fresh record, no copies

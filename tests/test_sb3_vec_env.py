"""Tests of the Stable-Baselines3 adapter (agents.vec_env): the VecEnv API, equality with SB3's own DummyVecEnv
over gym.make envs, the done-info keys, PPO training and seeding, info_keys and VecMonitor."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecEnv, VecMonitor  # noqa: E402

import uwmanip_gym  # noqa: E402
from agents.vec_env import UWManipSB3VecEnv, make_sb3_vec_env  # noqa: E402
from uwmanip_gym.envs import UWManipVectorEnv  # noqa: E402

ENV_IDS = uwmanip_gym.ENV_IDS
INFO_KEYS = ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "ee_pos", "ee_ref", "current", "tau_dis", "tau",
             "t", "payload_mass", "reward_tracking", "reward_velocity", "reward_effort", "diverged")
# staggered episode ends: sub-env 0 pushes hard and diverges (terminated) early and repeatedly, the others
# run into the time limit (truncated)
STAGGER_KW = dict(max_joint_speed=2.0, max_episode_steps=10)


def draw_actions(seed, n, steps, push_first=True, joints=3):
    a = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, n, joints)).astype(np.float32)
    if push_first:
        a[:, 0] = 1.0
    return a


def dummy_vec_env(env_id, n, max_episode_steps=None, **kwargs):
    """SB3's reference VecEnv over n gym.make envs."""
    return DummyVecEnv([functools.partial(gym.make, env_id, max_episode_steps=max_episode_steps, **kwargs)] * n)


def run(env, actions):
    obs = env.reset()
    out = [(obs.copy(), None, None, None)]
    for a in actions:
        obs, rew, dones, infos = env.step(a)
        out.append((obs.copy(), rew.copy(), dones.copy(), [dict(i) for i in infos]))
    return out


# ---- the VecEnv API ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_and_step_return_sb3_types(env_id):
    n = 3
    env = make_sb3_vec_env(env_id, n, seed=0)
    assert isinstance(env, VecEnv) and env.num_envs == n
    assert env.observation_space == gym.make(env_id).observation_space
    assert env.action_space == gym.make(env_id).action_space
    obs = env.reset()
    assert isinstance(obs, np.ndarray) and obs.shape == (n, *env.observation_space.shape)
    assert obs.dtype == np.float32
    assert all(env.observation_space.contains(o) for o in obs)
    assert len(env.reset_infos) == n
    obs, rew, dones, infos = env.step(np.zeros((n, *env.action_space.shape), dtype=np.float32))
    assert isinstance(obs, np.ndarray) and obs.shape == (n, *env.observation_space.shape) and obs.dtype == np.float32
    assert isinstance(rew, np.ndarray) and rew.shape == (n,) and rew.dtype == np.float32
    assert isinstance(dones, np.ndarray) and dones.shape == (n,) and dones.dtype == np.bool_
    assert isinstance(infos, list) and len(infos) == n and all(isinstance(i, dict) for i in infos)
    assert not dones.any()
    assert all("terminal_observation" not in i for i in infos)
    assert env.get_attr("dt") == [0.01] * n
    assert env.env_is_wrapped(VecMonitor) == [False] * n
    env.close()


def test_default_time_limit_is_the_registered_one():
    env = make_sb3_vec_env("UWManip-Position-v0", 2)
    assert env.venv.max_episode_steps == gym.make("UWManip-Position-v0").spec.max_episode_steps == 500
    env = make_sb3_vec_env("UWManip-Track-v0", 2, max_episode_steps=10)
    assert env.venv.max_episode_steps == 10


def test_next_step_vector_env_is_rejected():
    with pytest.raises(ValueError, match="same_step"):
        UWManipSB3VecEnv(UWManipVectorEnv(2, autoreset_mode="next_step"))


def test_seed_gives_sub_env_i_seed_plus_i_and_is_used_once():
    n = 3
    env = make_sb3_vec_env("UWManip-Track-v0", n, disturbance="rough")
    env.seed(7)
    obs = env.reset()
    for i in range(n):
        single, _ = gym.make("UWManip-Track-v0", disturbance="rough").reset(seed=7 + i)
        np.testing.assert_array_equal(obs[i], single)
    assert not np.array_equal(env.reset(), obs)          # the seeds apply to the next reset only
    env.seed(7)
    np.testing.assert_array_equal(env.reset(), obs)


# ---- equality with SB3's DummyVecEnv -------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_matches_sb3_dummy_vec_env(env_id):
    """Observations, rewards, dones, terminal_observation and TimeLimit.truncated equal those of SB3's
    DummyVecEnv over gym.make envs, through both terminations and truncations."""
    n, steps = 3, 35
    actions = draw_actions(1, n, steps, joints=uwmanip_gym.registry.n_joints(env_id))
    ours = make_sb3_vec_env(env_id, n, seed=3, **STAGGER_KW)
    ref = dummy_vec_env(env_id, n, **STAGGER_KW)
    ref.seed(3)
    got, want = run(ours, actions), run(ref, actions)
    np.testing.assert_array_equal(got[0][0], want[0][0])
    n_term = n_trunc = 0
    for k in range(1, steps + 1):
        obs, rew, dones, infos = got[k]
        r_obs, r_rew, r_dones, r_infos = want[k]
        np.testing.assert_array_equal(obs, r_obs, err_msg=f"obs at step {k}")
        np.testing.assert_array_equal(rew, r_rew, err_msg=f"rewards at step {k}")
        np.testing.assert_array_equal(dones, r_dones, err_msg=f"dones at step {k}")
        for i in range(n):
            if not dones[i]:
                assert "terminal_observation" not in infos[i] and "TimeLimit.truncated" not in infos[i]
                continue
            assert infos[i]["TimeLimit.truncated"] is r_infos[i]["TimeLimit.truncated"]
            np.testing.assert_array_equal(np.asarray(infos[i]["terminal_observation"], dtype=np.float32),
                                          r_infos[i]["terminal_observation"])
            n_trunc += infos[i]["TimeLimit.truncated"]
            n_term += not infos[i]["TimeLimit.truncated"]
    assert n_term > 0 and n_trunc > 0


def test_terminal_observation_is_a_float32_observation():
    """SB3 turns terminal_observation into a tensor (PPO bootstraps truncated episodes from it), so it must be
    a numeric array of the observation's shape, as DummyVecEnv gives -- also when all sub-envs end together."""
    n, T = 3, 5
    env = make_sb3_vec_env("UWManip-Position-v0", n, seed=0, max_episode_steps=T)
    env.reset()
    for _ in range(T):
        obs, rew, dones, infos = env.step(np.zeros((n, 3), dtype=np.float32))
    assert dones.all()
    for i in range(n):
        term = infos[i]["terminal_observation"]
        assert infos[i]["TimeLimit.truncated"] is True
        assert isinstance(term, np.ndarray) and term.shape == env.observation_space.shape, term.shape
        assert term.dtype == np.float32, f"terminal_observation has dtype {term.dtype}"
        assert env.observation_space.contains(term)


def test_done_infos_carry_the_final_steps_info_like_dummy_vec_env():
    """SB3 convention (DummyVecEnv): the info of a done sub-env is the info of its final step (next to
    terminal_observation); so the info_keys entries of a done sub-env belong to the episode that ended."""
    n, steps = 3, 25
    actions = draw_actions(2, n, steps)
    ours = make_sb3_vec_env("UWManip-Track-v0", n, seed=11, info_keys=INFO_KEYS, **STAGGER_KW)
    ref = dummy_vec_env("UWManip-Track-v0", n, **STAGGER_KW)
    ref.seed(11)
    got, want = run(ours, actions), run(ref, actions)
    bad = {}
    for k in range(1, steps + 1):
        for i in range(n):
            for key in INFO_KEYS:
                if not np.array_equal(np.asarray(got[k][3][i][key]), np.asarray(want[k][3][i][key])):
                    bad.setdefault(("done" if got[k][2][i] else "running", key), []).append(k)
    assert any(got[k][2].any() for k in range(1, steps + 1))
    assert not bad, "info entries differing from DummyVecEnv ((sub-env state, key): steps): " + "; ".join(
        f"{key}: {v[:4]}" for key, v in sorted(bad.items()))


# ---- info_keys -----------------------------------------------------------------------------------------------------
def test_info_keys_puts_tau_dis_in_each_info():
    n, steps = 2, 6
    actions = draw_actions(3, n, steps, push_first=False)
    env = make_sb3_vec_env("UWManip-Track-v0", n, seed=4, info_keys=("tau_dis",))
    env.reset()
    assert all(set(i) == {"tau_dis"} for i in env.reset_infos)
    singles = [gym.make("UWManip-Track-v0") for _ in range(n)]
    for i, s in enumerate(singles):
        _, info = s.reset(seed=4 + i)
        np.testing.assert_array_equal(env.reset_infos[i]["tau_dis"], info["tau_dis"])
    for a in actions:
        _, _, dones, infos = env.step(a)
        assert not dones.any()
        for i, s in enumerate(singles):
            assert set(infos[i]) == {"tau_dis"}
            _, _, _, _, info = s.step(a[i])
            assert np.shape(infos[i]["tau_dis"]) == (3,)
            np.testing.assert_array_equal(infos[i]["tau_dis"], info["tau_dis"])
    # without info_keys the running infos stay empty
    plain = make_sb3_vec_env("UWManip-Track-v0", n, seed=4)
    plain.reset()
    assert plain.step(actions[0])[3] == [{}, {}]


# ---- VecMonitor ----------------------------------------------------------------------------------------------------
def test_vec_monitor_reports_episode_returns():
    n, T = 2, 10
    actions = draw_actions(5, n, 2 * T, push_first=False)
    env = VecMonitor(make_sb3_vec_env("UWManip-Position-v0", n, seed=6, max_episode_steps=T))
    env.reset()
    returns = np.zeros(n, dtype=np.float32)
    for k in range(T):
        _, rew, dones, infos = env.step(actions[k])
        returns += rew
        if k < T - 1:
            assert not dones.any() and all("episode" not in i for i in infos)
    assert dones.all()
    for i in range(n):
        ep = infos[i]["episode"]
        assert ep["l"] == T
        assert ep["r"] == pytest.approx(float(returns[i]), rel=1e-5)
        single = gym.make("UWManip-Position-v0")
        single.reset(seed=6 + i)
        ret = sum(single.step(actions[k, i])[1] for k in range(T))
        assert ep["r"] == pytest.approx(ret, rel=1e-5)
        assert ep["r"] < 0
    for k in range(T, 2 * T - 1):                          # the next episode counts from 0 again
        _, _, dones, infos = env.step(actions[k])
        assert not dones.any() and all("episode" not in i for i in infos)


# ---- PPO -----------------------------------------------------------------------------------------------------------
def _ppo_rollout(env, total=128, seed=0):
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=seed, device="cpu")
    model.learn(total)
    buf = model.rollout_buffer
    return model, buf.observations.copy(), buf.actions.copy(), buf.rewards.copy(), buf.episode_starts.copy()


def test_ppo_trains_on_the_adapter():
    env = VecCheckNan(make_sb3_vec_env("UWManip-Track-v0", 4, seed=0), raise_exception=True)
    model, obs, actions, rewards, _ = _ppo_rollout(env)
    assert model.num_timesteps == 128
    assert obs.reshape(-1, env.observation_space.shape[0]).shape == (32 * 4, env.observation_space.shape[0])
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards)) and np.all(rewards <= 0)


def test_ppo_trains_through_episode_ends():
    """With short episodes PPO sees truncations (and bootstraps from terminal_observation) during training."""
    env = VecMonitor(make_sb3_vec_env("UWManip-Position-v0", 4, seed=0, max_episode_steps=10))
    model, _, _, _, starts = _ppo_rollout(env)
    assert model.num_timesteps == 128
    assert starts[1:].any()
    assert len(model.ep_info_buffer) > 0


def test_ppo_seeding_is_reproducible():
    env = make_sb3_vec_env("UWManip-Track-v0", 4, disturbance="rough", randomize=True)
    env.seed(0)
    first = env.reset()
    env.seed(0)
    np.testing.assert_array_equal(env.reset(), first)
    runs = [_ppo_rollout(make_sb3_vec_env("UWManip-Track-v0", 4, disturbance="rough", randomize=True))[1:]
            for _ in range(2)]
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    # PPO's seed reaches the env: another seed, another first rollout
    other = _ppo_rollout(make_sb3_vec_env("UWManip-Track-v0", 4, disturbance="rough", randomize=True), seed=1)
    assert not np.array_equal(runs[0][0], other[1])

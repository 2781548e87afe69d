"""Tests of the native batched vector env UWManipVectorEnv: construction through gym.make_vec, bit-equality of
every sub-env with the single env, autoreset (next-step and same-step), divergence, input validation,
Gymnasium's vector-env conventions (checked against its own SyncVectorEnv reference) and seeding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.utils.env_match import check_environments_match
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import uwmanip_gym
from uwmanip_gym import ArmParams
from uwmanip_gym.envs import UWManipVectorEnv
from uwmanip_gym.envs import vector_env as V

ENV_IDS = uwmanip_gym.ENV_IDS
TOL = 1e-12                                 # the required batched-vs-single agreement (exact in practice)
N_SMALL, N_LARGE = 3, 40                    # below and above the parallel-kernel threshold
INFO_VECTOR_KEYS = ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "ee_pos", "ee_ref", "current", "tau_dis", "tau")
INFO_SCALAR_KEYS = ("t", "payload_mass", "reward_tracking", "reward_velocity", "reward_effort", "diverged")
ALL_INFO_KEYS = INFO_VECTOR_KEYS + INFO_SCALAR_KEYS
# staggered episode ends: a low speed limit makes sub-envs diverge at different steps, the time limit truncates
STAGGER_KW = dict(disturbance="paper", max_joint_speed=2.0, max_episode_steps=8)


def test_kernel_threshold_splits_the_two_batch_sizes():
    """N_SMALL runs the serial kernel and N_LARGE the parallel one (the tests below rely on it)."""
    assert N_SMALL < V.PARALLEL_MIN_ENVS <= N_LARGE


def make_vec(env_id, n, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def make_sync(env_id, n, autoreset_mode=AutoresetMode.NEXT_STEP, max_episode_steps=None, **kwargs):
    """Gymnasium's reference vectorisation: n independent gym.make envs."""
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": autoreset_mode}, **kwargs)


def copy_info(info):
    return {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v) for k, v in info.items()}


def single_rollout(env_id, seed, actions, **kwargs):
    """gym.make env: reset(seed) then the actions; returns obs (T+1, size), rewards, terminated, truncated
    (T,) and the infos (T+1 dicts)."""
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    observations, infos, rewards, terms, truncs = [obs.copy()], [copy_info(info)], [], [], []
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        observations.append(obs.copy())
        infos.append(copy_info(info))
        rewards.append(r)
        terms.append(te)
        truncs.append(tr)
    env.close()
    return np.array(observations), np.array(rewards), np.array(terms), np.array(truncs), infos


def vector_rollout(venv, seed, actions):
    """actions: (N, T, 3). Returns obs (T+1, N, size), rewards/terminated/truncated (T, N), infos (T+1)."""
    obs, info = venv.reset(seed=seed)
    observations, infos, rewards, terms, truncs = [obs.copy()], [copy_info(info)], [], [], []
    for t in range(actions.shape[1]):
        obs, r, te, tr, info = venv.step(actions[:, t])
        observations.append(obs.copy())
        infos.append(copy_info(info))
        rewards.append(r.copy())
        terms.append(te.copy())
        truncs.append(tr.copy())
    return np.array(observations), np.array(rewards), np.array(terms), np.array(truncs), infos


def draw_actions(seed, n, steps, scale=1.3, joints=3):
    """Per-sub-env action sequences (N, T, joints), partly outside [-1, 1] so that clipping is exercised."""
    return np.random.default_rng(seed).uniform(-scale, scale, size=(n, steps, joints)).astype(np.float32)


def assert_close(actual, expected, what):
    np.testing.assert_allclose(np.asarray(actual, dtype=float), np.asarray(expected, dtype=float),
                               rtol=0, atol=TOL, err_msg=what)


def assert_info_row_equals(vinfo, i, sinfo, what):
    """Row i of a batched info equals a single env's info, key by key."""
    assert set(k for k in vinfo if not k.startswith("_")) >= set(sinfo), what
    for key in sinfo:
        if key == "diverged":
            assert bool(vinfo[key][i]) == bool(sinfo[key]), f"{what}: {key}"
        else:
            assert_close(vinfo[key][i], sinfo[key], f"{what}: {key}")


# ---- construction --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_returns_native_vector_env(env_id):
    n = 4
    venv = make_vec(env_id, n)
    single = gym.make(env_id)
    assert isinstance(venv.unwrapped, UWManipVectorEnv)
    assert venv.num_envs == n
    assert venv.unwrapped.max_episode_steps == single.spec.max_episode_steps == venv.spec.max_episode_steps
    assert venv.unwrapped.max_episode_steps == round(uwmanip_gym.registry.task(env_id).duration / 0.01)
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space == batch_space(single.observation_space, n)
    assert venv.action_space == batch_space(single.action_space, n)
    assert venv.observation_space.shape == (n, single.observation_space.shape[0])
    assert venv.action_space.shape == (n, uwmanip_gym.registry.n_joints(env_id))
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    venv.close()
    single.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_defaults_to_vector_entry_point_and_passes_kwargs(env_id):
    venv = gym.make_vec(env_id, num_envs=2, max_episode_steps=5, encoder_only=True, autoreset_mode="same_step")
    assert isinstance(venv.unwrapped, UWManipVectorEnv)
    assert venv.unwrapped.max_episode_steps == 5
    joints = uwmanip_gym.registry.n_joints(env_id)
    assert venv.single_observation_space.shape == (uwmanip_gym.ObsLayout(True, joints).size,) == (4 * joints,)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


# ---- batched == single ---------------------------------------------------------------------------------------------
def _check_batched_equals_single(env_id, n, seeds, vector_seed, steps=20, **kwargs):
    actions = draw_actions(1000 + n, n, steps, joints=uwmanip_gym.registry.n_joints(env_id))
    venv = make_vec(env_id, n, **kwargs)
    v_obs, v_rew, v_term, v_trunc, v_infos = vector_rollout(venv, vector_seed, actions)
    assert v_obs.dtype == np.float32
    for i in range(n):
        s_obs, s_rew, s_term, s_trunc, s_infos = single_rollout(env_id, seeds[i], actions[i], **kwargs)
        assert not s_term.any() and not s_trunc.any()
        assert_close(v_obs[:, i], s_obs, f"obs of sub-env {i}")
        assert_close(v_rew[:, i], s_rew, f"rewards of sub-env {i}")
        np.testing.assert_array_equal(v_term[:, i], s_term)
        np.testing.assert_array_equal(v_trunc[:, i], s_trunc)
        for t in range(steps + 1):
            assert_info_row_equals(v_infos[t], i, s_infos[t], f"info of sub-env {i} at step {t}")
        if kwargs.get("randomize"):
            task_v = venv.unwrapped.episode_tasks[i]
            env = gym.make(env_id, **kwargs)
            env.reset(seed=seeds[i])
            model = env.unwrapped.nominal_model
            np.testing.assert_array_equal(task_v.vector(model), env.unwrapped.episode_task.vector(model))
    venv.close()


@pytest.mark.parametrize("randomize", [False, True], ids=["fixed", "randomize"])
@pytest.mark.parametrize("n", [N_SMALL, N_LARGE], ids=["serial", "parallel"])
@pytest.mark.parametrize("disturbance", ["paper", "rough"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_batched_equals_single_seed_list(env_id, disturbance, n, randomize):
    seeds = [int(s) for s in np.random.default_rng(n).choice(10 ** 6, size=n, replace=False)]
    _check_batched_equals_single(env_id, n, seeds, seeds, disturbance=disturbance, randomize=randomize)


@pytest.mark.parametrize("n", [N_SMALL, N_LARGE], ids=["serial", "parallel"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_batched_equals_single_int_seed_means_seed_plus_index(env_id, n):
    s = 4242
    _check_batched_equals_single(env_id, n, [s + i for i in range(n)], s, disturbance="rough")


def test_batched_equals_single_encoder_only():
    seeds = [5, 17, 99]
    _check_batched_equals_single("UWManip-Track-v0", 3, seeds, seeds, encoder_only=True, randomize=True)


# ---- autoreset -----------------------------------------------------------------------------------------------------
SEEDS3 = [3, 40, 500]


def _single_two_episodes(env_id, seed, first_actions, second_actions, max_episode_steps, **kwargs):
    """A single env: reset(seed), first_actions, then reset() without seed and second_actions."""
    env = gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)
    env.reset(seed=seed)
    first = []
    for a in first_actions:
        o, r, te, tr, inf = env.step(a)
        first.append((o.copy(), r, te, tr, copy_info(inf)))
    obs, info = env.reset()
    new_start = (obs.copy(), copy_info(info))
    second = []
    for a in second_actions:
        o, r, te, tr, inf = env.step(a)
        second.append((o.copy(), r, te, tr, copy_info(inf)))
    env.close()
    return first, new_start, second


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_next_step_autoreset_after_truncation(env_id):
    n, T = 3, 5
    actions = draw_actions(7, n, 2 * T + 2, joints=uwmanip_gym.registry.n_joints(env_id))
    venv = make_vec(env_id, n, max_episode_steps=T)
    venv.reset(seed=SEEDS3)
    results = [venv.step(actions[:, k]) for k in range(2 * T + 1)]
    for i, seed in enumerate(SEEDS3):
        # vector step T+1 (index T) ignores the action; the new episode's steps use actions T+1 ...
        first, (obs0, info0), second = _single_two_episodes(env_id, seed, actions[i, :T], actions[i, T + 1:2 * T + 1],
                                                            T)
        for k in range(T):
            obs, rew, te, tr, info = results[k]
            assert_close(obs[i], first[k][0], f"obs of sub-env {i} at step {k + 1}")
            assert_close(rew[i], first[k][1], f"reward of sub-env {i} at step {k + 1}")
            assert not te[i]
            assert bool(tr[i]) == (k == T - 1) == bool(first[k][3])
        obs, rew, te, tr, info = results[T]
        assert_close(obs[i], obs0, f"first obs of the new episode of sub-env {i}")
        assert rew[i] == 0.0
        assert not te[i] and not tr[i]
        assert_info_row_equals(info, i, info0, f"reset info of sub-env {i}")
        for k in range(T):
            obs, rew, te, tr, info = results[T + 1 + k]
            assert_close(obs[i], second[k][0], f"obs of sub-env {i} at new-episode step {k + 1}")
            assert_close(rew[i], second[k][1], f"reward of sub-env {i} at new-episode step {k + 1}")
            assert_info_row_equals(info, i, second[k][4], f"info of sub-env {i} at new-episode step {k + 1}")
            assert bool(tr[i]) == (k == T - 1) and not te[i]


def test_next_step_autoreset_ignores_the_action_of_the_resetting_sub_env():
    n, T = 3, 4
    runs = []
    for big in (0.0, 1.0):
        venv = make_vec("UWManip-Track-v0", n, max_episode_steps=T)
        venv.reset(seed=11)
        for _ in range(T):
            venv.step(np.zeros((n, 3), dtype=np.float32))
        runs.append(venv.step(np.full((n, 3), big, dtype=np.float32)))
    for a, b in zip(runs[0][:4], runs[1][:4]):
        np.testing.assert_array_equal(a, b)
    assert data_equivalence(runs[0][4], runs[1][4], exact=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_step_autoreset_after_truncation(env_id):
    n, T = 3, 5
    actions = draw_actions(8, n, 2 * T, joints=uwmanip_gym.registry.n_joints(env_id))
    venv = make_vec(env_id, n, max_episode_steps=T, autoreset_mode="same_step")
    venv.reset(seed=SEEDS3)
    results = [venv.step(actions[:, k]) for k in range(2 * T)]
    for k in range(T - 1):
        assert not any(key.startswith("final") or key.startswith("_final") for key in results[k][4])
    for i, seed in enumerate(SEEDS3):
        # same-step mode: no action is ignored, the new episode starts with action T
        first, (obs0, info0), second = _single_two_episodes(env_id, seed, actions[i, :T], actions[i, T:2 * T], T)
        obs, rew, te, tr, info = results[T - 1]
        assert tr[i] and not te[i]
        assert_close(rew[i], first[-1][1], f"reward of the ending step of sub-env {i}")
        assert_close(obs[i], obs0, f"the ending step returns the new episode's first obs (sub-env {i})")
        assert "final_obs" in info and "final_info" in info
        assert info["_final_obs"][i] and info["_final_info"][i]
        assert_close(np.asarray(info["final_obs"][i], dtype=float), first[-1][0], f"final_obs of sub-env {i}")
        assert_info_row_equals(info["final_info"], i, first[-1][4], f"final_info of sub-env {i}")
        for k in range(T):
            obs, rew, te, tr, info = results[T + k]
            assert_close(rew[i], second[k][1], f"reward of sub-env {i} at new-episode step {k + 1}")
            assert bool(tr[i]) == (k == T - 1) == bool(second[k][3]) and not te[i]
            if k < T - 1:
                assert_close(obs[i], second[k][0], f"obs of sub-env {i} at new-episode step {k + 1}")
                assert_info_row_equals(info, i, second[k][4], f"info of sub-env {i} at new-episode step {k + 1}")
            else:
                assert_close(np.asarray(info["final_obs"][i], dtype=float), second[k][0],
                             f"final_obs of the second episode of sub-env {i}")


def test_same_step_final_obs_is_an_object_array_of_observations():
    """Gymnasium's layout (SyncVectorEnv): infos["final_obs"] is a (N,) object array whose done entries are the
    float32 observations, also when every sub-env ends at the same step (as on truncation)."""
    n, T = 3, 4
    venv = make_vec("UWManip-Position-v0", n, max_episode_steps=T, autoreset_mode="same_step")
    venv.reset(seed=0)
    for _ in range(T):
        obs, rew, te, tr, info = venv.step(np.zeros((n, 3), dtype=np.float32))
    assert tr.all()
    final = info["final_obs"]
    assert final.dtype == object and final.shape == (n,), f"final_obs has shape {final.shape}"
    for i in range(n):
        assert isinstance(final[i], np.ndarray) and final[i].dtype == np.float32
        assert final[i].shape == venv.single_observation_space.shape
        assert venv.single_observation_space.contains(final[i])


def test_same_step_masks_with_staggered_episode_ends():
    """Only the sub-envs that end get final_obs / final_info; final_obs[i] is their last observation."""
    n = 4
    actions = np.zeros((n, 40, 3), dtype=np.float32)
    actions[0] = 1.0
    actions[1] = 0.5
    actions[2] = draw_actions(3, 1, 40, scale=1.0)[0]
    kw = dict(STAGGER_KW)
    venv = make_vec("UWManip-Position-v0", n, autoreset_mode="same_step", **kw)
    ref = make_sync("UWManip-Position-v0", n, AutoresetMode.SAME_STEP, **kw)
    venv.reset(seed=21)
    ref.reset(seed=21)
    partial_seen = False
    for k in range(40):
        obs, rew, te, tr, info = venv.step(actions[:, k])
        r_obs, r_rew, r_te, r_tr, r_info = ref.step(actions[:, k])
        np.testing.assert_array_equal(obs, r_obs)
        np.testing.assert_array_equal(rew, r_rew)
        np.testing.assert_array_equal(te, r_te)
        # (whether a sub-env that diverges on its last step is also truncated is a separate test)
        np.testing.assert_array_equal(te | tr, r_te | r_tr)
        done = te | tr
        if not done.any():
            assert "final_obs" not in info and "_final_obs" not in info
            continue
        partial_seen |= bool(done.any() and not done.all())
        np.testing.assert_array_equal(info["_final_obs"], done)
        np.testing.assert_array_equal(info["_final_info"], done)
        for i in range(n):
            if done[i]:
                np.testing.assert_array_equal(np.asarray(info["final_obs"][i], dtype=np.float32),
                                              r_info["final_obs"][i])
                for key in ALL_INFO_KEYS:
                    np.testing.assert_array_equal(info["final_info"][key][i], r_info["final_info"][key][i])
                assert bool(info["final_info"]["diverged"][i]) == bool(te[i])
            else:
                assert info["final_obs"][i] is None
    assert partial_seen, "the scenario should end some, but not all, sub-envs at one step"


def test_same_step_infos_of_a_restarted_sub_env_are_its_reset_info():
    """Gymnasium (SyncVectorEnv, same-step): at the ending step, infos (outside final_info) of a done sub-env are
    the reset info of its new episode -- all keys consistently, the reward terms and diverged included."""
    n, T = 2, 4
    actions = draw_actions(5, n, T)
    venv = make_vec("UWManip-Track-v0", n, max_episode_steps=T, autoreset_mode="same_step")
    venv.reset(seed=SEEDS3[:n])
    for k in range(T):
        obs, rew, te, tr, info = venv.step(actions[:, k])
    assert tr.all()
    for i in range(n):
        _, (obs0, info0), _ = _single_two_episodes("UWManip-Track-v0", SEEDS3[i], actions[i], [], T)
        assert_close(obs[i], obs0, "obs")
        for key in ALL_INFO_KEYS:
            if key == "diverged":
                assert bool(info[key][i]) == info0[key], key
            else:
                assert_close(info[key][i], info0[key], f"infos[{key!r}] of restarted sub-env {i}")


@pytest.mark.parametrize("n", [4, N_LARGE], ids=["serial", "parallel"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next_step", "same_step"])
def test_matches_gymnasium_sync_vector_env_exactly(mode, n):
    """The reference: Gymnasium's own SyncVectorEnv over gym.make envs, with staggered terminations and
    truncations; obs, rewards, flags and the whole infos dict (masks, final_obs, final_info) are identical."""
    steps = 30
    actions = draw_actions(77, n, steps, scale=1.0)
    actions[::3] = 1.0                       # every third sub-env pushes hard and diverges early
    venv = make_vec("UWManip-Position-v0", n, autoreset_mode=mode, **STAGGER_KW)
    ref = make_sync("UWManip-Position-v0", n, mode, **STAGGER_KW)
    seeds = list(range(100, 100 + n))
    o, i = venv.reset(seed=seeds)
    r_o, r_i = ref.reset(seed=seeds)
    assert data_equivalence(o, r_o, exact=True) and data_equivalence(i, r_i, exact=True)
    n_term = n_trunc = 0
    mismatches: dict[str, list[int]] = {}
    for k in range(steps):
        out = venv.step(actions[:, k])
        r_out = ref.step(actions[:, k])
        diffs = [name for name, a, b in zip(("obs", "rewards", "terminated", "truncated"), out[:4], r_out[:4])
                 if not data_equivalence(a, b, exact=True)]
        for key in set(out[4]) | set(r_out[4]):
            if key not in out[4] or key not in r_out[4]:
                diffs.append(f"infos[{key!r}] missing")
            elif isinstance(r_out[4][key], dict):         # final_info: entries count only where masked in
                ours, theirs = out[4][key], r_out[4][key]
                for sub in set(ours) | set(theirs):
                    if sub.startswith("_") or sub not in ours or sub not in theirs:
                        if not data_equivalence(ours.get(sub), theirs.get(sub), exact=True):
                            diffs.append(f"infos[{key!r}][{sub!r}]")
                        continue
                    m = theirs["_" + sub]
                    if not data_equivalence(ours[sub][m], theirs[sub][m], exact=True):
                        diffs.append(f"infos[{key!r}][{sub!r}] (masked-in rows)")
            elif not data_equivalence(out[4][key], r_out[4][key], exact=True):
                diffs.append(f"infos[{key!r}]")
        for d in diffs:
            mismatches.setdefault(d, []).append(k + 1)
        n_term += int(out[2].sum())
        n_trunc += int(out[3].sum())
    assert n_term > 0 and n_trunc > 0
    assert not mismatches, "differences from SyncVectorEnv (name: steps): " + "; ".join(
        f"{name}: {steps_[:5]}" for name, steps_ in sorted(mismatches.items()))


def test_divergence_on_the_last_step_flags_like_the_single_env():
    """A sub-env that diverges on its max_episode_steps-th step: the single gym.make env (TimeLimit) reports
    terminated and truncated; the batched env must report the same flags."""
    kw = dict(params=ArmParams(fluid_density=0.0), disturbance="none", max_joint_speed=0.01)
    env = gym.make("UWManip-Position-v0", max_episode_steps=1, **kw)
    env.reset(seed=0)
    _, _, s_te, s_tr, _ = env.step(np.ones(3, dtype=np.float32))
    venv = make_vec("UWManip-Position-v0", 2, max_episode_steps=1, **kw)
    venv.reset(seed=0)
    _, _, te, tr, _ = venv.step(np.ones((2, 3), dtype=np.float32))
    assert s_te and te[0]
    assert bool(tr[0]) == bool(s_tr), f"single env truncated={s_tr}, vector env truncated={tr[0]}"


# ---- divergence ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [N_SMALL, N_LARGE], ids=["serial", "parallel"])
def test_divergence_terminates(n):
    kw = dict(params=ArmParams(fluid_density=0.0), disturbance="none", max_joint_speed=0.01)
    venv = make_vec("UWManip-Position-v0", n, **kw)
    obs0, _ = venv.reset(seed=1)
    obs, rew, te, tr, info = venv.step(np.ones((n, 3), dtype=np.float32))
    assert te.all() and not tr.any()
    assert info["diverged"].dtype == bool and info["diverged"].all() and info["_diverged"].all()
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    for key in INFO_VECTOR_KEYS:
        assert np.all(np.isfinite(info[key])), key
    env = gym.make("UWManip-Position-v0", **kw)
    env.reset(seed=1)
    s_obs, s_rew, s_te, _, s_info = env.step(np.ones(3, dtype=np.float32))
    assert s_te and s_info["diverged"]
    assert_close(obs[0], s_obs, "obs after divergence")
    assert_close(rew[0], s_rew, "reward after divergence")
    # next-step autoreset: a fresh episode, reward 0, not done
    obs, rew, te, tr, info = venv.step(np.ones((n, 3), dtype=np.float32))
    assert not te.any() and not tr.any() and not info["diverged"].any()
    np.testing.assert_array_equal(rew, 0.0)
    assert np.all(np.isfinite(obs))


def test_divergence_only_flags_the_diverging_sub_env():
    venv = make_vec("UWManip-Position-v0", 3, disturbance="none", max_joint_speed=2.0)
    venv.reset(seed=0)
    acts = np.zeros((3, 3), dtype=np.float32)
    acts[0] = 1.0
    for _ in range(3):
        obs, rew, te, tr, info = venv.step(acts)
    np.testing.assert_array_equal(te, [True, False, False])
    np.testing.assert_array_equal(info["diverged"], [True, False, False])


# ---- bad input -----------------------------------------------------------------------------------------------------
@pytest.fixture
def venv3():
    venv = make_vec("UWManip-Track-v0", 3)
    venv.reset(seed=0)
    return venv


@pytest.mark.parametrize("shape", [(3,), (3, 2), (4, 3), (2, 3), (3, 3, 1), (1, 9)])
def test_wrong_action_shape_raises(venv3, shape):
    with pytest.raises(ValueError, match="shape"):
        venv3.step(np.zeros(shape, dtype=np.float32))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_naming_the_sub_env(venv3, bad):
    a = np.zeros((3, 3), dtype=np.float32)
    a[1, 2] = bad
    with pytest.raises(ValueError, match=r"NaN or inf.*\[1\]"):
        venv3.step(a)
    a[2, 0] = bad
    with pytest.raises(ValueError, match=r"\[1, 2\]"):
        venv3.step(a)


def test_rejected_step_leaves_the_state_untouched():
    a = draw_actions(2, 3, 3)
    ref = make_vec("UWManip-Track-v0", 3)
    ref.reset(seed=9)
    venv = make_vec("UWManip-Track-v0", 3)
    venv.reset(seed=9)
    bad = a[:, 0].copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        venv.step(bad)
    with pytest.raises(ValueError):
        venv.step(np.zeros((2, 3), dtype=np.float32))
    for k in range(3):
        out, r_out = venv.step(a[:, k]), ref.step(a[:, k])
        for x, y in zip(out[:4], r_out[:4]):
            np.testing.assert_array_equal(x, y)


def test_non_numeric_actions_raise(venv3):
    with pytest.raises(ValueError):
        venv3.step(np.full((3, 3), "a"))


def test_integer_actions_are_accepted_like_floats():
    a = make_vec("UWManip-Track-v0", 2)
    b = make_vec("UWManip-Track-v0", 2)
    a.reset(seed=4)
    b.reset(seed=4)
    out_i = a.step(np.array([[1, 0, -1], [0, 1, 0]]))
    out_f = b.step(np.array([[1.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
    np.testing.assert_array_equal(out_i[0], out_f[0])
    np.testing.assert_array_equal(out_i[1], out_f[1])


def test_step_before_reset_raises():
    venv = make_vec("UWManip-Track-v0", 2)
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        venv.step(np.zeros((2, 3), dtype=np.float32))


@pytest.mark.parametrize("seeds", [[1, 2], [1, 2, 3, 4], []])
def test_wrong_number_of_seeds_raises(venv3, seeds):
    with pytest.raises(ValueError, match="3 seeds"):
        venv3.reset(seed=seeds)


@pytest.mark.parametrize("num_envs,error", [(0, ValueError), (-1, ValueError), (2 ** 21, ValueError),
                                            (2.5, TypeError), ("3", TypeError), (None, TypeError),
                                            (True, TypeError)])
def test_invalid_num_envs_raises(num_envs, error):
    with pytest.raises(error, match="num_envs"):
        UWManipVectorEnv(num_envs, task="track")


@pytest.mark.parametrize("num_envs,error", [(0, ValueError), (-1, ValueError), (2.5, TypeError)])
def test_invalid_num_envs_raises_through_make_vec(num_envs, error):
    with pytest.raises(error, match="num_envs"):
        make_vec("UWManip-Track-v0", num_envs)


@pytest.mark.parametrize("steps,error", [(0, ValueError), (-3, ValueError), (2.5, TypeError), (True, TypeError)])
def test_invalid_max_episode_steps_raises(steps, error):
    with pytest.raises(error, match="max_episode_steps"):
        UWManipVectorEnv(2, max_episode_steps=steps)


@pytest.mark.parametrize("mode", ["bogus", "", AutoresetMode.DISABLED])
def test_unknown_autoreset_mode_raises(mode):
    with pytest.raises(ValueError, match="autoreset_mode"):
        UWManipVectorEnv(2, autoreset_mode=mode)


def test_autoreset_mode_enum_accepted():
    venv = UWManipVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


@pytest.mark.parametrize("render_mode", ["rgb_array", "human"])
def test_render_mode_raises(render_mode):
    with pytest.raises(ValueError, match="render"):
        UWManipVectorEnv(2, render_mode=render_mode)
    with pytest.raises(ValueError, match="render"):
        make_vec("UWManip-Track-v0", 2, render_mode=render_mode)


@pytest.mark.parametrize("kwargs", [{"disturbance": "bogus"}, {"dt": 0}, {"dt": -0.01}, {"substeps": 0},
                                    {"task": "swim"}, {"path": "nowhere"}, {"max_joint_speed": 0.0},
                                    {"reward_weights": (1.0, -1.0, 0.0)}, {"params": "not params"},
                                    {"randomize": "no"}, {"dt": True}],
                         ids=lambda kw: next(iter(kw)))
def test_invalid_env_kwargs_raise(kwargs):
    name, value = next(iter(kwargs.items()))
    error = TypeError if name in ("params", "randomize") or value is True else ValueError
    with pytest.raises(error, match=name):
        UWManipVectorEnv(2, **kwargs)
    if "task" not in kwargs:
        with pytest.raises(error, match=name):
            make_vec("UWManip-Position-v0", 2, **kwargs)


# ---- Gymnasium vector-env conventions ------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_environments_match_sync(env_id):
    """gymnasium.utils.env_match against Gymnasium's own SyncVectorEnv (obs, rewards, flags and infos). The
    checker compares the flags with ``==`` and ``if``, so it takes one sub-env only (the batched comparison
    is test_matches_gymnasium_sync_vector_env_exactly)."""
    check_environments_match(make_vec(env_id, 1, disturbance="rough"), make_sync(env_id, 1, disturbance="rough"),
                             num_steps=30, seed=5, info_comparison="equivalence")
    # one sub-env, with time-limit resets inside the checked steps
    check_environments_match(make_vec(env_id, 1, max_episode_steps=5), make_sync(env_id, 1, max_episode_steps=5),
                             num_steps=13, seed=6, info_comparison="equivalence")


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_returned_data_follow_vector_env_conventions(mode):
    n = 4
    venv = make_vec("UWManip-Position-v0", n, autoreset_mode=mode, **STAGGER_KW)
    assert isinstance(venv.metadata["autoreset_mode"], AutoresetMode)
    assert venv.metadata["autoreset_mode"] is {"next_step": AutoresetMode.NEXT_STEP,
                                               "same_step": AutoresetMode.SAME_STEP}[mode]
    assert venv.render_mode is None
    venv.action_space.seed(3)
    obs, infos = venv.reset(seed=3)
    outputs = [(obs, None, None, None, infos)]
    for _ in range(25):
        a = venv.action_space.sample()
        a[0] = 1.0
        outputs.append(venv.step(a))
    for k, (obs, rew, te, tr, infos) in enumerate(outputs):
        assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 and obs.shape == venv.observation_space.shape
        assert venv.observation_space.contains(obs), f"step {k}"
        if k:
            assert isinstance(rew, np.ndarray) and rew.shape == (n,) and np.issubdtype(rew.dtype, np.floating)
            for flags in (te, tr):
                assert isinstance(flags, np.ndarray) and flags.dtype == np.bool_ and flags.shape == (n,)
            assert np.all(np.isfinite(rew)) and np.all(rew <= 0.0)
        assert isinstance(infos, dict)
        for key, value in infos.items():
            if key.startswith("_"):
                continue
            mask = infos.get("_" + key)
            assert isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,), key
            if isinstance(value, dict):
                continue
            assert isinstance(value, np.ndarray) and value.shape[0] == n, key
        for key in ALL_INFO_KEYS:
            assert key in infos and infos["_" + key].all(), key
        assert infos["diverged"].dtype == np.bool_
    assert any(o[2] is not None and o[2].any() for o in outputs) and any(o[3] is not None and o[3].any()
                                                                         for o in outputs)


def test_returned_arrays_are_not_reused_between_steps():
    venv = make_vec("UWManip-Track-v0", 3)
    obs, infos = venv.reset(seed=0)
    kept = [(obs, infos, obs.copy(), copy_info(infos))]
    for k in range(3):
        obs, rew, te, tr, infos = venv.step(draw_actions(k, 3, 1)[:, 0])
        kept.append((obs, infos, obs.copy(), copy_info(infos)))
    for obs, infos, obs_copy, infos_copy in kept:
        np.testing.assert_array_equal(obs, obs_copy)
        for key in INFO_VECTOR_KEYS + ("t",):
            np.testing.assert_array_equal(infos[key], infos_copy[key])


# ---- seeding -------------------------------------------------------------------------------------------------------
def _batch(venv, seed, actions):
    obs, rew, te, tr, infos = vector_rollout(venv, seed, actions)
    return obs, rew, infos


def test_same_seed_same_batch_and_same_seed_after_a_run():
    venv = make_vec("UWManip-Track-v0", 4, disturbance="rough", randomize=True)
    actions = draw_actions(0, 4, 15)
    obs_a, rew_a, inf_a = _batch(venv, 123, actions)
    obs_b, rew_b, inf_b = _batch(venv, 123, actions)        # same seed after a run: the same again
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    for a, b in zip(inf_a, inf_b):
        assert data_equivalence(a, b, exact=True)
    other = make_vec("UWManip-Track-v0", 4, disturbance="rough", randomize=True)
    obs_c, rew_c, _ = _batch(other, 123, actions)           # and in another instance
    np.testing.assert_array_equal(obs_a, obs_c)
    np.testing.assert_array_equal(rew_a, rew_c)
    # the sub-envs of one seeded batch differ from each other (seed + i)
    assert len({row.tobytes() for row in obs_a[0]}) == 4


def test_unseeded_resets_differ():
    venv = make_vec("UWManip-Track-v0", 3, disturbance="paper", randomize=True)
    obs1, _ = venv.reset()
    obs2, _ = venv.reset()
    assert not np.array_equal(obs1, obs2)
    obs3, _ = make_vec("UWManip-Track-v0", 3, disturbance="paper", randomize=True).reset()
    assert not np.array_equal(obs1, obs3)
    # after a seeded reset, unseeded resets continue a seeded stream: reproducible
    a = make_vec("UWManip-Track-v0", 3, randomize=True)
    b = make_vec("UWManip-Track-v0", 3, randomize=True)
    a.reset(seed=8)
    b.reset(seed=8)
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])


def test_seed_list_with_repeats_and_none():
    venv = make_vec("UWManip-Track-v0", 3, disturbance="rough", randomize=True)
    obs, infos = venv.reset(seed=[31, None, 31])
    np.testing.assert_array_equal(obs[0], obs[2])
    assert not np.array_equal(obs[0], obs[1])
    single, _ = gym.make("UWManip-Track-v0", disturbance="rough", randomize=True).reset(seed=31)
    np.testing.assert_array_equal(obs[0], single)

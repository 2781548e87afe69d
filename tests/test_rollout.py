"""The batched evaluation path against the per-episode one: the same metrics for every controller and shipped
agent on both tasks, episodes of different lengths, policies that cannot take a batch, and the traces kept."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from agents.pretrained import PRETRAINED, load_pretrained
from baselines import CONTROLLERS
from uwmanip_gym.evaluation import evaluate
from uwmanip_gym.rollout import TRACE_KEYS, is_batched, run_batch, run_episode

POS, TRK = (uwmanip_gym.registry.by_name(name).env_id for name in ("position", "track"))   # the paper's tasks
SEEDS = [0, 5, 17]


def _assert_same_metrics(a, b, rel=1e-12):
    assert [(e.policy, e.env_id, e.seed) for e in a.episodes] == [(e.policy, e.env_id, e.seed) for e in b.episodes]
    for x, y in zip(a.episodes, b.episodes):
        for k, v in y.metrics.items():
            u = x.metrics[k]
            if math.isnan(v):
                assert math.isnan(u), (x.policy, x.seed, k)
            else:
                assert u == pytest.approx(v, rel=rel, abs=1e-300), (x.policy, x.env_id, x.seed, k, u, v)


@pytest.mark.parametrize("env_id", [POS, TRK])
def test_batched_equals_per_episode_for_every_controller(env_id):
    policies = {name: cls.from_env for name, cls in CONTROLLERS.items()}
    batched = evaluate(policies, env_id, SEEDS, progress=False)
    single = evaluate(policies, env_id, SEEDS, progress=False, batched=False)
    _assert_same_metrics(batched, single, rel=0.0)                      # bit for bit: the same arithmetic
    for x, y in zip(batched.episodes, single.episodes):
        for k in TRACE_KEYS + ("t", "reward"):
            np.testing.assert_array_equal(x.trace[k], y.trace[k])


@pytest.mark.parametrize("key", sorted(PRETRAINED))
def test_batched_equals_per_episode_for_every_shipped_agent(key):
    env_id, algo = key
    policies = {algo: lambda env: load_pretrained(env_id, algo, env=env)}
    batched = evaluate(policies, env_id, SEEDS, progress=False, keep_traces=False)
    single = evaluate(policies, env_id, SEEDS, progress=False, keep_traces=False, batched=False)
    _assert_same_metrics(batched, single)


def test_the_agents_float64_network_acts_as_sb3s_float32_predict():
    env_id, algo = sorted(PRETRAINED)[0]
    agent = load_pretrained(env_id, algo)
    obs = np.stack([gym.make(env_id).reset(seed=s)[0] for s in range(8)])
    x = agent.normalize(agent.features(obs, agent.layout) if agent.features is not None else obs)
    ours, _ = agent._network().predict(x, deterministic=True)
    sb3, _ = agent.model.predict(x, deterministic=True)
    np.testing.assert_allclose(ours, sb3, atol=1e-5)
    rows = np.stack([agent._network().predict(x[i], deterministic=True)[0] for i in range(len(x))])
    np.testing.assert_allclose(rows, ours, rtol=0, atol=1e-14)          # a row does not depend on its batch


class _SpinYaw:
    """Full torque on the yaw joint: the arm spins up until |qd| exceeds max_joint_speed, at a time that depends
    on the episode's plant (the drawn inertia), so the episodes of a batch end at different steps."""

    batched = True

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(observation)
        a = np.zeros((len(obs), 3), dtype=np.float32)
        a[:, 0] = 1.0
        a[:, 1] = np.tanh(10 * obs[:, 1])        # rows differ through their measured state
        return (a[0] if np.ndim(observation) == 1 else a), state


def test_episodes_that_diverge_at_different_steps():
    kwargs = {"max_joint_speed": 6.0, "disturbance": "rough"}
    seeds = list(range(8))
    batched = evaluate({"spin": _SpinYaw()}, TRK, seeds, env_kwargs=kwargs, progress=False)
    single = evaluate({"spin": _SpinYaw()}, TRK, seeds, env_kwargs=kwargs, progress=False, batched=False)
    lengths = [len(e.trace["t"]) for e in batched.episodes]
    assert all(e.metrics["diverged"] == 1.0 for e in batched.episodes)
    assert len(set(lengths)) > 1 and max(lengths) < 701                 # they really end at different steps
    assert lengths == [len(e.trace["t"]) for e in single.episodes]
    _assert_same_metrics(batched, single, rel=0.0)


class _SingleOnly:
    """A user's policy that takes one observation at a time (its state is one vector)."""

    def __init__(self):
        self.integral = np.zeros(3)

    def reset(self):
        self.integral = np.zeros(3)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        if obs.shape != (15,):
            raise ValueError("one observation at a time")
        e = obs[6:9] - obs[0:3]
        self.integral += e
        return np.clip(5 * e + 0.01 * self.integral, -1, 1).astype(np.float32), state


def test_a_policy_without_batches_runs_episode_by_episode():
    assert not is_batched(_SingleOnly())
    ev = evaluate({"user": _SingleOnly()}, POS, [1, 2], progress=False)
    env = gym.make(POS)
    for e in ev.episodes:
        ref = run_episode(env, _SingleOnly(), e.seed)
        np.testing.assert_array_equal(e.trace["q"], ref["q"])


def test_a_batched_policy_with_wrong_action_shape_gets_a_clear_error():
    class Bad:
        batched = True

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(3, dtype=np.float32), state

    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        evaluate({"bad": Bad()}, POS, [0, 1], progress=False)


def test_keep_traces_keeps_only_the_seeds_asked_for():
    ev = evaluate({"PID": CONTROLLERS["PID"].from_env}, TRK, list(range(6)), keep_traces=[0, 3], progress=False)
    kept = sorted(e.seed for e in ev.episodes if e.trace is not None)
    assert kept == [0, 3]
    assert all(math.isfinite(e.metrics["joint_rmse"]) for e in ev.episodes)


def test_batches_split_by_batch_size_give_the_same_metrics():
    pol = {"SMC": CONTROLLERS["SMC"].from_env}
    whole = evaluate(pol, TRK, list(range(7)), progress=False, keep_traces=False)
    parts = evaluate(pol, TRK, list(range(7)), progress=False, keep_traces=False, batch_size=3)
    _assert_same_metrics(whole, parts, rel=0.0)


@pytest.mark.parametrize("bad", [[1, 1], [-1], [1.5], ["3"], [True]])
def test_evaluate_refuses_bad_seeds(bad):
    with pytest.raises(ValueError, match="seeds"):
        evaluate({"PID": CONTROLLERS["PID"].from_env}, POS, bad, progress=False)


def test_run_batch_needs_one_sub_env_per_seed():
    venv = gym.make_vec(POS, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="2 sub-envs for 3 seeds"):
        run_batch(venv, CONTROLLERS["PID"].from_env(venv), [0, 1, 2])


def test_the_training_evaluation_and_sb3_models_take_the_batched_path():
    """uwmanip train evaluates an AgentPolicy (agents/train.py), so its evaluations are batched too."""
    agent = load_pretrained(*sorted(PRETRAINED)[0])
    assert is_batched(agent) and is_batched(agent.model) and is_batched(agent.model.policy)
    assert all(is_batched(cls.from_env(gym.make(TRK))) for cls in CONTROLLERS.values())


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_an_agent_just_trained_acts_in_float64_as_sb3_predicts(algo):
    """Right after learn() (the training's evaluations build AgentPolicy from the live model), every algorithm's
    float64 copy acts as SB3's own float32 predict."""
    from agents.policy import AgentPolicy, algorithm
    from agents.vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(TRK, 2, seed=0)
    kwargs = {"n_steps": 32, "batch_size": 32} if algo == "ppo" else {"learning_starts": 10, "buffer_size": 500}
    model = algorithm(algo)("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
    model.learn(64)
    obs = np.stack([gym.make(TRK).reset(seed=s)[0] for s in range(4)])
    ours, _ = AgentPolicy(model).predict(obs)
    sb3, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(ours, sb3, atol=1e-5)
    venv.close()

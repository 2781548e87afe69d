"""The low-pass action (agents/action_filter.py): the filter, its wrappers, and an agent trained with it acting
the same in evaluation as in training."""

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym  # noqa: F401  (registers the envs)
from agents.action_filter import LowPass, LowPassActionWrapper
from agents.vec_wrappers import LowPassActionVecEnv
from agents.config import load_config
from agents.vec_env import make_sb3_vec_env
from agent_checks import stage_of

TRACK = "UWManip-Track-v0"


def test_the_filter_is_first_order_and_restarts_per_row():
    f = LowPass(0.25)
    f.reset(2)
    outs = [f.apply(np.ones((2, 3)))[0, 0] for _ in range(4)]
    assert outs == pytest.approx([1 - 0.75 ** k for k in range(1, 5)])          # the step response
    assert np.all(f.apply(np.full((2, 3), 9.0)) <= 1.0)                         # inputs clipped to [-1, 1]
    prev = f.start(2, episode_start=[True, False])
    assert np.all(prev[0] == 0) and np.all(prev[1] > 0.6)
    one = LowPass(1.0)
    one.reset(1)
    assert one.apply(np.array([[0.3, -0.2, 2.0]])).tolist() == [[0.3, -0.2, 1.0]]   # alpha 1: no filter


@pytest.mark.parametrize("alpha", [0.0, -0.1, 1.5, float("nan"), True, "0.3"])
def test_alpha_outside_0_1_is_refused(alpha):
    with pytest.raises(ValueError, match="alpha"):
        LowPass(alpha)


def test_vec_env_equals_the_single_env_wrapper_across_an_episode_end():
    """Same seeds and network outputs: the same observations (with the previous executed action appended) and the
    same executed actions, the filter restarting from zero in the next episode."""
    n, steps = 2, 160                                              # dt 0.05: 140-step episodes
    venv = LowPassActionVecEnv(make_sb3_vec_env(TRACK, n, dt=0.05), alpha=0.4)
    venv.seed(5)
    obs = venv.reset()
    singles = [LowPassActionWrapper(gym.make(TRACK, dt=0.05), alpha=0.4) for _ in range(n)]
    single_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
    assert obs.shape == (n, singles[0].observation_space.shape[0]) == (n, 15 + 3)
    rng = np.random.default_rng(0)
    alive = [True] * n                   # rows compared until their episode ends (the next one's seed is the env's)
    ended = 0
    for _ in range(steps):
        for i in range(n):
            if alive[i]:
                np.testing.assert_array_equal(obs[i], single_obs[i])
        u = rng.uniform(-1.5, 1.5, size=(n, 3)).astype(np.float32)
        venv.step_async(u)
        obs, _, dones, infos = venv.step_wait()
        for i, env in enumerate(singles):
            if not alive[i]:
                continue
            single_obs[i] = env.step(u[i])[0]
            if dones[i]:
                ended += 1
                alive[i] = False
                np.testing.assert_array_equal(infos[i]["terminal_observation"], single_obs[i])
                assert np.all(obs[i, -3:] == 0.0) and np.any(single_obs[i][-3:] != 0.0)   # the filter restarted
    assert ended == n


def test_the_filter_does_not_go_with_a_residual_agent(tmp_path):
    path = tmp_path / "hp.yml"
    path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  env_wrapper:\n"
                    "    - agents.residual.ResidualWrapper: {controller: PID}\n"
                    "    - agents.action_filter.LowPassActionWrapper: {alpha: 0.3}\n")
    with pytest.raises(ValueError, match="residual"):
        load_config("ppo", TRACK, path).wrappers()
    path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  env_wrapper:\n"
                    "    - agents.action_filter.LowPassActionWrapper: {alpha: 2}\n")
    with pytest.raises(ValueError, match=f"{path}.*alpha"):
        load_config("ppo", TRACK, path)


def test_an_agent_trained_with_the_filter_acts_the_same_batched_and_per_episode(tmp_path):
    """AgentPolicy keeps the filter's state per row and restarts it with each episode: the batched evaluation
    equals the per-episode one, and policy.json records alpha."""
    import json

    from agents.policy import AgentPolicy
    from agents.train import train
    from uwmanip_gym.evaluation import evaluate

    hp = tmp_path / "hp.yml"
    hp.write_text(f"{TRACK}:\n  n_timesteps: 1024\n  n_envs: 4\n  n_steps: 128\n  batch_size: 256\n  n_epochs: 1\n"
                  "  normalize: \"dict(norm_obs=False, norm_reward=True)\"\n  env_wrapper:\n"
                  "    - agents.features.TaskScaledFeaturesWrapper\n"
                  "    - agents.rewards.TrainingRewardWrapper: {kind: abs, action_rate: 1.0}\n"
                  "    - agents.action_filter.LowPassActionWrapper: {alpha: 0.3}\n")
    run = train("ppo", TRACK, timesteps=1024, hyperparams=hp, runs_dir=tmp_path, progress=False, eval_seeds=[900],
                command="test")
    meta = json.loads((run / "best" / "policy.json").read_text())
    assert stage_of(meta, "low_pass") == {"stage": "low_pass", "alpha": 0.3}
    factory = lambda env: AgentPolicy.load(run / "best", env=env)      # noqa: E731
    a = evaluate({"a": factory}, TRACK, [3, 4, 5], keep_traces=False, progress=False)
    b = evaluate({"a": factory}, TRACK, [3, 4, 5], keep_traces=False, progress=False, batched=False)
    assert [e.metrics for e in a.episodes] == [e.metrics for e in b.episodes]
    # the executed torque is filtered: its step-to-step change is at most alpha times the full range
    ev = evaluate({"a": factory}, TRACK, [3], keep_traces=True, progress=False)
    tau = ev.episodes[0].trace["tau"][1:] / ev.episodes[0].trace["torque_limits"]
    assert np.max(np.abs(np.diff(tau, axis=0))) <= 0.3 * 2 + 1e-9


def test_the_feature_and_filter_wrappers_pickle_and_act_the_same_after():
    """Both rl-zoo3 wrappers of the plain agents survive pickle (SubprocVecEnv sends envs to workers)."""
    import pickle

    from agents.features import TaskScaledFeaturesWrapper

    env = LowPassActionWrapper(TaskScaledFeaturesWrapper(gym.make(TRACK, dt=0.05), e_fine=0.02), alpha=0.5)
    copy = pickle.loads(pickle.dumps(env))
    a, b = env.reset(seed=3)[0], copy.reset(seed=3)[0]
    np.testing.assert_array_equal(a, b)
    assert a.shape == (15 + 9 + 3,)
    for u in np.random.default_rng(1).uniform(-1, 1, size=(10, 3)).astype(np.float32):
        np.testing.assert_array_equal(env.step(u)[0], copy.step(u)[0])

"""frame_stack (agents/frame_stack.py): the agent acts on exactly the stacked inputs SB3's VecFrameStack gave it in
training, batched equals per episode, and the config key is checked."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecFrameStack  # noqa: E402

import uwmanip_gym  # noqa: E402,F401  (registers the envs)
from agents.config import load_config  # noqa: E402
from agents.features import FeatureMap  # noqa: E402
from agents.frame_stack import FrameStack  # noqa: E402
from agents.policy import AgentPolicy  # noqa: E402
from agents.vec_env import make_sb3_vec_env  # noqa: E402
from agents.vec_wrappers import ErrorFeatures  # noqa: E402
from agent_checks import assert_batched_equals_per_episode, stage_of, train_tiny_ppo  # noqa: E402

TRACK = "UWManip-Track-v0"
SHORT = {"dt": 0.05}                                # 140-step episodes


def test_frame_stack_is_sb3s_vecframestack_across_episode_ends():
    """The stacked input of every row at every step, including the steps where episodes end and restart (the
    diverging arms of a high-gain push end early), equals VecFrameStack's."""
    n, k = 5, 3
    base = make_sb3_vec_env(TRACK, n, seed=4, max_joint_speed=4.0, **SHORT)
    features = ErrorFeatures(base, base.venv.obs_layout, FeatureMap("task_scaled"))
    venv = VecFrameStack(features, k)
    d = features.observation_space.shape[0]
    stack = FrameStack(k)
    obs = venv.reset()
    starts = np.ones(n, dtype=bool)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(400):
        np.testing.assert_array_equal(stack.push(obs[:, -d:], starts), obs)
        obs, _, dones, _ = venv.step(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
        starts = dones
        ended += int(dones.sum())
    assert ended > n, "the run must cross episode ends"


def test_bad_frame_stack_values_are_refused(tmp_path):
    for bad in ("0", "-2", "1.5", "true", "100"):
        path = tmp_path / "h.yml"
        path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  frame_stack: {bad}\n")
        with pytest.raises(ValueError, match="frame_stack must be an integer"):
            load_config("ppo", TRACK, path)
    path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  frame_stack: 4\n")
    assert load_config("ppo", TRACK, path).stage("frame_stack") == {"stage": "frame_stack", "frames": 4}
    assert "frame_stack" not in load_config("ppo", TRACK, path).algo_kwargs()


@pytest.fixture(scope="module")
def stacked_agent(tmp_path_factory):
    """A tiny PPO with task-scaled features and frame_stack 3, trained by `uwmanip train`'s function."""
    return train_tiny_ppo(tmp_path_factory.mktemp("stack"), extra="  frame_stack: 3\n")


def test_a_stacked_agent_saves_loads_and_acts_batched_as_per_episode(stacked_agent):
    meta = json.loads((stacked_agent / "best" / "policy.json").read_text())
    assert stage_of(meta, "frame_stack") == {"stage": "frame_stack", "frames": 3}
    import gymnasium as gym

    env = gym.make(TRACK, **SHORT)
    agent = AgentPolicy.load(stacked_agent / "best", env=env)
    assert agent.frames is not None and agent.frames.k == 3 and agent.actor is not None
    assert agent.actor.obs_size == 3 * (env.observation_space.shape[0] + FeatureMap("task_scaled").extra())
    assert_batched_equals_per_episode(stacked_agent / "best")
    # the history matters: the same observation after different pasts gives different actions
    obs = np.stack([env.reset(seed=s)[0] for s in (1, 2)])
    agent.reset()
    first = agent.predict(obs[:1], episode_start=np.ones(1, bool))[0]
    agent.predict(obs[1:], episode_start=np.ones(1, bool))
    after_other = agent.predict(obs[:1], episode_start=np.zeros(1, bool))[0]
    assert not np.array_equal(first, after_other)
    again = agent.predict(obs[:1], episode_start=np.ones(1, bool))[0]
    np.testing.assert_array_equal(first, again)                       # a new episode forgets the past

"""The disturbance observer's estimate as a network input (agents/observer_input.py): it is TSMC+DOB's estimate,
the training wrapper gives the single-env wrapper's observations, and an agent acts batched as per episode."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import uwmanip_gym  # noqa: E402,F401  (registers the envs)
from agents.config import load_config  # noqa: E402
from agents.features import FeatureMap  # noqa: E402
from agents.observer_input import ObserverInput, TaskScaledObserverWrapper  # noqa: E402
from agents.policy import AgentPolicy  # noqa: E402
from agents.vec_env import make_sb3_vec_env  # noqa: E402
from agents.vec_wrappers import ErrorFeatures  # noqa: E402
from baselines import CONTROLLERS  # noqa: E402
from agent_checks import (assert_batched_equals_per_episode, assert_vec_equals_singles, stage_of,  # noqa: E402
                          train_tiny_ppo)

TRACK = "UWManip-Track-v0"
STAGGER = dict(dt=0.05, max_joint_speed=4.0)      # short episodes that end at different steps


def test_the_input_is_tsmc_dobs_own_estimate():
    """Fed the measurements and the actions TSMC+DOB sent, the input times scale and torque limits is the
    controller's d_hat over an episode with the paper's disturbances (to 1e-6 N m: the controller's observer takes
    its torque before the action is rounded to float32, this one the float32 action the arm executed)."""
    env = gym.make(TRACK)
    ctrl = CONTROLLERS["TSMC+DOB"].from_env(env)
    observer = ObserverInput(env.unwrapped, alpha=ctrl.gains.alpha, scale=0.05)
    obs, _ = env.reset(seed=5)
    start = True
    for _ in range(200):
        action, _ = ctrl.predict(obs, episode_start=np.array([start]))
        d = observer.observe(obs, np.array([start]))[0]
        np.testing.assert_allclose(d * 0.05 * env.unwrapped.torque_limits, ctrl.disturbance_estimate[0], rtol=1e-5,
                                   atol=1e-6)
        observer.applied(action)
        start = False
        obs, *_ = env.step(action)
    assert np.max(np.abs(d)) > 0.05                       # it does estimate something


def test_the_training_wrapper_gives_the_single_env_wrappers_observations():
    """ErrorFeatures(..., observer) over a batch equals TaskScaledObserverWrapper on each env: at reset, every step,
    and as terminal_observation when episodes end (the ending episode's estimate)."""
    n, steps = 3, 60
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    actions[:, :, 0] = 1.0                                # the yaw spins up: episodes end early, at different steps
    base = make_sb3_vec_env(TRACK, n, seed=30, **STAGGER)
    venv = ErrorFeatures(base, base.venv.obs_layout, FeatureMap("task_scaled"), ObserverInput(base.venv))
    singles = [TaskScaledObserverWrapper(gym.make(TRACK, **STAGGER)) for _ in range(n)]
    assert venv.observation_space.shape == singles[0].observation_space.shape
    assert assert_vec_equals_singles(venv, singles, actions, seed=30) >= n


def test_bad_observer_arguments_are_refused(tmp_path):
    path = tmp_path / "h.yml"
    for kwargs, match in (("{alpha: -1}", "alpha must be a number > 0"), ("{scale: 0}", "scale must be"),
                          ("{alfa: 2}", "unknown|unexpected|alfa")):
        path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  env_wrapper:\n"
                        f"    - agents.observer_input.TaskScaledObserverWrapper: {kwargs}\n")
        with pytest.raises(ValueError, match=match):
            load_config("ppo", TRACK, path)
    path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  env_wrapper:\n"
                    "    - agents.observer_input.TaskScaledObserverWrapper\n"
                    "    - agents.residual.ResidualWrapper: {controller: TSMC+DOB, scale: 0.1}\n")
    with pytest.raises(ValueError, match="executed action"):
        load_config("ppo", TRACK, path)
    with pytest.raises(ValueError, match="encoder_only"):
        ObserverInput(gym.make(TRACK, encoder_only=True).unwrapped)


def test_an_observer_agent_trains_saves_and_acts_batched_as_per_episode(tmp_path):
    run = train_tiny_ppo(tmp_path, wrappers="    - agents.observer_input.TaskScaledObserverWrapper: {scale: 0.1}\n")
    meta = json.loads((run / "best" / "policy.json").read_text())
    assert stage_of(meta, "observer") == {"stage": "observer", "alpha": 2.0, "scale": 0.1}
    env = gym.make(TRACK, dt=0.05)
    agent = AgentPolicy.load(run / "best", env=env)
    assert agent.observer is not None and agent.actor is not None
    assert_batched_equals_per_episode(run / "best")

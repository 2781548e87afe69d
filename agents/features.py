"""Observation features for the agents: the tracking errors next to the raw observation.

The raw observation holds q, qd and the reference; an MLP can form e = q_ref - q itself, but precise tracking
needs it to resolve small differences of large, separately normalised inputs. Appending e and edot (computed
with the env's ObsLayout, never by hard-coded indices) makes the agent's job a regulation problem.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from uwmanip_gym import ObsLayout

__all__ = ["ErrorFeatures", "ErrorFeaturesWrapper", "error_features"]


def error_features(obs: np.ndarray, layout: ObsLayout) -> np.ndarray:
    """[obs, q_ref - q, qd_ref - qd] (qd_ref alone in encoder-only mode), float32, shape (..., size + 6)."""
    obs = np.asarray(obs, dtype=np.float32)
    e = obs[..., layout.slice("q_ref")] - obs[..., layout.slice("q")]
    rate = obs[..., layout.slice("qd_ref")]
    edot = rate - obs[..., layout.slice("qd")] if "qd" in layout.fields else rate
    return np.concatenate([obs, e, edot], axis=-1)


class ErrorFeatures(VecEnvWrapper):
    """Appends the tracking errors to a VecEnv's observations (see :func:`error_features`)."""

    def __init__(self, venv, layout: ObsLayout):
        self.layout = layout
        low = np.full(layout.size + 6, -np.inf, dtype=np.float32)
        super().__init__(venv, observation_space=spaces.Box(low, -low, dtype=np.float32))

    def reset(self):
        return error_features(self.venv.reset(), self.layout)

    def step_async(self, actions) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.nonzero(dones)[0]:
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = error_features(infos[i]["terminal_observation"], self.layout)
        return error_features(obs, self.layout), rewards, dones, infos


class ErrorFeaturesWrapper(gym.ObservationWrapper):
    """The single-env version (for rl-zoo3's ``env_wrapper``): observations with the tracking errors appended."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.layout = env.unwrapped.obs_layout
        low = np.full(self.layout.size + 6, -np.inf, dtype=np.float32)
        self.observation_space = spaces.Box(low, -low, dtype=np.float32)

    def observation(self, observation):
        return error_features(observation, self.layout)

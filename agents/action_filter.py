"""A low-pass action: the torque the arm gets is a first-order filter of what the network asks for.

    a_k = a_(k-1) + alpha (u_k - a_(k-1)),      a_(-1) = 0 at the start of every episode,

with u_k the network's output (clipped to [-1, 1]) and ``alpha`` in (0, 1] (1: no filter). The network sees
a_(k-1) next to its features, so the filter is part of the state it acts on: the policy has the memory a
memoryless MLP lacks, and a noisy u_k reaches the torque attenuated (white noise by sqrt(alpha / (2 - alpha)),
its step-to-step change by more). The price is lag: a step of u reaches 1 - 1/e of its height after about
1/alpha control periods.

:class:`agents.vec_wrappers.LowPassActionVecEnv` applies it in training (outermost but for VecMonitor and
VecNormalize, so that the training reward and a residual controller see the executed action);
:class:`LowPassActionWrapper` is the single-env version for rl-zoo3's ``env_wrapper``
(``{agents.action_filter.LowPassActionWrapper: {alpha: 0.3}}``);
:class:`LowPass` is the state both use and what :class:`agents.policy.AgentPolicy` keeps per row when it acts.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from baselines.controller import episode_starts

__all__ = ["LowPass", "LowPassActionWrapper", "check_alpha"]


def check_alpha(alpha: Any) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(alpha) and 0.0 < alpha <= 1.0):
        raise ValueError(f"low-pass action alpha must be a number in (0, 1], got {alpha!r}")
    return float(alpha)


def _with_previous(obs: np.ndarray, previous: np.ndarray) -> np.ndarray:
    return np.concatenate([np.asarray(obs, dtype=np.float32), previous.astype(np.float32)], axis=-1)


def _space(space: spaces.Box) -> spaces.Box:
    low = np.concatenate([space.low, -np.ones(3, dtype=np.float32)]).astype(np.float32)
    high = np.concatenate([space.high, np.ones(3, dtype=np.float32)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


class LowPass:
    """The filter state of a batch of rows: ``previous`` (rows x 3), zero for a row whose episode starts."""

    def __init__(self, alpha: float):
        self.alpha = check_alpha(alpha)
        self.previous: np.ndarray | None = None

    def reset(self, n: int | None = None) -> None:
        self.previous = None if n is None else np.zeros((n, 3))

    def start(self, n: int, episode_start=None) -> np.ndarray:
        """The previous actions of n rows (rows starting an episode cleared), for the network's input."""
        if self.previous is None or self.previous.shape[0] != n:
            self.previous = np.zeros((n, 3))
        self.previous[episode_starts(episode_start, n)] = 0.0
        return self.previous

    def apply(self, u: np.ndarray) -> np.ndarray:
        """The executed actions for the network's outputs u (rows x 3); they become ``previous``."""
        u = np.clip(np.asarray(u, dtype=np.float64).reshape(self.previous.shape), -1.0, 1.0)
        self.previous = self.previous + self.alpha * (u - self.previous)
        return self.previous.copy()


class LowPassActionWrapper(gym.Wrapper):
    """One env with the low-pass action; its observation has the previous executed action appended."""

    def __init__(self, env: gym.Env, alpha: float = 0.3):
        super().__init__(env)
        self.filter = LowPass(alpha)
        self.observation_space = _space(env.observation_space)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.filter.reset(1)
        return _with_previous(obs, self.filter.previous[0]), info

    def step(self, action):
        a = self.filter.apply(np.asarray(action).reshape(1, 3))[0]
        obs, reward, terminated, truncated, info = self.env.step(a.astype(np.float32))
        return _with_previous(obs, self.filter.previous[0]), reward, terminated, truncated, info

"""Residual RL: the agent's action is added to a controller's action; the controller runs inside the wrapper.

The executed action is ``clip(a_controller + scale * a_agent, -1, 1)``: with ``scale`` < 1 the agent corrects
the controller rather than replacing it. The controller is built from the env's public design data (nominal
model, dt, torque limits, observation layout) exactly as in ``uwmanip compare`` and its state (integrator,
observer) restarts with every episode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from baselines import CONTROLLERS
from baselines.controller import Controller

__all__ = ["ResidualWrapper", "combine", "make_controller"]


def make_controller(name: str, design) -> Controller:
    """Controller ``name`` (a key of baselines.CONTROLLERS) from an object with the env's design data
    (``env.unwrapped`` or a UWManipVectorEnv)."""
    if name not in CONTROLLERS:
        raise ValueError(f"residual controller must be one of {list(CONTROLLERS)}, got {name!r}")
    return CONTROLLERS[name](design.nominal_model, design.dt, design.torque_limits, design.obs_layout)


def combine(a_controller: np.ndarray, a_agent: np.ndarray, scale: float) -> np.ndarray:
    """The executed action of a residual policy."""
    return np.clip(a_controller + scale * np.asarray(a_agent, dtype=np.float32), -1.0, 1.0).astype(np.float32)


def _check_scale(scale: float) -> float:
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"residual scale must be > 0, got {scale!r}")
    return float(scale)


class ResidualWrapper(gym.Wrapper):
    """Single-env residual wrapper (for rl-zoo3's ``env_wrapper`` or any Gymnasium loop).

    Args:
        env: a uwmanip env.
        controller: name of the base controller (``"TSMC+DOB"``, ``"PID"``, ...).
        scale: weight of the agent's action.
    """

    def __init__(self, env: gym.Env, controller: str = "TSMC+DOB", scale: float = 0.2):
        super().__init__(env)
        self.controller = make_controller(controller, env.unwrapped)
        self.controller_name = controller
        self.scale = _check_scale(scale)
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.controller.reset(1)
        self._obs = obs
        return obs, info

    def step(self, action):
        a_ctrl, _ = self.controller.predict(self._obs)
        obs, reward, terminated, truncated, info = self.env.step(combine(a_ctrl, action, self.scale))
        self._obs = obs
        return obs, reward, terminated, truncated, info

"""A low-pass action: the torque the arm gets is a first-order filter of what the network asks for.

    a_k = a_(k-1) + alpha (u_k - a_(k-1)),      a_(-1) = 0 at the start of every episode,

with u_k the network's output (clipped to [-1, 1]) and ``alpha`` in (0, 1] (1: no filter). The network sees
a_(k-1) next to its features, so the filter is part of the state it acts on: the policy has the memory a
memoryless MLP lacks, and a noisy u_k reaches the torque attenuated (white noise by sqrt(alpha / (2 - alpha)),
its step-to-step change by more). The price is lag: a step of u reaches 1 - 1/e of its height after about
1/alpha control periods.

:class:`LowPass` is the filter's state per row and a stage of the agent's pipeline (agents/stage.py,
``{"stage": "low_pass", "alpha": 0.3}`` in policy.json, after the features and before the normalisation): the
training wrapper (agents.vec_wrappers.PipelineVecEnv, so that the training reward sees the executed action) and
:class:`agents.policy.AgentPolicy` run it alike; :class:`LowPassActionWrapper` is the single-env version for
rl-zoo3's ``env_wrapper`` (``{agents.action_filter.LowPassActionWrapper: {alpha: 0.3}}``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.stage import Stage, StageWrapper, check_settings
from uwmanip_gym.policy import episode_starts

__all__ = ["LowPass", "LowPassActionWrapper", "check_alpha"]

WRAPPER = "agents.action_filter.LowPassActionWrapper"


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


class LowPass(Stage):
    """The filter state of a batch of rows: ``previous`` (rows x 3), zero for a row whose episode starts. As a
    stage the network input gets ``previous`` appended and the network's action is filtered on its way to the
    arm."""

    key = "low_pass"
    wrapper_names = (WRAPPER,)
    excludes = {"residual": "the low-pass action filters a plain agent's action, not a residual agent's"}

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

    # ---- the pipeline's stage ---------------------------------------------------------------------------------
    def width(self, n: int) -> int:
        return n + 3

    def input_width(self, n: int) -> int | None:
        return n - 3

    def space(self, space: spaces.Box) -> spaces.Box:
        return _space(space)

    def describe(self) -> str:
        return " + 3 (the previous low-pass action)"

    def observation(self, x, obs, starts, ended=None):
        if ended is not None:                 # the ending episodes' last input: their filter before it restarts
            ended.x = _with_previous(ended.x, self.previous)
        return _with_previous(x, self.start(np.shape(x)[0], starts))

    def action(self, action):
        return self.apply(action).astype(np.float32)

    @classmethod
    def check(cls, spec):
        check_settings(WRAPPER, spec, ("alpha",))
        return {"stage": cls.key, "alpha": check_alpha(spec.get("alpha", 0.3))}

    @classmethod
    def from_json(cls, spec, env=None, arrays=None) -> "LowPass":
        return cls(cls.check(spec)["alpha"])

    def to_json(self):
        return {"stage": self.key, "alpha": self.alpha}

    @classmethod
    def from_config(cls, config):
        wrappers = config.wrappers()
        return cls.check(dict(wrappers[WRAPPER])) if WRAPPER in wrappers else None


class LowPassActionWrapper(StageWrapper):
    """One env with the low-pass action; its observation has the previous executed action appended."""

    def __init__(self, env: gym.Env, alpha: float = 0.3):
        super().__init__(env, [LowPass(alpha)])

    @property
    def filter(self) -> LowPass:
        return self.pipeline.stages[0]

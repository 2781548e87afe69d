"""Residual RL: the agent's action is added to a controller's action; the controller runs inside the wrapper.

The executed action is ``clip(a_controller + scale * a_agent, -1, 1)``: with ``scale`` < 1 the agent corrects
the controller rather than replacing it. The controller is built from the env's public design data (nominal
model, dt, torque limits, observation layout) exactly as in ``uwmanip compare`` and its state (integrator,
observer) restarts with every episode. :class:`Residual` is the stage of the agent's pipeline (agents/stage.py,
``{"stage": "residual", "controller": "TSMC+DOB", "scale": 0.1}`` in policy.json, first: the controller sees the
env's observation) that the training wrapper and :class:`agents.policy.AgentPolicy` run alike.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.features import check_positive
from agents.stage import Stage, StageWrapper, check_settings
from baselines import CONTROLLERS
from baselines.controller import Controller

__all__ = ["Residual", "ResidualWrapper", "combine", "make_controller"]

WRAPPER = "agents.residual.ResidualWrapper"


def make_controller(name: str, env) -> Controller:
    """Controller ``name`` (a key of baselines.CONTROLLERS) from an object with the env's design data
    (``env.unwrapped`` or a UWManipVectorEnv)."""
    if name not in CONTROLLERS:
        raise ValueError(f"residual controller must be one of {list(CONTROLLERS)}, got {name!r}")
    return CONTROLLERS[name](env.nominal_model, env.dt, env.torque_limits, env.obs_layout)


def combine(a_controller: np.ndarray, a_agent: np.ndarray, scale: float) -> np.ndarray:
    """The executed action of a residual policy."""
    return np.clip(a_controller + scale * np.asarray(a_agent, dtype=np.float32), -1.0, 1.0).astype(np.float32)


def _check_scale(scale: float) -> float:
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"residual scale must be > 0, got {scale!r}")
    return float(scale)


class Residual(Stage):
    """The residual controller as a stage: the network's action a becomes clip(a_controller + scale a, -1, 1),
    the controller acting on the env's observation of the same step (its state per row, restarted with each
    episode).

    Args:
        env: the env (``env.unwrapped``) or vector env whose design data builds the controller.
        controller: the name of the controller (a key of baselines.CONTROLLERS).
        scale: the weight of the agent's action.
    """

    key = "residual"
    wrapper_names = (WRAPPER,)

    def __init__(self, env, controller: str = "TSMC+DOB", scale: float = 0.2):
        if env is None:
            raise ValueError("a residual agent needs the env's design data (env=env)")
        self.name = controller
        self.scale = _check_scale(scale)
        self.controller = make_controller(controller, getattr(env, "unwrapped", env))
        self._obs: np.ndarray | None = None
        self._starts: np.ndarray | None = None

    def reset(self) -> None:
        self.controller.reset()
        self._obs = self._starts = None

    def observation(self, x, obs, starts, ended=None):
        self._obs, self._starts = obs, np.array(starts, dtype=bool)
        return x

    def action(self, action):
        a_ctrl, _ = self.controller.predict(self._obs, episode_start=self._starts)
        return combine(a_ctrl, action, self.scale)

    @classmethod
    def check(cls, spec: dict[str, Any]) -> dict[str, Any]:
        check_settings(WRAPPER, spec, ("controller", "scale"))
        name = spec.get("controller", "TSMC+DOB")
        if not isinstance(name, str) or name not in CONTROLLERS:
            raise ValueError(f"residual controller must be one of {list(CONTROLLERS)}, got {name!r}")
        return {"stage": cls.key, "controller": name,
                "scale": check_positive("residual scale", spec.get("scale", 0.2))}

    @classmethod
    def from_json(cls, spec, env=None, arrays=None) -> "Residual":
        spec = cls.check(spec)
        return cls(env, spec["controller"], spec["scale"])

    def to_json(self) -> dict[str, Any]:
        return {"stage": self.key, "controller": self.name, "scale": self.scale}

    @classmethod
    def from_config(cls, config) -> dict[str, Any] | None:
        wrappers = config.wrappers()
        return cls.check(dict(wrappers[WRAPPER])) if WRAPPER in wrappers else None


class ResidualWrapper(StageWrapper):
    """Single-env residual wrapper (for rl-zoo3's ``env_wrapper`` or any Gymnasium loop).

    Args:
        env: a uwmanip env.
        controller: name of the base controller (``"TSMC+DOB"``, ``"PID"``, ...).
        scale: weight of the agent's action.
    """

    def __init__(self, env: gym.Env, controller: str = "TSMC+DOB", scale: float = 0.2):
        super().__init__(env, [Residual(env.unwrapped, controller, scale)])

    @property
    def controller(self) -> Controller:
        return self.pipeline.stages[0].controller

    @property
    def controller_name(self) -> str:
        return self.pipeline.stages[0].name

    @property
    def scale(self) -> float:
        return self.pipeline.stages[0].scale

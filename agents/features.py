"""Observation features for the agents: what the network sees, computed from the raw observation.

Two feature maps, both computed with the env's ObsLayout (never hard-coded indices):

* ``"errors"`` (:func:`error_features`, :class:`ErrorFeaturesWrapper`): the raw observation with the tracking
  errors e = q_ref - q and edot = qd_ref - qd appended. An MLP can form e itself, but precise tracking needs it to
  resolve small differences of large inputs. Used with VecNormalize's running statistics.
* ``"task_scaled"`` (:func:`task_scaled_features`, :class:`TaskScaledFeaturesWrapper`): fixed scales of the
  task instead of running statistics: ``[obs * obs_scale, tanh(e / e_fine), tanh(e / e_coarse),
  tanh(edot / rate_scale)]`` with (0.5, 0.01 rad, 0.1 rad, 0.1 rad/s) by default. VecNormalize's
  RunningMeanStd never forgets the large errors of the first, falling episodes, so later a 10 mrad error reaches
  the network as about 0.02; the tanh of e / 0.01 rad puts it at 0.76, and the coarse copy keeps large errors
  apart. Meant for training without observation normalisation (``normalize: dict(norm_obs=False, ...)``).

Encoder-only observations have no qd: edot is then the reference rate qd_ref (as before).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.stage import Stage, StageWrapper
from uwmanip_gym import ObsLayout
from uwmanip_gym import portable as pm

__all__ = ["FEATURE_KINDS", "ErrorFeaturesWrapper", "FeatureMap", "Features", "TaskScaledFeaturesWrapper",
           "error_features", "task_scaled_features"]

FEATURE_KINDS = ("errors", "task_scaled")


def _errors(obs: np.ndarray, layout: ObsLayout) -> tuple[np.ndarray, np.ndarray]:
    e = obs[..., layout.slice("q_ref")] - obs[..., layout.slice("q")]
    rate = obs[..., layout.slice("qd_ref")]
    edot = rate - obs[..., layout.slice("qd")] if "qd" in layout.fields else rate
    return e, edot


def error_features(obs: np.ndarray, layout: ObsLayout) -> np.ndarray:
    """[obs, q_ref - q, qd_ref - qd] (qd_ref alone in encoder-only mode), float32, shape (..., size + 6)."""
    obs = np.asarray(obs, dtype=np.float32)
    e, edot = _errors(obs, layout)
    return np.concatenate([obs, e, edot], axis=-1)


def task_scaled_features(obs: np.ndarray, layout: ObsLayout, obs_scale: float = 0.5, e_fine: float = 0.01,
                         e_coarse: float = 0.1, rate_scale: float = 0.1) -> np.ndarray:
    """[obs * obs_scale, tanh(e / e_fine), tanh(e / e_coarse), tanh(edot / rate_scale)], float32, shape
    (..., size + 9); every entry is bounded by the observation's range times obs_scale, or by 1."""
    obs = np.asarray(obs, dtype=np.float32)
    e, edot = _errors(obs, layout)
    scaled = np.concatenate([e / np.float32(e_fine), e / np.float32(e_coarse), edot / np.float32(rate_scale)],
                            axis=-1)
    return np.concatenate([obs * np.float32(obs_scale), _tanh32(scaled)], axis=-1)     # one call: it runs per step


def _tanh32(x: np.ndarray) -> np.ndarray:
    """tanh as float32, the same bits on every CPU (numpy's float32 tanh has AVX2 and AVX-512 loops that round
    differently): float64 :func:`uwmanip_gym.portable.tanh`, rounded once."""
    return pm.tanh_array(x).astype(np.float32)


def check_positive(what: str, value: Any) -> float:
    """value as a float if it is a finite real number > 0, else ValueError naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be a number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class FeatureMap:
    """One of the feature maps (see the module docstring), with its scales (``task_scaled`` only).

    ``FeatureMap()`` is the error features; ``FeatureMap("task_scaled", e_fine=0.005)`` the task-scaled ones.
    """

    kind: str = "errors"
    obs_scale: float = 0.5
    e_fine: float = 0.01
    e_coarse: float = 0.1
    rate_scale: float = 0.1

    def __post_init__(self):
        if self.kind not in FEATURE_KINDS:
            raise ValueError(f"feature kind must be one of {list(FEATURE_KINDS)}, got {self.kind!r}")
        for f in dataclasses.fields(self)[1:]:
            object.__setattr__(self, f.name, check_positive(f"feature {f.name}", getattr(self, f.name)))
        if self.kind == "errors" and any(getattr(self, f.name) != f.default for f in dataclasses.fields(self)[1:]):
            raise ValueError("the error features have no scales; give them to kind='task_scaled'")

    @classmethod
    def from_json(cls, value: Any) -> "FeatureMap | None":
        """policy.json's ``features``: false/null (none), true (the error features, older agents) or a dict."""
        if value is None or value is False:
            return None
        if value is True:
            return cls()
        if isinstance(value, Mapping):
            known = {f.name for f in dataclasses.fields(cls)}
            unknown = sorted(set(value) - known)
            if unknown:
                raise ValueError(f"features: unknown keys {unknown}; known: {sorted(known)}")
            return cls(**value)
        raise ValueError(f"features must be true, false or a mapping, got {value!r}")

    def to_json(self) -> bool | dict[str, Any]:
        return True if self.kind == "errors" else dataclasses.asdict(self)

    def extra(self, n_joints: int = 3) -> int:
        """How many values the map appends to the observation of an arm of n_joints."""
        return (2 if self.kind == "errors" else 3) * n_joints

    def __call__(self, obs: np.ndarray, layout: ObsLayout) -> np.ndarray:
        if self.kind == "errors":
            return error_features(obs, layout)
        return task_scaled_features(obs, layout, self.obs_scale, self.e_fine, self.e_coarse, self.rate_scale)

    def space(self, layout: ObsLayout) -> spaces.Box:
        low = np.full(layout.size + self.extra(layout.n_joints), -np.inf, dtype=np.float32)
        return spaces.Box(low, -low, dtype=np.float32)


ERRORS_WRAPPER = "agents.features.ErrorFeaturesWrapper"
TASK_SCALED_WRAPPER = "agents.features.TaskScaledFeaturesWrapper"
# the observer input's wrapper is the task-scaled features and the observer's estimate (agents/observer_input.py)
OBSERVER_WRAPPER = "agents.observer_input.TaskScaledObserverWrapper"
OBSERVER_KWARGS = ("alpha", "scale")


class Features(Stage):
    """The feature map as a stage of the agent's pipeline (agents/stage.py): the network sees map(obs), computed
    from the env's observation with its layout, in place of the observation.

    Args:
        features: the :class:`FeatureMap`.
        layout: the env's observation layout.

    policy.json: ``{"stage": "features", "kind": "task_scaled", "obs_scale": 0.5, "e_fine": 0.01, ...}`` (the
    FeatureMap's fields; ``{"stage": "features", "kind": "errors"}`` for the error features).
    """

    key = "features"
    wrapper_names = (ERRORS_WRAPPER, TASK_SCALED_WRAPPER)

    def __init__(self, features: FeatureMap, layout: ObsLayout):
        self.features = features
        self.layout = layout

    def width(self, n: int) -> int:
        return n + self.features.extra(self.layout.n_joints)

    def input_width(self, n: int) -> int | None:
        return n - self.features.extra(self.layout.n_joints)

    def check_input(self, n: int) -> None:
        if n != self.layout.size:
            raise ValueError(f"the {self.features.kind} features take the env's observation of {self.layout.size} "
                             f"values, got {n}")

    def space(self, space: spaces.Box) -> spaces.Box:
        return self.features.space(self.layout)

    def describe(self) -> str:
        return f" + {self.features.extra(self.layout.n_joints)} ({self.features.kind} features)"

    def observation(self, x, obs, starts, ended=None):
        if ended is not None:
            ended.x = self.features(ended.obs, self.layout)
        return self.features(obs, self.layout)

    @classmethod
    def check(cls, spec: dict[str, Any]) -> dict[str, Any]:
        features = FeatureMap.from_json({k: v for k, v in spec.items() if k != "stage"})
        return {"stage": cls.key, **({"kind": "errors"} if features.kind == "errors" else dataclasses.asdict(features))}

    @classmethod
    def from_json(cls, spec, env=None, arrays=None) -> "Features":
        features = FeatureMap(**{k: v for k, v in cls.check(spec).items() if k != "stage"})
        layout = getattr(getattr(env, "unwrapped", env), "obs_layout", None)
        if layout is None:
            raise ValueError("the agent's features need the env's observation layout (env=env)")
        return cls(features, layout)

    def to_json(self) -> dict[str, Any]:
        return self.check(dataclasses.asdict(self.features))

    @classmethod
    def from_config(cls, config) -> dict[str, Any] | None:
        wrappers = config.wrappers()
        maps = [w for w in (ERRORS_WRAPPER, TASK_SCALED_WRAPPER, OBSERVER_WRAPPER) if w in wrappers]
        if len(maps) > 1:
            raise ValueError(f"{' and '.join(maps)} are feature maps; give one")
        if not maps:
            return None
        kwargs = wrappers[maps[0]]
        if maps[0] == ERRORS_WRAPPER:
            if kwargs:
                raise ValueError(f"{ERRORS_WRAPPER} takes no arguments, got {kwargs}")
            return cls.check({"kind": "errors"})
        if maps[0] == OBSERVER_WRAPPER:
            kwargs = {k: v for k, v in kwargs.items() if k not in OBSERVER_KWARGS}
        return cls.check({"kind": "task_scaled", **kwargs})


class ErrorFeaturesWrapper(StageWrapper):
    """The single-env version (for rl-zoo3's ``env_wrapper``): observations with the tracking errors appended."""

    def __init__(self, env: gym.Env):
        super().__init__(env, [Features(FeatureMap(), env.unwrapped.obs_layout)])


class TaskScaledFeaturesWrapper(StageWrapper):
    """The task-scaled features of one env (rl-zoo3's ``env_wrapper``: ``{agents.features.TaskScaledFeaturesWrapper:
    {e_fine: 0.01}}``); keyword arguments are FeatureMap's scales."""

    def __init__(self, env: gym.Env, **scales):
        super().__init__(env, [Features(FeatureMap("task_scaled", **scales), env.unwrapped.obs_layout)])

"""The project's SB3 VecEnv wrappers: the feature map, the low-pass action and the residual controller over a
batch of arms (the training side; the single-env wrappers and the maps themselves live in agents/features.py,
agents/action_filter.py and agents/residual.py, which import neither SB3 nor torch, so that acting does not).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.action_filter import LowPass, _space, _with_previous
from agents.features import FeatureMap
from agents.observer_input import observer_space
from agents.residual import _check_scale, combine, make_controller
from uwmanip_gym import ObsLayout

__all__ = ["ErrorFeatures", "LowPassActionVecEnv", "ResidualVecEnv"]


class ErrorFeatures(VecEnvWrapper):
    """Applies a feature map (default: the error features) to a VecEnv's observations; with ``observer`` (an
    agents.observer_input.ObserverInput) the observer's estimate follows the features. It must see the executed
    actions (inside the low-pass action's wrapper, never over a residual one)."""

    def __init__(self, venv, layout: ObsLayout, features: FeatureMap | None = None, observer=None):
        self.layout = layout
        self.features = features or FeatureMap()
        self.observer = observer
        space = self.features.space(layout)
        super().__init__(venv, observation_space=space if observer is None else observer_space(space))

    def _map(self, obs, starts=None):
        x = self.features(obs, self.layout)
        if self.observer is None:
            return x
        return np.concatenate([x, self.observer.observe(obs, starts).astype(np.float32)], axis=-1)

    def reset(self):
        if self.observer is not None:
            self.observer.reset()
        return self._map(self.venv.reset())

    def step_async(self, actions) -> None:
        if self.observer is not None:
            self.observer.applied(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = [i for i in np.nonzero(dones)[0] if "terminal_observation" in infos[i]]
        if ended and self.observer is not None:        # the ending episodes' estimates, before their rows restart
            rows = np.array(obs, dtype=np.float64, copy=True)
            rows[ended] = [infos[i]["terminal_observation"] for i in ended]
            d = self.observer.peek(rows).astype(np.float32)
        for i in ended:
            x = self.features(infos[i]["terminal_observation"], self.layout)
            infos[i]["terminal_observation"] = x if self.observer is None else np.concatenate([x, d[i]])
        return self._map(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos


class LowPassActionVecEnv(VecEnvWrapper):
    """The low-pass action over an SB3 VecEnv (rows of finished episodes restart from zero)."""

    def __init__(self, venv, alpha: float = 0.3):
        super().__init__(venv, observation_space=_space(venv.observation_space))
        self.filter = LowPass(alpha)

    def reset(self):
        obs = self.venv.reset()
        self.filter.reset(self.num_envs)
        return _with_previous(obs, self.filter.previous)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.filter.apply(actions).astype(np.float32))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.nonzero(dones)[0]:
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = _with_previous(infos[i]["terminal_observation"],
                                                                  self.filter.previous[i])
        self.filter.previous[np.asarray(dones, dtype=bool)] = 0.0
        return _with_previous(obs, self.filter.previous), rewards, dones, infos


class ResidualVecEnv(VecEnvWrapper):
    """The residual wrapper over an SB3 VecEnv of uwmanip arms (the controller acts on the whole batch)."""

    def __init__(self, venv, design, controller: str = "TSMC+DOB", scale: float = 0.2):
        super().__init__(venv)
        self.controller = make_controller(controller, design)
        self.controller_name = controller
        self.scale = _check_scale(scale)
        self._obs: np.ndarray | None = None
        self._starts = np.ones(self.num_envs, dtype=bool)

    def reset(self):
        self._obs = self.venv.reset()
        self.controller.reset(self.num_envs)
        self._starts[:] = True
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        a_ctrl, _ = self.controller.predict(self._obs, episode_start=self._starts)
        self.venv.step_async(combine(a_ctrl, actions, self.scale))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        self._starts = np.asarray(dones, dtype=bool).copy()   # same-step autoreset: obs of done rows is new
        return obs, rewards, dones, infos
